#!/usr/bin/env python3
"""Prints an `assemble` job's result as the demos show it: the plan, its stages planned and
executed beside the paper's, and the insertion. Usage: job_summary.py JOB.json [COLUMN] (the CLI's
`assemble --wait` output; COLUMN names the executed-time column, default "twin s")."""
import json, sys
doc = json.load(open(sys.argv[1]))
column = sys.argv[2] if len(sys.argv) > 2 else "twin s"
plan, job = doc["plan"], doc["job"]
print("plan %s: planned in %.2f s; mating part by the %s arm, %d handover(s) (perpendicular: %s), %d placement(s)"
      % (plan["plan_id"], plan["planning_time_s"], plan["mating_arm"], plan["handovers"],
         plan["perpendicular_handover"], plan["placements"]))
for w in plan.get("warnings", []):
    print("  warning:", w)
r = job.get("result") or {}
ex = r.get("execution") or {}
done = {s["name"]: s["duration_s"] for s in ex.get("stages", [])}
print("  %-22s %10s %10s" % ("stage", "planned s", column))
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
