#!/bin/bash
# The image's entrypoint: `subgoal-demo` with the arguments given (none: the image's CMD, field3).
# A first argument that is not an option is a command run instead (subgoal-bag ..., subgoal-library
# ..., bash): every executable of the workspace is in /opt/venv/bin, which is on PATH.
set -e
if [[ $# -eq 0 || $1 == -* ]]; then
    exec /opt/venv/bin/subgoal-demo "$@"
fi
exec "$@"
