"""The whole job through the server on the twin: the manifold connector's two parts at seeded
random stable poses on the table, `plan`, then `execute`; the ground truth must show the mating
part at its pre-assembly pose over the assembly part held in the other hand. Minutes of wall time:
the twin simulates every contact of the 15-pin connector."""

import sys
import os
import unittest


sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "python"))
from test_integration import ServerProcess  # noqa: E402


def quat_to_matrix(q):
    x, y, z, w = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


class AssemblyJob(unittest.TestCase):
    def test_manifold_plan_executes_to_pre_assembly(self):
        server = ServerProcess(backend="twin", realtime=False)
        try:
            with server.client() as c:
                c.call("scene.reset", seed=4, scenario="table", assembly="manifold")
                p = c.plan("manifold", options={"seed": 4}, include_steps=False)
                self.assertTrue(p["success"])
                plan = p["plan"]
                job = c.execute(p["plan_id"])
                rec = c.wait(job, 1200)
                self.assertEqual(rec["state"], "succeeded", rec.get("message"))
                ex = rec["result"]["execution"]
                self.assertTrue(ex["reached_insertion"])
                self.assertLess(ex["duration_s"], plan["estimated_duration_s"] * 1.5 + 5.0)
                # Ground truth: the mating part where the plan put it, relative to the assembly part.
                parts = c.state()["parts"]
                m, a = parts[plan["mating_part"]], parts[plan["assembly_part"]]
                pre = plan["T_world_mating_preassembly"]["position"]
                goal = plan["T_world_assembly_goal"]["position"]
                err_m = sum((m["p"][i] - pre[i]) ** 2 for i in range(3)) ** 0.5
                err_a = sum((a["p"][i] - goal[i]) ** 2 for i in range(3)) ** 0.5
                self.assertLess(err_m, 0.002, "mating part %.2f mm from pre-assembly" % (1e3 * err_m))
                self.assertLess(err_a, 0.002, "assembly part %.2f mm from its goal" % (1e3 * err_a))
        finally:
            server.stop()


if __name__ == "__main__":
    unittest.main()
