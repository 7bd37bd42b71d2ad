#!/usr/bin/env bash
# `make test-image`: runs `subgoal-demo --scenario field3 --no-bag` in the image IMAGE (default subgoal,
# built by `make image` first) with buildah run, podman run or docker run, whichever is there (in that
# order of preference where several are: buildah and podman share the image storage buildah built
# into; docker when a daemon answers and built it), and checks SUCCESS in the run's summary.json on the
# mounted runs volume. The container has no network but its own loopback (--network none): DDS stays
# inside it, and nothing leaves the machine. The volumes are host directories under
# VOLUMES (default /tmp/subgoal-test-image: runs/ and libraries/, owned by the image's uid 1000); the
# field3 library is built in the container on first use and kept there for the next run.
# Usage: docker/test_image.sh [extra subgoal-demo options]    env: IMAGE, VOLUMES, CONTAINER_TOOL
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

image=${IMAGE:-subgoal}
volumes=${VOLUMES:-/tmp/subgoal-test-image}
die() { echo "make test-image: $*" >&2; exit 2; }

tool=${CONTAINER_TOOL:-}
if [[ -z $tool ]]; then
    if command -v docker >/dev/null && timeout 20 docker info >/dev/null 2>&1; then tool=docker
    elif command -v buildah >/dev/null; then tool=buildah
    elif command -v podman >/dev/null; then tool=podman
    else die "no docker daemon, buildah or podman: run make image first"; fi
fi
name=test-image-$(date -u +%Y%m%dT%H%M%SZ)
mkdir -p "$volumes/runs" "$volumes/libraries"
chown 1000:1000 "$volumes/runs" "$volumes/libraries" 2>/dev/null \
    || chmod 0777 "$volumes/runs" "$volumes/libraries"
# a generous wall timeout: the check is SUCCESS, not speed (a run on a busy 2-core machine takes minutes)
args=(--scenario field3 --no-bag --no-progress --timeout-s 900 --out "/subgoal/runs/$name" "$@")
mounts=(-v "$volumes/runs:/subgoal/runs" -v "$volumes/libraries:/subgoal/libraries")
echo "make test-image: $tool, image $image, run $volumes/runs/$name"
start=$(date +%s)
set +e
case $tool in
    buildah)
        ctr=$(buildah from --pull-never "$image") || die "no image $image in buildah's storage: run make image first"
        # buildah run would put a fresh directory of the container's own over each of the image's VOLUMEs,
        # hiding the bind mounts: the working container drops them (the image keeps them)
        trap 'buildah rm "$ctr" >/dev/null' EXIT
        buildah config --volume - "$ctr"
        buildah run --runtime "$(command -v runc)" --network none "${mounts[@]}" "$ctr" -- /usr/local/bin/subgoal-entrypoint "${args[@]}"
        rc=$?
        ;;
    podman | docker)
        "$tool" run --rm --network none "${mounts[@]}" "$image" "${args[@]}"
        rc=$?
        ;;
    *) die "CONTAINER_TOOL must be buildah, podman or docker, not '$tool'" ;;
esac
set -e
summary=$volumes/runs/$name/summary.json
echo "make test-image: subgoal-demo exited $rc after $(($(date +%s) - start)) s"
[[ -s $summary ]] || { echo "make test-image: FAILED: no $summary" >&2; exit 1; }
python3 - "$summary" <<'PY'
"""SUCCESS in the run's summary.json: `success` true, with the wall time the run took."""
import json
import sys

summary = json.load(open(sys.argv[1], encoding="utf-8"))
ok = summary.get("success") is True
print(f"make test-image: {'SUCCESS' if ok else 'FAILED'} in {sys.argv[1]} "
      f"(wall {summary.get('wall_time_s')} s, sim {summary.get('sim_time_s')} s)")
sys.exit(0 if ok else 1)
PY
[[ $rc -eq 0 ]] || { echo "make test-image: FAILED: subgoal-demo exited $rc" >&2; exit 1; }
