"""compare_trials.py on small hand-made trial outputs: agreement, each kind of difference, bad input."""

import json
import os
import subprocess
import sys
import tempfile
import unittest

SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "compare_trials.py")


def trial(seed, success=True, total=1.25, reason=None):
    return {"seed": seed, "success": success, "failure": reason, "time_s": {"linear": 0.5, "total": total},
            "peak_force_n": 12.5, "hole_offset_mm": [0.25, -0.5]}


def run_of(strategy, trials):
    return {"task": "manifold", "strategy": strategy, "trials": len(trials), "per_trial": trials}


class CompareTrials(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()

    def tearDown(self):
        self.dir.cleanup()

    def write(self, name, report):
        path = os.path.join(self.dir.name, name)
        with open(path, "w", encoding="utf-8") as f:
            f.write(report if isinstance(report, str) else json.dumps(report))
        return path

    def compare(self, a, b, *extra):
        p = subprocess.run([sys.executable, SCRIPT, a, b, *extra], capture_output=True, text=True, timeout=60)
        return p.returncode, p.stdout + p.stderr

    def two_strategies(self, guided_trials):
        return {"task": "manifold", "strategies": [run_of("paper", [trial(1), trial(2)]),
                                                   run_of("guided", guided_trials)]}

    def test_identical_outputs_agree(self):
        a = self.write("a.json", self.two_strategies([trial(1), trial(2)]))
        b = self.write("b.json", self.two_strategies([trial(2), trial(1)]))  # order does not matter
        code, out = self.compare(a, b)
        self.assertEqual(code, 0, out)
        self.assertIn("4 trials in 2 strategies compared: identical", out)

    def test_a_changed_field_is_named_with_both_values(self):
        a = self.write("a.json", self.two_strategies([trial(1), trial(2)]))
        b = self.write("b.json", self.two_strategies([trial(1), trial(2, success=False, reason="jammed")]))
        code, out = self.compare(a, b)
        self.assertEqual(code, 1, out)
        self.assertIn('guided seed 2: success: true -> false', out)
        self.assertIn('guided seed 2: failure: null -> "jammed"', out)
        self.assertIn("1 differ", out)

    def test_a_number_differs_unless_within_the_tolerance(self):
        a = self.write("a.json", run_of("paper", [trial(1, total=1.25)]))
        b = self.write("b.json", run_of("paper", [trial(1, total=1.2500001)]))
        code, out = self.compare(a, b)
        self.assertEqual(code, 1, out)
        self.assertIn("time_s.total", out)
        code, out = self.compare(a, b, "--tolerance", "1e-6")
        self.assertEqual(code, 0, out)
        code, out = self.compare(a, b, "--ignore", "time_s")
        self.assertEqual(code, 0, out)

    def test_missing_seeds_and_strategies_are_differences(self):
        a = self.write("a.json", self.two_strategies([trial(1), trial(2)]))
        b = self.write("b.json", self.two_strategies([trial(1)]))
        code, out = self.compare(a, b)
        self.assertEqual(code, 1, out)
        self.assertIn("guided seed 2: trial", out)
        c = self.write("c.json", run_of("paper", [trial(1), trial(2)]))
        code, out = self.compare(a, c)
        self.assertEqual(code, 1, out)
        self.assertIn("guided seed None: strategy", out)

    def test_bad_input_is_a_usage_error_naming_the_file(self):
        a = self.write("a.json", run_of("paper", [trial(1)]))
        bad = self.write("bad.json", "{not json")
        code, out = self.compare(a, bad)
        self.assertEqual(code, 2, out)
        self.assertIn("bad.json", out)
        other = self.write("other.json", {"summary": {}})
        code, out = self.compare(a, other)
        self.assertEqual(code, 2, out)
        self.assertIn("not a twinsert-trials --json output", out)
        code, out = self.compare(a, os.path.join(self.dir.name, "missing.json"))
        self.assertEqual(code, 2, out)
        code, out = self.compare(a, a, "--tolerance", "-1")
        self.assertEqual(code, 2, out)


if __name__ == "__main__":
    unittest.main()
