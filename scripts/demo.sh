#!/usr/bin/env bash
# make demo: the scripted session of the whole system, headless, in simulation.
set -uo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=/dev/null
source scripts/env.sh
exec ros2 run amph_sim demo --out out/demo "$@"
