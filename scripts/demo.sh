#!/usr/bin/env bash
# make demo: starts the server on the twin, drops the manifold connector's two parts at seeded
# random stable poses on the table, runs the paper's whole job through the CLI (`assemble`: plan
# with the regrasp graph and a perpendicular handover, execute, compliant insertion), prints the
# planned and executed stage times next to the paper's, writes the insertion trace plot, stops the
# server.
set -euo pipefail
build_dir=${1:-build}
port=${TWINSERT_DEMO_PORT:-7420}
out="$build_dir/demo"
mkdir -p "$out"
export PYTHONPATH="$PWD/clients/python${PYTHONPATH:+:$PYTHONPATH}"
cli=(python3 -m twinsert --port "$port")

"$build_dir/tools/twinsert-cell-info" assets/cells/dual_ur3.json
echo

rm -rf "$out/journal"
"$build_dir/server/twinsert-server" --listen "127.0.0.1:$port" --backend twin --journal "$out/journal" \
  --log-level warn 2> "$out/server.log" &
server=$!
trap 'kill -TERM $server 2>/dev/null || true; wait $server 2>/dev/null || true' EXIT
for _ in $(seq 1 100); do
  "${cli[@]}" info > /dev/null 2>&1 && break
  sleep 0.1
done
"${cli[@]}" info

echo "== scene: the manifold connector's two parts at random stable poses on the table (seed 4)"
"${cli[@]}" reset --scenario table --assembly manifold --seed 4
echo "== assemble: plan (regrasp graph, perpendicular handover, RRT-connect), execute, compliant insertion"
echo "   (the twin simulates every contact of the 15 peg-hole pairs: about 40 s on an idle 2-core machine)"
"${cli[@]}" assemble manifold --seed 4 --wait 1800 > "$out/manifold_job.json"
python3 - "$out/manifold_job.json" <<'PY'
import json, sys
doc = json.load(open(sys.argv[1]))
plan, job = doc["plan"], doc["job"]
print("plan %s: planned in %.2f s; mating part by the %s arm, %d handover(s) (perpendicular: %s), %d placement(s)"
      % (plan["plan_id"], plan["planning_time_s"], plan["mating_arm"], plan["handovers"],
         plan["perpendicular_handover"], plan["placements"]))
for w in plan.get("warnings", []):
    print("  warning:", w)
r = job.get("result") or {}
ex = r.get("execution") or {}
done = {s["name"]: s["duration_s"] for s in ex.get("stages", [])}
print("  %-22s %10s %10s" % ("stage", "planned s", "twin s"))
for name, est in plan["stages"]:
    print("  %-22s %10.2f %10s" % (name, est, "%.2f" % done[name] if name in done else "-"))
print("paper's robot (FACTS 1): mating 7 + 23 + 22 + 4 s, assembly 7 + 6 s, compliant 8 + 25 + 3 s")
ins = r.get("insertion") or {}
t = ins.get("phase_time_s", {})
print("job %s: %s%s" % (job["id"], job["state"], " (%s)" % job["message"] if job.get("message") else ""))
if ins:
    print("  insertion: %s, linear %.2f s, spiral %.2f s, impedance %.2f s; peak force %.1f N, depth %.2f mm"
          % (ins.get("reason"), t.get("linear", 0), t.get("spiral", 0), t.get("impedance", 0),
             ins.get("peak_force_n", 0), 1e3 * ins.get("final_depth_m", 0)))
PY
job=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["job"]["id"])' "$out/manifold_job.json")
if [ "$(python3 -c 'import json,sys; print(len((json.load(open(sys.argv[1]))["job"].get("result") or {}).get("insertion") or {}))' "$out/manifold_job.json")" != 0 ]; then
  "${cli[@]}" trace "$job" --plot "$out/manifold_trace.svg" > /dev/null
  echo "insertion trace plot: $out/manifold_trace.svg"
fi
