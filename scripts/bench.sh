#!/usr/bin/env bash
# make bench: every benchmark under bench/, one after the other; each prints its figures and
# writes out/bench/<name>.json. The vision benchmark renders its YCB images first (cached).
set -uo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=/dev/null
source scripts/env.sh
mkdir -p out/bench out/render2
status=0
run() { echo "== $*"; "$@" || { echo "bench: $* failed" >&2; status=1; }; }
run python bench/bench_control.py
run python bench/bench_emg.py
run python bench/bench_language.py
run python bench/bench_sim.py --trials 20
# Scene version 2 renders (render_dataset --scenes 2: the stand's width drawn per image, the
# object at least half in view); a folder whose .complete names another version (or none) is
# rendered again, so versions never mix. out/render/* (version 1) is left as it is.
render_set() {
    local dir=$1; shift
    [ "$(head -n 1 "$dir/.complete" 2>/dev/null)" = "scenes 2" ] && return 0
    rm -rf "$dir" && ros2 run amph_sim render_dataset --out "$dir" --scenes 2 "$@"
}
render_set out/render2/train --per-object 120 --seed 1
render_set out/render2/test --per-object 40 --seed 2
run python bench/bench_vision.py --data out/render2/train --test out/render2/test
run python bench/bench_adapt_service.py --data out/render2/train
run python bench/bench_system.py
run python bench/bench_live.py --seeds 0-9 --settings wall:1.0,sim:1.0,sim:0.6
exit $status
