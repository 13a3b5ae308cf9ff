# hrc-twin in a container: the same `make setup` and constraints.txt as a fresh machine.
#
#   docker compose up                     # twin + screwdriver emulator over udp_multicast, then the web viewer
#   docker build -t hrc-twin . && docker run --rm -v "$PWD/logs:/app/logs" hrc-twin run --scenario hdd
#
# Build argument WITH_RAY=1 adds the optional Ray backend of `twin experiment` (the compose `cluster` profile).
FROM python:3.11-slim

# gcc (and libc headers) compile the human-motion FMU in `make setup` (fmus/build.py); make runs the setup.
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev make \
    && rm -rf /var/lib/apt/lists/*

# torch must be torch==2.13.0 (constraints.txt). PyPI's Linux wheel of that version pulls several GB of CUDA
# libraries; the CPU-only build of the same version ("2.13.0+cpu") is on PyTorch's own index. With that index
# beside PyPI, pip sees both, `torch==2.13.0` matches either (a local version label still satisfies ==), and
# pip prefers the +cpu one. Everything else still resolves from PyPI under the same constraints.
ENV PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONUNBUFFERED=1 \
    MPLBACKEND=Agg

# Never root at run time: the twin writes only under /app (its logs volume and its own venv's config).
RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin twin \
    && mkdir -p /app && chown twin:twin /app
WORKDIR /app
USER twin
COPY --chown=twin:twin . /app

RUN make setup PY=python3
ARG WITH_RAY=0
RUN if [ "$WITH_RAY" = "1" ]; then .venv/bin/pip install -q -c constraints.txt -e '.[ray]'; fi

# The venv first on PATH (twin, rerun, ray, python); rerun's config (analytics off, set by `make setup`) there too.
ENV PATH=/app/.venv/bin:$PATH \
    XDG_CONFIG_HOME=/app/.venv/xdg
RUN mkdir -p /app/logs
VOLUME ["/app/logs"]

ENTRYPOINT ["twin"]
CMD ["run", "--scenario", "hdd", "--planner", "greedy-v1", "--quiet"]
