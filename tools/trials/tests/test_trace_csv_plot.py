"""The trace CSV that twinsert-trials writes is read back by the plot tool (one format, both ends)."""

import csv
import os
import subprocess
import sys
import tempfile
import unittest


@unittest.skipUnless(os.environ.get("TWINSERT_TRIALS"), "TWINSERT_TRIALS names the twinsert-trials binary")
class TraceCsvPlot(unittest.TestCase):
    def test_a_trial_trace_plots_with_its_phases(self):
        with tempfile.TemporaryDirectory() as d:
            trace = os.path.join(d, "trace.csv")
            svg = os.path.join(d, "trace.svg")
            subprocess.run([os.environ["TWINSERT_TRIALS"], "--assembly", "square_peg", "--strategy", "paper",
                            "--trials", "1", "--seed", "3", "--trace-csv", trace],
                           check=True, capture_output=True, timeout=300)
            with open(trace, newline="", encoding="utf-8") as f:
                rows = list(csv.DictReader(f))
            self.assertGreater(len(rows), 10)
            self.assertEqual(rows[0]["phase"], "linear")
            self.assertIn("force_world_z", rows[0])
            p = subprocess.run([sys.executable, "-m", "twinsert.plot", trace, svg, "square peg"],
                               capture_output=True, text=True, timeout=120)
            self.assertEqual(p.returncode, 0, p.stderr)
            with open(svg, encoding="utf-8") as f:
                text = f.read()
            self.assertTrue(text.startswith("<svg"), text[:80])
            self.assertIn("spiral", text)
            # The paper's figures: position, and the sensor's force and torque, three axes each.
            for label in ("position", "force, sensor", "torque, sensor", ">Fz<", ">Mz<"):
                self.assertIn(label, text)


if __name__ == "__main__":
    unittest.main()
