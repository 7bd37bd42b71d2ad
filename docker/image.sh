#!/usr/bin/env bash
# `make image`: the product's OCI image IMAGE (default subgoal) from docker/Dockerfile, from the
# repository root. With a docker daemon that answers: docker build on BASE (default
# python:3.11-slim-bookworm, from its registry). Without one: buildah bud (apt-get install buildah when
# it is missing and this runs as root), on BASE if given, else on the base docker/make_base.sh makes
# offline by debootstrap (localhost/subgoal-base:bookworm, made once and kept in the image storage).
# buildah runs the build's steps with runc (its default, crun, refuses a host with hybrid cgroups v1/v2,
# as ours) on the host's network (PyPI); it keeps its layers (--layers): a rebuild with requirements.txt and ros_ws/src unchanged reuses them.
# The host's CA bundle (CA_BUNDLE, default /etc/ssl/certs/ca-certificates.crt) goes to pip as a build
# secret (a TLS-inspecting proxy on the way to PyPI); it is not in the image.
# Usage: docker/image.sh     env: IMAGE, BASE, CA_BUNDLE, CONTAINER_TOOL (docker|buildah: skip the probe)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

image=${IMAGE:-subgoal}
ca=${CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}
die() { echo "make image: $*" >&2; exit 2; }

tool=${CONTAINER_TOOL:-}
if [[ -z $tool ]]; then
    if command -v docker >/dev/null && timeout 20 docker info >/dev/null 2>&1; then tool=docker; else tool=buildah; fi
fi
secret=()
[[ -s $ca ]] && secret=(--secret "id=ca_bundle,src=$ca")
start=$(date +%s)
case $tool in
    docker)
        DOCKER_BUILDKIT=1 docker build -f docker/Dockerfile -t "$image" \
            --build-arg "BASE=${BASE:-python:3.11-slim-bookworm}" "${secret[@]}" .
        ;;
    buildah)
        if ! command -v buildah >/dev/null || ! command -v runc >/dev/null; then
            [[ $EUID -eq 0 ]] || die "no docker daemon answers and buildah or runc is not installed: install them (sudo apt-get install buildah runc) or start docker"
            apt-get update -q && apt-get install -y -q buildah runc
        fi
        [[ $EUID -eq 0 ]] || die "buildah runs here as root (debootstrap, image storage in /var/lib/containers); run make image as root"
        base=${BASE:-}
        if [[ -z $base ]]; then
            base=localhost/subgoal-base:bookworm
            docker/make_base.sh "$base"
        fi
        buildah bud --runtime "$(command -v runc)" --network host --layers -f docker/Dockerfile -t "$image" --build-arg "BASE=$base" "${secret[@]}" .
        ;;
    *) die "CONTAINER_TOOL must be docker or buildah, not '$tool'" ;;
esac
echo "make image: $image built with $tool in $(($(date +%s) - start)) s"
