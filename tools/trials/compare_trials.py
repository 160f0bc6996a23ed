#!/usr/bin/env python3
"""Compares two twinsert-trials --json outputs trial by trial.

    compare_trials.py BEFORE.json AFTER.json [--tolerance X] [--ignore FIELD,...]

Used to show that a change of the controller or of the parameter files changes no behaviour: the
same task, the same strategies and, for every strategy, the same seeds with the same record
(success, failure, phase times, forces, true errors, ...). Numbers are equal when they differ by
at most --tolerance (default 0: bit for bit as JSON prints them). Prints each difference (strategy,
seed, field, both values), then a summary line; exit status 0 when the outputs agree, 1 when they
do not, 2 for a usage error or an unreadable file.
"""

import argparse
import json
import math
import sys


def strategies_of(report, path):
    """{strategy: {seed: trial}} of one output (one strategy, or {"strategies": [...]})."""
    if isinstance(report, dict) and "strategies" in report:
        runs = report["strategies"]
    elif isinstance(report, dict) and "per_trial" in report:
        runs = [report]
    else:
        raise ValueError("%s: not a twinsert-trials --json output" % path)
    out = {}
    for run in runs:
        name = run.get("strategy")
        trials = run.get("per_trial")
        if not isinstance(name, str) or not isinstance(trials, list):
            raise ValueError("%s: a strategy without a name or a per_trial list" % path)
        by_seed = {}
        for t in trials:
            if not isinstance(t, dict) or "seed" not in t:
                raise ValueError("%s: strategy %s has a trial without a seed" % (path, name))
            by_seed[t["seed"]] = t
        out[name] = by_seed
    return out


def differences(a, b, tolerance, path=""):
    """The paths at which two JSON values differ, with both values."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            sub = "%s.%s" % (path, key) if path else key
            if key not in a or key not in b:
                out.append((sub, a.get(key, "<missing>"), b.get(key, "<missing>")))
            else:
                out.extend(differences(a[key], b[key], tolerance, sub))
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [(path, a, b)]
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out.extend(differences(x, y, tolerance, "%s[%d]" % (path, i)))
        return out
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        if a == b or (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= tolerance):
            return []
        return [(path, a, b)]
    return [] if a == b else [(path, a, b)]


def main(argv):
    parser = argparse.ArgumentParser(description="Compare two twinsert-trials --json outputs trial by trial.")
    parser.add_argument("before")
    parser.add_argument("after")
    parser.add_argument("--tolerance", type=float, default=0.0, help="largest difference of two equal numbers")
    parser.add_argument("--ignore", default="", help="comma-separated trial fields left out of the comparison")
    args = parser.parse_args(argv)
    if not (args.tolerance >= 0.0 and math.isfinite(args.tolerance)):
        parser.error("--tolerance must be a finite number >= 0")
    ignored = {f for f in args.ignore.split(",") if f}
    try:
        runs = []
        for path in (args.before, args.after):
            with open(path, encoding="utf-8") as f:
                try:
                    report = json.load(f)
                except ValueError as e:
                    raise ValueError("%s: not JSON (%s)" % (path, e)) from e
            runs.append(strategies_of(report, path))
    except (OSError, ValueError) as e:
        print("compare_trials: %s" % e, file=sys.stderr)
        return 2
    before, after = runs
    found = []
    for name in sorted(set(before) | set(after)):
        if name not in before or name not in after:
            found.append((name, None, "strategy", name in before, name in after))
            continue
        seeds_a, seeds_b = before[name], after[name]
        for seed in sorted(set(seeds_a) | set(seeds_b)):
            if seed not in seeds_a or seed not in seeds_b:
                found.append((name, seed, "trial", seed in seeds_a, seed in seeds_b))
                continue
            a = {k: v for k, v in seeds_a[seed].items() if k not in ignored}
            b = {k: v for k, v in seeds_b[seed].items() if k not in ignored}
            for field, x, y in differences(a, b, args.tolerance):
                found.append((name, seed, field, x, y))
    for name, seed, field, x, y in found:
        print("%s seed %s: %s: %s -> %s" % (name, seed, field, json.dumps(x), json.dumps(y)))
    trials = sum(len(v) for v in before.values())
    differing = len({(n, s) for n, s, *_ in found})
    print("%d trials in %d strategies compared: %s" %
          (trials, len(before), "identical" if not found else "%d differ" % differing))
    return 0 if not found else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
