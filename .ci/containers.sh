#!/usr/bin/env bash
# The container stage of CI: podman (Debian's) builds the images and the tests marked `container` run the compose
# stack against podman's Docker-compatible socket (tests/containers/). Called by .ci/run; also on its own:
#
#   bash .ci/containers.sh            # install + configure podman, base image, build both images, run the tests
#   bash .ci/containers.sh build      # the same without the tests
#
# Where podman cannot run containers here it says why and exits 0: the container tests then skip with that reason.
# Environment: CI_CACHE (default /var/tmp/hrc-twin-ci: the Debian base tarball), IMAGE (default hrc-twin),
# BASE_IMAGE (skip the registry probe and the Debian base), PYTHON (default .venv/bin/python).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
CI_CACHE=${CI_CACHE:-/var/tmp/hrc-twin-ci}
IMAGE=${IMAGE:-hrc-twin}
PYTHON=${PYTHON:-.venv/bin/python}
DEBIAN_BASE=localhost/debian-py311:bookworm
# crun refuses this sandbox's hybrid cgroup layout and the default rlimits cannot be raised: runc, lower rlimits.
export CONTAINERS_CONF=${CONTAINERS_CONF:-$ROOT/.ci/containers.conf}
mkdir -p "$CI_CACHE"

step() { printf '\n== %s (%s)\n' "$1" "$(date -u +%H:%M:%S)"; }
t0=$(date +%s)

step "tools: podman, runc, mmdebstrap, docker-compose"
missing=()
# netavark sets up container networks with iptables (Debian's netavark does not pull it in).
for tool in podman runc mmdebstrap docker-compose iptables; do
  command -v "$tool" >/dev/null 2>&1 || missing+=("$tool")
done
# Container names resolve on an internal compose network (the Ray worker finds ray-head) with netavark's DNS.
for tool in netavark aardvark-dns; do
  [ -x "/usr/lib/podman/$tool" ] || command -v "$tool" >/dev/null 2>&1 || missing+=("$tool")
done
if ((${#missing[@]})); then
  export DEBIAN_FRONTEND=noninteractive
  if ! { apt-get update -qq && apt-get install -y -qq --no-install-recommends podman runc mmdebstrap uidmap \
      docker-compose netavark aardvark-dns iptables >/dev/null; }; then
    echo "warning: apt-get could not install ${missing[*]}; the container tests will skip" >&2
    exit 0
  fi
fi
podman --version
if ! podman info >/dev/null 2>"$CI_CACHE/podman-info.err"; then
  echo "warning: podman cannot start here: $(tail -1 "$CI_CACHE/podman-info.err"); the container tests will skip" >&2
  exit 0
fi

step "base image"
if [ -z "${BASE_IMAGE:-}" ]; then
  if podman image exists python:3.11-slim || timeout 20 podman pull -q docker.io/library/python:3.11-slim \
      >/dev/null 2>&1; then
    BASE_IMAGE=docker.io/library/python:3.11-slim
  else
    # No registry reachable: the same Debian release from Debian's own packages (python3 3.11, venv, CA certs).
    BASE_IMAGE=$DEBIAN_BASE
    if ! podman image exists "$BASE_IMAGE"; then
      echo "no registry reachable: building $BASE_IMAGE with mmdebstrap"
      # No documentation, manual pages or translations: 50 MB of every image.
      mmdebstrap --quiet --variant=apt --include=python3,python3-venv,ca-certificates \
        --dpkgopt='path-exclude=/usr/share/doc/*' --dpkgopt='path-include=/usr/share/doc/*/copyright' \
        --dpkgopt='path-exclude=/usr/share/man/*' --dpkgopt='path-exclude=/usr/share/locale/*' \
        --dpkgopt='path-include=/usr/share/locale/locale.alias' bookworm "$CI_CACHE/base.tar"
      podman import -q "$CI_CACHE/base.tar" "$BASE_IMAGE" >/dev/null
      rm -f "$CI_CACHE/base.tar"
    fi
  fi
fi
echo "BASE_IMAGE=$BASE_IMAGE"

step "images $IMAGE:latest, :viewer and :ray"
# pip inside the build: this machine's CA bundle (its pip goes through a TLS-inspecting proxy) as a build
# secret, and its local wheel directory (the CPU wheel of torch 2.13.0) as a read-only build-time mount.
build_args=(--network host --build-arg "BASE_IMAGE=$BASE_IMAGE")
cert=$("$PYTHON" -m pip config get global.cert 2>/dev/null || true)
cert=${PIP_CERT:-$cert}
[ -n "$cert" ] && [ -f "$cert" ] && build_args+=(--secret "id=pip_cert,src=$cert")
links=$("$PYTHON" -m pip config get global.find-links 2>/dev/null || true)
links=${PIP_FIND_LINKS:-$links}
if [ -n "$links" ] && [ -d "$links" ]; then
  build_args+=(-v "$links:$links:ro" --build-arg "PIP_FIND_LINKS=$links")
fi
b0=$(date +%s)
podman build "${build_args[@]}" --target runtime -t "$IMAGE:latest" .
b1=$(date +%s)
podman build "${build_args[@]}" --target viewer -t "$IMAGE:viewer" .
podman build "${build_args[@]}" --target ray -t "$IMAGE:ray" .
b2=$(date +%s)
podman images --filter "reference=$IMAGE"
echo "build: $IMAGE:latest $((b1 - b0)) s, then :viewer and :ray $((b2 - b1)) s"

if [ "${1:-}" = build ]; then
  exit 0
fi

step "container tests"
c0=$(date +%s)
HRC_TWIN_IMAGE=$IMAGE "$PYTHON" -m pytest -m container tests/containers -p no:cacheprovider -q -rs
c1=$(date +%s)
echo "container stage: $((c1 - t0)) s (container tests $((c1 - c0)) s)"
