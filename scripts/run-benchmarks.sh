#!/usr/bin/env bash
# Runs every Google Benchmark program of the build and writes build/bench-results/<program>.json,
# then the viewer's browser benchmark (viewer/bench/viewer_bench.mjs: it drives Chromium, which
# Google Benchmark cannot) into build/bench-results/viewer_bench.json.
# Extra arguments go to each program (e.g. --benchmark_filter=IK).
set -euo pipefail
build_dir=${1:-build}
shift || true
out="$build_dir/bench-results"
mkdir -p "$out"
status=0
for prog in "$build_dir"/bench/bench_*; do
  [ -x "$prog" ] || continue
  name=$(basename "$prog")
  echo "== $name"
  if ! "$prog" --benchmark_out="$out/$name.json" --benchmark_out_format=json "$@"; then
    echo "benchmark $name failed" >&2
    status=1
  fi
done
# The browser viewer's figures (first frame, fps, latency, the control loop with 4 pages open).
echo "== viewer_bench"
if ! TWINSERT_SERVER="$build_dir/server/twinsert-server" node viewer/bench/viewer_bench.mjs "$out/viewer_bench.json"; then
  echo "benchmark viewer_bench failed" >&2
  status=1
fi
echo "results in $out/"
exit $status
