#!/usr/bin/env bash
# The image's base where no registry serves python:3.11-slim-bookworm: Debian 12 bookworm (minbase)
# made by debootstrap from Debian's package mirror into a `buildah from scratch` container, with
# Python 3.11 (python3, python3-venv) and ca-certificates from bookworm's apt, committed to the local
# image storage as IMAGE (default localhost/subgoal-base:bookworm). It stands in for
# python:3.11-slim-bookworm: docker/Dockerfile needs only `python3 -m venv` from its base.
# Nothing is kept if IMAGE already exists (the cached base); apt's lists and caches are not kept.
# Usage (root; Debian's mirror reachable): docker/make_base.sh [IMAGE]    MIRROR overrides the mirror.
set -euo pipefail

image=${1:-localhost/subgoal-base:bookworm}
mirror=${MIRROR:-http://deb.debian.org/debian}

die() { echo "make_base.sh: $*" >&2; exit 2; }
[[ $# -le 1 ]] || die "usage: make_base.sh [IMAGE]"
[[ $EUID -eq 0 ]] || die "needs root (debootstrap into a buildah mount)"
command -v buildah >/dev/null || die "buildah not found (apt-get install buildah)"
if buildah inspect --type image "$image" >/dev/null 2>&1; then
    echo "make_base.sh: $image exists (cached base; buildah rmi $image to make it again)"
    exit 0
fi
command -v debootstrap >/dev/null || { apt-get update -q && apt-get install -y -q debootstrap; }

ctr=$(buildah from scratch)
cleanup() { buildah umount "$ctr" >/dev/null 2>&1 || true; buildah rm "$ctr" >/dev/null 2>&1 || true; }
trap cleanup EXIT
root=$(buildah mount "$ctr")
start=$(date +%s)
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates bookworm "$root" "$mirror"
# what Debian's own images have: updates and security, and no package caches
cat >"$root/etc/apt/sources.list" <<EOF
deb $mirror bookworm main
deb $mirror bookworm-updates main
deb http://deb.debian.org/debian-security bookworm-security main
EOF
rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/var/cache/apt/archives/*.deb \
    "$root"/var/log/*.log "$root"/var/log/apt/* "$root/etc/resolv.conf"
buildah config --env LANG=C.UTF-8 --cmd /bin/bash \
    --label org.opencontainers.image.description="Debian 12 bookworm minbase with Python 3.11 (debootstrap)" "$ctr"
buildah commit --rm "$ctr" "$image" >/dev/null
trap - EXIT
echo "make_base.sh: $image made in $(($(date +%s) - start)) s"
