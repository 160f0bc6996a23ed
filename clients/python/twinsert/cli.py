"""twinsert command line: talk to a twinsert server.

    twinsert [--host H] [--port P] [--token-file F] COMMAND ...
    commands: info, state, reset, insert, jobs, status, cancel, trace
"""

import argparse
import json
import sys

from .client import Client, TwinsertError
from .plot import trace_svg


def _print(obj):
    print(json.dumps(obj, indent=2, sort_keys=True))


def _kv_numbers(pairs, what):
    out = {}
    for item in pairs or []:
        if "=" not in item:
            raise SystemExit("%s %r: expected NAME=VALUE" % (what, item))
        name, value = item.split("=", 1)
        try:
            out[name] = float(value)
        except ValueError:
            out[name] = value  # e.g. impedance_law=paper; the server validates it
    return out


def plan_summary(r):
    """The parts of a plan answer a person reads: ids, times per stage, grasp changes."""
    plan = r.get("plan", {})
    out = {k: r[k] for k in ("plan_id", "id", "state", "initial_poses_from") if k in r}
    out["planning_time_s"] = r.get("planning", {}).get("total_time_s")
    for k in ("mating_arm", "assembly_arm", "handovers", "placements", "perpendicular_handover",
              "best_handover_angle_deg", "estimated_duration_s", "warnings"):
        if k in plan:
            out[k] = plan[k]
    # In execution order (a list: JSON objects lose their order when printed sorted).
    out["stages"] = [[s["name"], round(s["estimated_time_s"], 2)] for s in plan.get("stages", [])]
    return out


def build_parser():
    p = argparse.ArgumentParser(prog="twinsert", description="Client for the twinsert server.")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=7420)
    p.add_argument("--token-file", help="file whose first line is the server's token")
    p.add_argument("--timeout", type=float, default=10.0, help="connect timeout, s")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("info", help="server name, version, backend")
    sub.add_parser("describe", help="arms, limits, frames, parts, assemblies")
    sub.add_parser("state", help="current cell state")
    r = sub.add_parser("reset", help="reset the twin scene")
    r.add_argument("--seed", type=int)
    r.add_argument("--scenario", help="empty, square_hole, insertion (a part held at pre-assembly) or table "
                                      "(both parts of an assembly at random stable poses on the table)")
    r.add_argument("--assembly", help="insertion/table scenario: square_peg (insertion only) or a part-library assembly")
    r.add_argument("--arm", choices=["left", "right"])
    r.add_argument("--hole-offset", type=float, nargs=2, metavar=("X", "Y"),
                   help="insertion scenario: true hole offset from the plan, m, in the plane")
    r.add_argument("--error", action="append", metavar="NAME=VALUE", help="error injection setting")
    i = sub.add_parser("insert", help="start a compliant insertion at the current pose")
    i.add_argument("arm", choices=["left", "right"])
    i.add_argument("--assembly")
    i.add_argument("--approach", type=float, help="approach distance, m")
    i.add_argument("--depth", type=float, help="insertion depth, m")
    i.add_argument("--tolerance", type=float, help="depth tolerance, m")
    i.add_argument("--direction", type=float, nargs=3, metavar=("X", "Y", "Z"))
    i.add_argument("--param", action="append", metavar="NAME=VALUE", help="insertion parameter override")
    i.add_argument("--wait", type=float, metavar="S", help="wait up to S seconds for the result")
    pl = sub.add_parser("plan", help="plan the assembly job from the twin's part poses (prints a summary)")
    pl.add_argument("assembly")
    pl.add_argument("--initial", metavar="FILE", help='JSON {"mating": pose, "assembly": pose} of the parts')
    pl.add_argument("--seed", type=int)
    pl.add_argument("--time-budget", type=float)
    pl.add_argument("--perpendicular", choices=["required", "preferred", "off"])
    pl.add_argument("--json", metavar="OUT", help="write the whole plan (with steps) to OUT")
    ex = sub.add_parser("execute", help="run a stored plan (no insertion)")
    ex.add_argument("plan_id")
    ex.add_argument("--wait", type=float, metavar="S", help="wait up to S seconds for the result")
    a = sub.add_parser("assemble", help="plan, execute and insert: the whole job")
    a.add_argument("assembly")
    a.add_argument("--initial", metavar="FILE",
                   help='JSON {"mating": pose, "assembly": pose} of the parts (a physical cell has no scene)')
    a.add_argument("--seed", type=int)
    a.add_argument("--time-budget", type=float)
    a.add_argument("--perpendicular", choices=["required", "preferred", "off"])
    a.add_argument("--param", action="append", metavar="NAME=VALUE", help="insertion parameter override")
    a.add_argument("--wait", type=float, metavar="S", help="wait up to S seconds for the result")
    su = sub.add_parser("startup", help="physical cell: power on, brake release, start the program, wait until ready")
    su.add_argument("--arm", choices=["left", "right"])
    su.add_argument("--within", type=float, default=120.0, metavar="S", help="fail unless ready within S seconds")
    un = sub.add_parser("unlock", help="leave a protective stop (the cell restarts its program)")
    un.add_argument("arm", choices=["left", "right"])
    j = sub.add_parser("jobs", help="list jobs")
    j.add_argument("--state")
    s = sub.add_parser("status", help="one job's record")
    s.add_argument("job")
    c = sub.add_parser("cancel", help="cancel a job")
    c.add_argument("job")
    w = sub.add_parser("wait", help="wait for a job to finish")
    w.add_argument("job")
    w.add_argument("--timeout", type=float, default=60.0)
    t = sub.add_parser("trace", help="a job's trace (JSON lines, or an SVG plot)")
    t.add_argument("job")
    t.add_argument("--plot", metavar="OUT.svg", help="write x, y, z and force against time as SVG")
    return p


