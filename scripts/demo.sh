#!/usr/bin/env bash
# make demo: starts the server on the twin, drops the manifold connector's two parts at seeded
# random stable poses on the table, runs the paper's whole job through the CLI (`assemble`: plan
# with the regrasp graph and a perpendicular handover, execute, compliant insertion), prints the
# planned and executed stage times next to the paper's, writes the insertion trace plot, stops the
# server. The server also serves the browser viewer (docs/viewer.md): open the address it prints
# to watch the job live. TWINSERT_DEMO_KEEP=1 keeps the server (and the page) up after the job,
# until Ctrl-C.
set -euo pipefail
build_dir=${1:-build}
port=${TWINSERT_DEMO_PORT:-7420}
http_port=${TWINSERT_DEMO_HTTP_PORT:-7421}
out="$build_dir/demo"
mkdir -p "$out"
export PYTHONPATH="$PWD/clients/python${PYTHONPATH:+:$PYTHONPATH}"
cli=(python3 -m twinsert --port "$port")

"$build_dir/tools/twinsert-cell-info" assets/cells/dual_ur3.json
echo

rm -rf "$out/journal"
"$build_dir/server/twinsert-server" --listen "127.0.0.1:$port" --http "127.0.0.1:$http_port" --backend twin \
  --journal "$out/journal" --log-level warn 2> "$out/server.log" > "$out/server.out" &
server=$!
trap 'kill -TERM $server 2>/dev/null || true; wait $server 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do
  "${cli[@]}" info > /dev/null 2>&1 && break
  sleep 0.1
done
"${cli[@]}" info
echo "== viewer: $(awk '/^viewer /{print $2}' "$out/server.out") (the cell in 3D, the job and its insertion plots, live)"

echo "== scene: the manifold connector's two parts at random stable poses on the table (seed 4)"
"${cli[@]}" reset --scenario table --assembly manifold --seed 4
echo "== assemble: plan (regrasp graph, perpendicular handover, RRT-connect), execute, compliant insertion"
echo "   (the twin simulates every contact of the 15 peg-hole pairs: about 40 s on an idle 2-core machine)"
"${cli[@]}" assemble manifold --seed 4 --wait 1800 > "$out/manifold_job.json"
python3 scripts/job_summary.py "$out/manifold_job.json"
job=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["job"]["id"])' "$out/manifold_job.json")
if [ "$(python3 -c 'import json,sys; print(len((json.load(open(sys.argv[1]))["job"].get("result") or {}).get("insertion") or {}))' "$out/manifold_job.json")" != 0 ]; then
  "${cli[@]}" trace "$job" --plot "$out/manifold_trace.svg" > /dev/null
  echo "insertion trace plot: $out/manifold_trace.svg"
fi
if [ "${TWINSERT_DEMO_KEEP:-0}" = 1 ]; then
  echo "the server stays up for the viewer ($(awk '/^viewer /{print $2}' "$out/server.out")): Ctrl-C ends it"
  wait $server || true
fi
