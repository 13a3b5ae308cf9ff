# The cell as services: the CAN screwdriver emulator is its own process (container), the twin talks to it
# over a udp_multicast CAN bus on the compose network, and the Rerun web viewer serves the run's recording.
# The same file works with Docker Compose v2 (`docker compose`) and with docker-compose 1.29 against podman's
# Docker-compatible socket (README, "Containers"; that is what .ci/containers.sh runs).
#
#   mkdir -p logs && docker compose up          # hdd / greedy-v1; the viewer is then at http://127.0.0.1:9090
#   SCENARIO=toybox PLANNER=rhc-v1 SEED=3 RUN=toybox-rhc docker compose up
#   docker compose run --rm twin run --scenario toybox --planner rhc-v1 --bus udp_multicast \
#       --external-emulator --out logs/toybox-rhc          # any `twin run` command line
#
# Start-up order: the twin starts once the emulator's container has started, then waits for the emulator's
# heartbeat on the bus itself (`--external-emulator`: up to --emulator-timeout seconds, then one line on stderr
# and exit 2). The emulator's healthcheck is for `docker compose ps` only and gates nothing: podman runs no
# healthchecks without systemd, and a `service_healthy` condition would then never start the twin.
#
# Sweeps on a Ray cluster (profile `cluster`: a head and a worker, sharing ./logs):
#   docker compose --profile cluster up -d ray-head ray-worker
#   docker compose --profile cluster exec ray-head twin experiment sweeps/hdd-twin.toml --backend ray --address auto
#   docker compose --profile cluster up --scale ray-worker=3 -d     # more workers
#
# Variables (with defaults): SCENARIO=hdd PLANNER=greedy-v1 SEED=0 RUN=compose (the run folder logs/$RUN/),
# EMULATOR_TIMEOUT=30 (s), PUBLISH_ADDRESS=127.0.0.1 (where the viewer's ports are published; 0.0.0.0 for every
# interface), VIEWER_PORT=9090, RAY_HEAD_CPUS=2, RAY_WORKER_CPUS=2, IMAGE=hrc-twin. ./logs must exist and be
# writable by uid 1000.
#
# Hardening, every service: no Linux capabilities, no privilege gain (setuid), not root (the image's user);
# the CAN bus and the cluster are internal networks (no route out of the host); the viewer, which only reads,
# mounts ./logs read-only.

x-hardening: &hardening
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]

x-twin-image: &twin-image
  <<: *hardening
  image: "${IMAGE:-hrc-twin}:latest"
  build:
    context: .
    target: runtime
  volumes:
    - ./logs:/app/logs
  environment:
    PYTHONUNBUFFERED: "1"

x-ray-image: &ray-image
  <<: *hardening
  image: "${IMAGE:-hrc-twin}:ray"
  build:
    context: .
    target: ray
  volumes:
    - ./logs:/app/logs
  shm_size: "1gb"   # Ray's object store lives in /dev/shm
  profiles: ["cluster"]
  networks: [cluster]
  environment:
    # Ray >= 2.5x turns token authentication on for a new head, and the worker would need the head's token.
    # The cluster network is internal and publishes no port, so the default here is off. To turn it on, run
    # with RAY_AUTH_MODE=token and add the same RAY_AUTH_TOKEN to this environment for every node.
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
      # Healthy once its heartbeat (SD_Heartbeat, 100 ms) or status frames are on the bus; shown by `ps` only.
      test: ["CMD", "python", "-c", "import sys; from drivers.screwdriver.bus import open_bus; b = open_bus('udp_multicast', '239.74.163.2'); m = b.recv(2.0); b.shutdown(); sys.exit(0 if m is not None else 1)"]
      interval: 2s
      timeout: 5s
      retries: 10

  twin:
    <<: *twin-image
    command: ["run", "--scenario", "${SCENARIO:-hdd}", "--planner", "${PLANNER:-greedy-v1}", "--seed", "${SEED:-0}",
              "--bus", "udp_multicast", "--channel", "239.74.163.2", "--external-emulator",
              "--emulator-timeout", "${EMULATOR_TIMEOUT:-30}", "--out", "logs/${RUN:-compose}", "--quiet"]
    networks: [canbus]
    depends_on:
      - screwdriver   # started; the twin waits for its heartbeat itself

  viewer:
    <<: *twin-image
    image: "${IMAGE:-hrc-twin}:viewer"   # the runtime image plus the Rerun viewer binary
    build:
      context: .
      target: viewer
    entrypoint: ["rerun"]
    command: ["--serve-web", "--web-viewer-port", "9090", "--port", "9876", "--bind", "0.0.0.0",
              "logs/${RUN:-compose}/run.rrd"]
    volumes:
      - ./logs:/app/logs:ro
    ports:
      - "${PUBLISH_ADDRESS:-127.0.0.1}:${VIEWER_PORT:-9090}:9090"   # the web viewer (HTML + wasm)
      - "${PUBLISH_ADDRESS:-127.0.0.1}:9876:9876"   # its gRPC data server, which the page in the browser connects to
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
  canbus:        # the CAN bus: IPv4 multicast group 239.74.163.2, UDP port 43113, between screwdriver and twin
    internal: true
  cluster:
    internal: true