def run(args):
    token = None
    if args.token_file:
        with open(args.token_file, encoding="utf-8") as f:
            token = f.readline().strip()
    with Client.connect(args.host, args.port, timeout=args.timeout, token=token) as c:
        cmd = args.command
        if cmd == "info":
            _print(c.info())
        elif cmd == "describe":
            _print(c.describe())
        elif cmd == "state":
            _print(c.state())
        elif cmd == "reset":
            params = {}
            if args.seed is not None:
                params["seed"] = args.seed
            if args.scenario:
                params["scenario"] = args.scenario
            if args.error:
                params["errors"] = _kv_numbers(args.error, "--error")
            if args.assembly:
                params["assembly"] = args.assembly
            if args.arm:
                params["arm"] = args.arm
            if args.hole_offset:
                params["scene_errors"] = {"hole_offset_m": list(args.hole_offset)}
            _print(c.call("scene.reset", **params))
        elif cmd == "insert":
            goal = {}
            if args.approach is not None:
                goal["approach_distance_m"] = args.approach
            if args.depth is not None:
                goal["insertion_depth_m"] = args.depth
            if args.tolerance is not None:
                goal["depth_tolerance_m"] = args.tolerance
            if args.direction:
                goal["direction"] = args.direction
            job = c.insert(args.arm, assembly=args.assembly, goal=goal or None,
                           parameters=_kv_numbers(args.param, "--param") or None)
            if args.wait is None:
                _print({"id": job})
            else:
                _print(c.wait(job, args.wait))
        elif cmd in ("plan", "assemble"):
            options = {}
            if args.seed is not None:
                options["seed"] = args.seed
            if args.time_budget is not None:
                options["time_budget_s"] = args.time_budget
            if args.perpendicular:
                options["perpendicular_handover"] = args.perpendicular
            initial = None
            if args.initial:
                with open(args.initial, encoding="utf-8") as f:
                    initial = json.load(f)
            if cmd == "plan":
                r = c.plan(args.assembly, initial=initial, options=options or None, include_steps=bool(args.json))
                if args.json:
                    with open(args.json, "w", encoding="utf-8") as f:
                        json.dump(r, f, indent=1)
                _print(plan_summary(r))
            else:
                r = c.assemble(args.assembly, initial=initial, options=options or None,
                               parameters=_kv_numbers(args.param, "--param") or None)
                if args.wait is None:
                    _print(plan_summary(r))
                else:
                    _print({"plan": plan_summary(r), "job": c.wait(r["id"], args.wait)})
        elif cmd == "execute":
            job = c.execute(args.plan_id)
            _print({"id": job} if args.wait is None else c.wait(job, args.wait))
        elif cmd == "startup":
            params = {"timeout_s": args.within}
            if args.arm:
                params["arm"] = args.arm
            _print(c.call("cell.startup", timeout=args.within + 10.0, **params))
        elif cmd == "unlock":
            _print(c.call("cell.unlock_protective_stop", arm=args.arm))
        elif cmd == "jobs":
            for job in c.jobs(args.state):
                result = job.get("result") or {}
                print("%-10s %-12s %-14s %s" % (job["id"], job["state"], result.get("reason", ""), job.get("message", "")))
        elif cmd == "status":
            _print(c.status(args.job))
        elif cmd == "cancel":
            _print(c.cancel(args.job))
        elif cmd == "wait":
            _print(c.wait(args.job, args.timeout))
        elif cmd == "trace":
            samples = c.trace(args.job)
            if args.plot:
                with open(args.plot, "w", encoding="utf-8") as f:
                    f.write(trace_svg(samples, title="%s: %d samples" % (args.job, len(samples))))
                print("wrote %s (%d samples)" % (args.plot, len(samples)))
            else:
                for s in samples:
                    print(json.dumps(s))
    return 0


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except TwinsertError as e:
        print("twinsert: %s" % e, file=sys.stderr)
        return 1
    except OSError as e:
        print("twinsert: cannot reach %s:%d: %s" % (args.host, args.port, e), file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
