#!/usr/bin/env bash
# make demo-ur (or make demo BACKEND=ur): the whole manifold job over the UR protocols.
# twinsert-ursim emulates the cell's two UR3 controllers, with their Robotiq grippers and FT300
# sensors, on the twin; twinsert-server runs on the ur backend against it exactly as against a
# real cell: cell.startup powers the arms on, releases the brakes, activates the grippers and
# sends the control program; `assemble` then plans, executes and inserts with every command
# going over RTDE, the reverse interface, the dashboard and the gripper socket. A physical cell
# has no scene, so the parts' poses are given to `assemble` (here read from the emulator's twin).
# TWINSERT_URSIM_PACING=realtime runs the controllers at real time, as a robot does (the default,
# lockstep, lets the controllers' clock run as fast as the PC answers).
set -euo pipefail
build_dir=${1:-build}
port=${TWINSERT_DEMO_PORT:-7421}
pacing=${TWINSERT_URSIM_PACING:-lockstep}
out="$build_dir/demo-ur"
mkdir -p "$out"
export PYTHONPATH="$PWD/clients/python${PYTHONPATH:+:$PYTHONPATH}"
cli=(python3 -m twinsert --port "$port")

pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

echo "== twinsert-ursim: two emulated UR3 (CB3) controllers on the twin, manifold parts on the table (seed 4)"
rm -f "$out/ready.json"
"$build_dir/ursim/twinsert-ursim" --cell assets/cells/dual_ur3_ursim.json --free-ports --pacing "$pacing" \
  --scene '{"scenario": "table", "assembly": "manifold", "seed": 4}' --write-cell "$out/cell.json" \
  > "$out/ready.json" 2> "$out/ursim.log" &
pids+=($!)
for _ in $(seq 1 200); do [ -s "$out/ready.json" ] && break; sleep 0.05; done
[ -s "$out/ready.json" ] || { echo "twinsert-ursim did not start (see $out/ursim.log)"; exit 1; }
python3 - "$out/ready.json" "$out/cell.json" "$pacing" "$out/initial.json" <<'PY'
import json, socket, sys
ready = json.loads(open(sys.argv[1]).readline())
for arm in ready["arms"]:
    print("  %-5s controller at %s: RTDE %d, dashboard %d, gripper %d, FT300 %d"
          % (arm["name"], arm["address"], arm["ports"]["rtde"], arm["ports"]["dashboard"],
             arm["ports"]["gripper"], arm["ports"]["ft300"]))
cell = json.load(open(sys.argv[2]))
for arm in cell["arms"]:
    arm["ur"]["reverse_port"] = 0  # the PC picks free ports; the program is told which
    if sys.argv[3] == "lockstep":
        arm["ur"]["stale_timeout_s"] = 2.0  # the emulated clock waits for the PC: not wall time
json.dump(cell, open(sys.argv[2], "w"), indent=1)
# The parts' poses, as a vision system would give them, from the emulator's control socket.
host, port = ready["control"].split(":")
s = socket.create_connection((host, int(port)))
s.sendall(b'{"method": "state"}\n')
buf = b""
while b"\n" not in buf:
    buf += s.recv(65536)
parts = {p["name"]: {"position": p["position"], "quaternion_xyzw": p["quaternion_xyzw"]}
         for p in json.loads(buf.split(b"\n")[0])["parts"]}
json.dump({"mating": parts["manifold_mating"], "assembly": parts["manifold_assembly"]}, open(sys.argv[4], "w"))
PY

rm -rf "$out/journal"
"$build_dir/server/twinsert-server" --listen "127.0.0.1:$port" --backend ur --cell "$out/cell.json" \
  --journal "$out/journal" --log-level warn 2> "$out/server.log" &
pids+=($!)
for _ in $(seq 1 100); do
  "${cli[@]}" info > /dev/null 2>&1 && break
  sleep 0.1
done
echo "== cell.startup: power on, brake release, gripper activation, control program (External Control)"
"${cli[@]}" startup --within 60 | python3 -c '
import json, sys
r = json.load(sys.stdin)
for c in r["connections"]:
    print("  %-5s %s, controller %s, links %s" % (c["arm"], c["state"], c["controller_version"],
          " ".join(k for k, v in c["links"].items() if v)))'
echo "== assemble: plan, execute and insert over RTDE, the reverse interface, the dashboard and the gripper socket"
"${cli[@]}" assemble manifold --initial "$out/initial.json" --seed 4 --wait 1800 > "$out/manifold_job.json"
python3 scripts/job_summary.py "$out/manifold_job.json" "UR s"
