#!/usr/bin/env bash
# The paper's insertion figures (issue 20 §3) for one seeded manifold trial: twinsert-trials writes
# the controller's trace (--trace-csv), twinsert.plot draws it as SVG (position; the sensor's force
# and torque; phases shaded), and Debian's chromium renders it as OUT_DIR/<name>.png. Three recipes
# on the same seed: the paper's as published (presets/paper.json), and the project's paper and
# guided strategies. docs/compliance.md ("The paper's figures") shows seed 31052.
# Usage: scripts/paper-figures.sh [BUILD_DIR] [OUT_DIR] [SEED]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${1:-$root/build}
out=$(realpath -m "${2:-$root/docs/images}")
seed=${3:-31001}
trials=$build/tools/trials/twinsert-trials
mkdir -p "$out"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
run() {  # name, title, twinsert-trials arguments...
  local name=$1 title=$2
  shift 2
  "$trials" --assembly manifold --trials 1 --seed "$seed" --threads 1 --trace-csv "$work/$name.csv" "$@" \
    > "$work/$name.txt"
  grep -E "succeeded|time \(s" "$work/$name.txt" | sed "s/^/$name: /"
  PYTHONPATH=$root/clients/python python3 -m twinsert.plot "$work/$name.csv" "$work/$name.svg" "$title"
  chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=900,800 \
    --screenshot="$out/$name.png" "file://$work/$name.svg" > "$work/$name.chromium.log" 2>&1
  [ -s "$out/$name.png" ] || { cat "$work/$name.chromium.log" >&2; echo "paper-figures: no $out/$name.png" >&2; exit 1; }
}
run manifold-paper-recipe "manifold, seed $seed: the paper's recipe as published" --strategy paper \
  --params-file "$root/assets/compliance/presets/paper.json"
run manifold-project-paper "manifold, seed $seed: the project's paper strategy" --strategy paper
run manifold-project-guided "manifold, seed $seed: the project's guided strategy" --strategy guided
