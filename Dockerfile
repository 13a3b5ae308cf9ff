# hrc-twin in a container: a builder stage makes the wheel (its build hook compiles the human-motion FMU) and a
# venv with the pinned dependencies; the runtime stage copies that venv only: no compiler, no dev extras, not root.
#
#   docker build -t hrc-twin .                                  # or: podman build -t hrc-twin .
#   docker build -t hrc-twin:ray --target ray .                 # + the Ray extra (compose profile `cluster`)
#   docker run --rm -v "$PWD/logs:/app/logs" hrc-twin run --scenario toybox --no-rerun
#
# Build arguments, all optional (README, "Containers"):
#   BASE_IMAGE           a Debian-based image with python3 >= 3.11 and its venv module (default python:3.11-slim);
#                        .ci/containers.sh builds one from Debian packages where no registry is reachable.
#   PIP_INDEX_URL, PIP_EXTRA_INDEX_URL, PIP_FIND_LINKS
#                        pip's own settings, for a local wheel directory or a private index. A directory has to be
#                        inside the build: a build-time mount (podman build -v DIR:DIR:ro).
# Build-time secret, optional: `--secret id=pip_cert,src=FILE` (docker and podman) gives pip an extra CA bundle
# (a TLS-inspecting proxy) in the stages that run pip; it lands in no layer.
# The image's torch is the CPU build of torch 2.13.0: with a find-links directory or an index that holds
# torch-2.13.0+cpu, pip takes it (the local label sorts above PyPI's 2.13.0, which pulls several GB of CUDA
# libraries); the builder fails when any nvidia-* package got in.
ARG BASE_IMAGE=python:3.11-slim

# The requirement lists alone, so that the layers installing them are rebuilt only when a list changes.
FROM ${BASE_IMAGE} AS requirements
COPY pyproject.toml /src/
RUN cd /src && python3 -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; \
open('requirements.txt', 'w').write('\n'.join(p['dependencies']) + '\n'); \
open('ray-requirements.txt', 'w').write('\n'.join(p['optional-dependencies']['ray']) + '\n')"

FROM ${BASE_IMAGE} AS builder
ARG PIP_INDEX_URL
ARG PIP_EXTRA_INDEX_URL
ARG PIP_FIND_LINKS
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_DEFAULT_TIMEOUT=180 \
    PIP_NO_CACHE_DIR=1 \
    PYTHONDONTWRITEBYTECODE=1
# gcc compiles the FMU (fmus/build.py, through the wheel's build hook); here only, never in the runtime image.
RUN if ! command -v gcc >/dev/null; then \
        apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
        && rm -rf /var/lib/apt/lists/*; \
    fi
# The dependencies first, under constraints.txt: a change to the sources does not reinstall them.
COPY constraints.txt /src/
COPY --from=requirements /src/requirements.txt /src/
RUN --mount=type=secret,id=pip_cert \
    if [ -f /run/secrets/pip_cert ]; then export PIP_CERT=/run/secrets/pip_cert; fi \
    && python3 -m venv /opt/hrc-twin \
    && /opt/hrc-twin/bin/pip install -q -c /src/constraints.txt "setuptools>=77" wheel -r /src/requirements.txt \
    && if /opt/hrc-twin/bin/pip list 2>/dev/null | grep -i '^nvidia-'; then \
        echo "CUDA libraries got in: give pip the CPU wheel of torch 2.13.0 (PIP_FIND_LINKS or PIP_INDEX_URL)" >&2; \
        exit 1; fi
COPY . /src
RUN cd /src && /opt/hrc-twin/bin/pip wheel -q --no-deps --no-build-isolation -w /wheels . \
    && /opt/hrc-twin/bin/pip install -q --no-deps /wheels/hrc_twin-*.whl \
    && /opt/hrc-twin/bin/pip uninstall -q -y setuptools wheel \
    && /opt/hrc-twin/bin/python /src/docker/slim_venv.py "$(/opt/hrc-twin/bin/python -c \
        'import sysconfig; print(sysconfig.get_paths()["purelib"])')" --keep-out /opt/rerun_cli

FROM ${BASE_IMAGE} AS runtime
ENV PATH=/opt/hrc-twin/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    MPLBACKEND=Agg
# pinocchio's libraries need the system's OpenMP runtime (libgomp1; python:3.11-slim has none).
RUN if ! ldconfig -p | grep -q 'libgomp.so.1 '; then \
        apt-get update && apt-get install -y --no-install-recommends libgomp1 \
        && apt-get clean && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin; \
    fi
# Never root at run time: the twin writes only its run folders under /app/logs (a volume) and its home.
RUN useradd --create-home --uid 1000 --shell /usr/sbin/nologin twin \
    && mkdir -p /app/logs && chown -R twin:twin /app
COPY --from=builder /opt/hrc-twin /opt/hrc-twin
# The licence and the notice of the third-party material (the wheel's .dist-info/licenses/ has them as well).
COPY LICENSE NOTICE /usr/share/doc/hrc-twin/
# The example sweeps (and their scenario files), for `twin experiment sweeps/...` in the container.
COPY --chown=twin:twin sweeps /app/sweeps
WORKDIR /app
USER twin
# Everything a run imports is there after the slimming, each in a fresh interpreter (a library one package
# bundles must not hide one another lacks), and the wheel's FMU is found.
RUN for m in pinocchio mujoco numpy scipy.optimize pandas matplotlib cv2 pyarrow.parquet rerun fmpy can ruckig \
        pymoo torch; do python -c "import $m" || exit 1; done && twin fmu path \
    && test -s /usr/share/doc/hrc-twin/LICENSE && test -s /usr/share/doc/hrc-twin/NOTICE
VOLUME ["/app/logs"]
ENTRYPOINT ["twin"]
CMD ["run", "--scenario", "hdd", "--planner", "greedy-v1", "--quiet"]

# The viewer image (compose service `viewer`): the runtime image plus the Rerun viewer binary.
FROM runtime AS viewer
USER root
COPY --from=builder /opt/rerun_cli /opt/rerun_cli
RUN ln -s /opt/rerun_cli "$(python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/rerun_cli"
USER twin
RUN rerun analytics disable >/dev/null 2>&1; rerun --version

# The Ray image: the runtime image plus the `ray` extra (its packages only, under the same constraints).
FROM runtime AS ray
ARG PIP_INDEX_URL
ARG PIP_EXTRA_INDEX_URL
ARG PIP_FIND_LINKS
USER root
COPY constraints.txt /tmp/
COPY --from=requirements /src/ray-requirements.txt /tmp/
RUN --mount=type=secret,id=pip_cert \
    if [ -f /run/secrets/pip_cert ]; then export PIP_CERT=/run/secrets/pip_cert; fi \
    && python -m ensurepip >/dev/null \
    && PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_DEFAULT_TIMEOUT=180 \
       python -m pip install -q -c /tmp/constraints.txt -r /tmp/ray-requirements.txt \
    && python -m pip uninstall -q -y pip \
    && rm /tmp/constraints.txt /tmp/ray-requirements.txt
USER twin

# The default target (a plain `docker build .`): the runtime image.
FROM runtime
