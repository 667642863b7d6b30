#!/usr/bin/env bash
# Set up (idempotent) and run the main job: the ROS 2 node truck_sim with the default
# config, recording everything it publishes to recordings/.  Ctrl-C stops it cleanly.
# Extra arguments are passed to the node as ROS arguments (e.g. -p speed:=130.0).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
bash "$ROOT/scripts/setup.sh"
cd "$ROOT"
extra=()
[ $# -gt 0 ] && extra=("$@")
exec "$VENV/bin/truck-dynamics" node --ros-args --params-file config/truck.yaml -p record_dir:="$ROOT/recordings" "${extra[@]}"
