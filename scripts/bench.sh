#!/usr/bin/env bash
# make bench: every benchmark under bench/, one after the other; each prints its figures and
# writes out/bench/<name>.json. The vision benchmark renders its YCB images first (cached).
set -uo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=/dev/null
source scripts/env.sh
mkdir -p out/bench out/render3
status=0
run() { echo "== $*"; "$@" || { echo "bench: $* failed" >&2; status=1; }; }
run python bench/bench_control.py
run python bench/bench_emg.py
run python bench/bench_language.py
run python bench/bench_sim.py --trials 20
# Scene version 3 renders (render_dataset --scenes 3: the stand's width drawn per image, the
# object at least half in view and at most half hidden by the stand); a folder whose .complete
# names another version (or none) is rendered again, so versions never mix. out/render/*
# (version 1) and out/render2/* (version 2) are left as they are.
render_set() {
    local dir=$1; shift
    [ "$(head -n 1 "$dir/.complete" 2>/dev/null)" = "scenes 3" ] && return 0
    rm -rf "$dir" && ros2 run amph_sim render_dataset --out "$dir" --scenes 3 "$@"
}
render_set out/render3/train --per-object 120 --seed 1
render_set out/render3/test --per-object 40 --seed 2
run python bench/bench_vision.py --data out/render3/train --test out/render3/test
run python bench/bench_adapt_service.py --data out/render3/train
run python bench/bench_system.py
run python bench/bench_live.py --seeds 0-9 --settings wall:1.0,sim:1.0,sim:0.6
exit $status
