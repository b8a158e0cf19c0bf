#!/usr/bin/env bash
# make bench: every benchmark under bench/, one after the other; each prints its figures and
# writes out/bench/<name>.json. The vision benchmark renders its YCB images first (cached).
set -uo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=/dev/null
source scripts/env.sh
mkdir -p out/bench out/render
status=0
run() { echo "== $*"; "$@" || { echo "bench: $* failed" >&2; status=1; }; }
run python bench/bench_control.py
run python bench/bench_emg.py
run python bench/bench_language.py
run python bench/bench_sim.py --trials 20
[ -f out/render/train/.complete ] || { ros2 run amph_sim render_dataset --out out/render/train --per-object 120 --seed 1 && touch out/render/train/.complete; }
[ -f out/render/test/.complete ] || { ros2 run amph_sim render_dataset --out out/render/test --per-object 40 --seed 2 && touch out/render/test/.complete; }
run python bench/bench_vision.py --data out/render/train --test out/render/test
run python bench/bench_system.py
run python bench/bench_live.py --seeds 0-9 --settings wall:1.0,sim:1.0,sim:0.6
exit $status
