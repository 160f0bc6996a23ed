"""The whole job through the server on the twin: the manifold connector's two parts at seeded
random stable poses on the table; `plan` then `execute` must bring the mating part to its
pre-assembly pose over the assembly part held in the other hand (ground truth), and `assemble`
(plan, execute, compliant insertion) must end with the connector mated. Minutes of wall time: the
twin simulates every contact of the 15-pin connector."""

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

    def test_manifold_assemble_mates_the_connector(self):
        server = ServerProcess(backend="twin", realtime=False)
        try:
            with server.client() as c:
                c.call("scene.reset", seed=5, scenario="table", assembly="manifold")
                r = c.assemble("manifold", options={"seed": 5})
                self.assertTrue(r["success"])
                rec = c.wait(r["id"], 1200)
                self.assertEqual(rec["state"], "succeeded", rec.get("message"))
                res = rec["result"]
                self.assertTrue(res["execution"]["reached_insertion"])
                self.assertTrue(res["insertion"]["success"], res["insertion"])
                self.assertLess(res["peak_force_n"], 40.0)
                # Ground truth: the mating part in the assembly part's frame where assembled.json
                # puts it when mated (T_assembly_mating: 20 mm along the assembly part's z).
                parts = c.state()["parts"]
                m, a = parts["manifold_mating"], parts["manifold_assembly"]
                R = quat_to_matrix(a["q"])
                d = [m["p"][i] - a["p"][i] for i in range(3)]
                rel = [sum(R[i][k] * d[i] for i in range(3)) for k in range(3)]  # R^T d
                self.assertLess(abs(rel[2] - 0.020), 0.0005, "depth: %s" % rel)
                self.assertLess((rel[0] ** 2 + rel[1] ** 2) ** 0.5, 0.0005, "lateral: %s" % rel)
                self.assertGreater(len(c.trace(r["id"])), 10)
        finally:
            server.stop()


if __name__ == "__main__":
    unittest.main()
