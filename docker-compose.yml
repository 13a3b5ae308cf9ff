# The cell as services: the CAN screwdriver emulator is its own process (container), the twin talks to it
# over a udp_multicast CAN bus on the compose network, and the Rerun web viewer serves the run's recording.
#
#   mkdir -p logs && docker compose up          # hdd / greedy-v1; the viewer is then at http://localhost:9090
#   SCENARIO=toybox PLANNER=rhc-v1 SEED=3 RUN=toybox-rhc docker compose up
#   docker compose run --rm twin run --scenario toybox --planner rhc-v1 --bus udp_multicast \
#       --external-emulator --out logs/toybox-rhc          # any `twin run` command line
#
# Sweeps on a Ray cluster (profile `cluster`: a head and a worker, sharing ./logs):
#   docker compose --profile cluster up -d ray-head ray-worker
#   docker compose --profile cluster exec ray-head twin experiment sweeps/hdd-twin.toml --backend ray --address auto
#   docker compose --profile cluster up --scale ray-worker=3 -d     # more workers
#
# Variables (with defaults): SCENARIO=hdd PLANNER=greedy-v1 SEED=0 RUN=compose (the run folder logs/$RUN/),
# VIEWER_PORT=9090, RAY_HEAD_CPUS=2, RAY_WORKER_CPUS=2. ./logs must exist and be writable by uid 1000.

x-twin-image: &twin-image
  image: hrc-twin:latest
  build:
    context: .
  volumes:
    - ./logs:/app/logs
  environment:
    PYTHONUNBUFFERED: "1"

x-ray-image: &ray-image
  image: hrc-twin:ray
  build:
    context: .
    args:
      WITH_RAY: "1"
  volumes:
    - ./logs:/app/logs
  shm_size: "1gb"   # Ray's object store lives in /dev/shm
  profiles: ["cluster"]
  networks: [cluster]
  environment:
    # Ray >= 2.5x turns token authentication on for a new head, and the worker would need the head's token.
    # The cluster network publishes no port, so the default here is off. To turn it on, run with
    # RAY_AUTH_MODE=token and add the same RAY_AUTH_TOKEN to this environment for every node.
    RAY_AUTH_MODE: "${RAY_AUTH_MODE:-disabled}"
    PYTHONUNBUFFERED: "1"

services:
  screwdriver:
    <<: *twin-image
    entrypoint: ["python", "-m", "drivers.screwdriver.emulator"]
    command: ["--bus", "udp_multicast", "--channel", "239.74.163.2", "--seed", "${SEED:-0}",
              "--log", "logs/${RUN:-compose}.emulator-can.log"]
    networks: [canbus]
    stop_signal: SIGTERM
    healthcheck:
      # Healthy once its heartbeat (SD_Heartbeat, 100 ms) or status frames are on the bus.
      test: ["CMD", "python", "-c", "import sys; from drivers.screwdriver.bus import open_bus; b = open_bus('udp_multicast', '239.74.163.2'); m = b.recv(2.0); b.shutdown(); sys.exit(0 if m is not None else 1)"]
      interval: 2s
      timeout: 5s
      retries: 10

  twin:
    <<: *twin-image
    command: ["run", "--scenario", "${SCENARIO:-hdd}", "--planner", "${PLANNER:-greedy-v1}", "--seed", "${SEED:-0}",
              "--bus", "udp_multicast", "--channel", "239.74.163.2", "--external-emulator",
              "--out", "logs/${RUN:-compose}", "--quiet"]
    networks: [canbus]
    depends_on:
      screwdriver:
        condition: service_healthy

  viewer:
    <<: *twin-image
    entrypoint: ["rerun"]
    command: ["--serve-web", "--web-viewer-port", "9090", "--port", "9876", "--bind", "0.0.0.0",
              "logs/${RUN:-compose}/run.rrd"]
    ports:
      - "${VIEWER_PORT:-9090}:9090"   # the web viewer (HTML + wasm)
      - "9876:9876"                   # its gRPC data server, which the page in the browser connects to
    depends_on:
      twin:
        condition: service_completed_successfully

  ray-head:
    <<: *ray-image
    entrypoint: ["ray"]
    command: ["start", "--head", "--block", "--port", "6379", "--num-cpus", "${RAY_HEAD_CPUS:-2}",
              "--include-dashboard", "false", "--disable-usage-stats"]

  ray-worker:
    <<: *ray-image
    entrypoint: ["ray"]
    command: ["start", "--address", "ray-head:6379", "--block", "--num-cpus", "${RAY_WORKER_CPUS:-2}",
              "--disable-usage-stats"]
    depends_on:
      - ray-head

networks:
  canbus: {}     # the CAN bus: IPv4 multicast group 239.74.163.2, UDP port 43113, between screwdriver and twin
  cluster: {}
