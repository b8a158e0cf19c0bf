#!/usr/bin/env bash
# make demo: the scripted session of the whole system, headless, in simulation.
set -uo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=/dev/null
source scripts/env.sh
# The demo's cache (out/demo/cache) keeps its palm-camera renders and the first model trained
# on them; renders of an older scene version (their sidecars name no "scenes": 3) are removed
# with what was made from them, so the demo renders version 3 again.
for dir in out/demo/cache/render-*/; do
    [ -d "$dir" ] || continue
    side=$(find "$dir" -name '*.json' -print -quit)
    if [ -z "$side" ] || ! grep -qs '"scenes": 3' "$side"; then
        key=$(basename "$dir"); key=${key#render-}
        echo "demo: $dir is an older scene version; rendering again"
        rm -rf "$dir" "out/demo/cache/six-$key" out/demo/cache/model-six-"$key"-*.safetensors
    fi
done
exec ros2 run amph_sim demo --out out/demo "$@"
