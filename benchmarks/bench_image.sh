#!/usr/bin/env bash
# The demo's wall time in the container image against the same run from .venv, back to back:
# `subgoal-demo --scenario field3 --no-bag --no-progress --timeout-s 900` (seed and real-time factor as
# the shipped params file has them, the same library file for both), first in the image
# (docker/test_image.sh, which builds the field3 library in its volume on first use), then from .venv
# with that library. Prints one line per run and the two wall times from the runs' summary.json.
# Usage (root, after make image and make setup; docs/results.md "Container image"):
#   flock /tmp/heavy.lock benchmarks/bench_image.sh          env: VOLUMES (as docker/test_image.sh)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

volumes=${VOLUMES:-/tmp/subgoal-test-image}
out=$(mktemp -d /tmp/bench-image.XXXXXX)
VOLUMES=$volumes docker/test_image.sh | tee "$out/image.log"
image_run=$(sed -n 's/^make test-image: .* run \(.*\)$/\1/p' "$out/image.log")
library=$(ls "$volumes"/libraries/field3-*.npz)
[[ $(wc -w <<<"$library") -eq 1 ]] || { echo "bench_image: expected one field3 library in $volumes/libraries" >&2; exit 2; }
.venv/bin/subgoal-demo --scenario field3 --no-bag --no-progress --timeout-s 900 --library "$library" --out "$out/venv" \
    || echo "bench_image: the .venv run failed" >&2
python3 - "$image_run/summary.json" "$out/venv/summary.json" <<'PY'
"""The two runs' wall and simulated times, and the image's wall time relative to .venv's."""
import json
import sys

image, venv = (json.load(open(path, encoding="utf-8")) for path in sys.argv[1:3])
for name, s in (("image", image), ("venv", venv)):
    print(f"bench_image: {name}: success {s['success']}, wall {s['wall_time_s']} s, sim {s['sim_time_s']} s, "
          f"moving distance {s['moving_distance_m']} m")
print(f"bench_image: image wall / venv wall = {image['wall_time_s'] / venv['wall_time_s']:.3f}")
PY
