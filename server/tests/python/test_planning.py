"""The planning methods through the server: plan from the twin's table scene, plan.get, and the
errors a client gets for bad or infeasible requests. Execution of a whole job is in
../python_assembly (it takes minutes on the twin)."""

import time
import unittest

from twinsert import TwinsertError

from test_integration import ServerProcess


class Planning(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.server = ServerProcess(backend="twin", realtime=False)

    @classmethod
    def tearDownClass(cls):
        cls.server.stop()

    def test_plan_from_the_table_scene_has_a_perpendicular_handover(self):
        with self.server.client() as c:
            r = c.call("scene.reset", seed=4, scenario="table", assembly="manifold")
            self.assertEqual(r["parts"], ["manifold_mating", "manifold_assembly"])
            p = c.plan("manifold", options={"seed": 4})
            self.assertTrue(p["success"])
            self.assertEqual(p["initial_poses_from"], "scene")
            plan = p["plan"]
            self.assertTrue(plan["perpendicular_handover"], plan["warnings"])
            self.assertGreaterEqual(plan["best_handover_angle_deg"], 75.0)
            self.assertGreaterEqual(plan["handovers"], 1)
            self.assertNotEqual(plan["mating_arm"], plan["assembly_arm"])
            kinds = {s["kind"] for s in plan["steps"]}
            self.assertLessEqual({"joint_motion", "linear_move", "gripper_close", "gripper_open", "insertion"}, kinds)
            # The assembly part is moved by its own arm only (no handover for it).
            for s in plan["steps"]:
                if s["part"] == plan["assembly_part"] and s["kind"] != "gripper_open":
                    self.assertEqual(s["arm"], plan["assembly_arm"], s["label"])
            self.assertEqual(plan["steps"][-1]["kind"], "insertion")
            # Stored: plan.get returns the same plan; the same request plans the same way.
            got = c.call("plan.get", plan_id=p["plan_id"])
            self.assertEqual(got["plan"], plan)
            # Same seed, same scene: the same plan. (The parts resting on the table move by
            # nanometres between the calls, so numbers agree to rounding, not bit for bit.)
            again = c.plan("manifold", options={"seed": 4})
            key = lambda pl: [(s["kind"], s["arm"], s["label"]) for s in pl["steps"]]
            self.assertEqual(key(again["plan"]), key(plan))
            self.assertAlmostEqual(again["plan"]["estimated_duration_s"], plan["estimated_duration_s"], places=4)
            self.assertNotEqual(again["plan_id"], p["plan_id"])

    def test_running_plan_blocks_reset_and_cancels_cleanly(self):
        with self.server.client() as c:
            c.call("scene.reset", seed=4, scenario="table", assembly="manifold")
            p = c.plan("manifold", options={"seed": 4}, include_steps=False)
            job = c.execute(p["plan_id"])
            for _ in range(200):  # until it runs
                if c.status(job)["state"] == "running":
                    break
                time.sleep(0.01)
            with self.assertRaises(TwinsertError) as e:
                c.call("scene.reset", seed=1, scenario="empty")
            self.assertEqual(e.exception.kind, "busy")
            self.assertEqual(len(c.state()["parts"]), 2, "the scene must be untouched")
            c.cancel(job)
            rec = c.wait(job, 60)
            self.assertEqual(rec["state"], "cancelled", rec)
            self.assertEqual(rec["result"]["reason"], "stop_requested")
            # Stopped: the arms stand still afterwards (after braking).
            time.sleep(0.3)
            q0 = c.state()["arms"]
            time.sleep(0.2)
            q1 = c.state()["arms"]
            for arm in ("left", "right"):
                self.assertEqual(q0[arm]["q"], q1[arm]["q"])

    def test_errors_name_what_is_wrong(self):
        with self.server.client() as c:
            c.call("scene.reset", seed=4, scenario="table", assembly="manifold")
            with self.assertRaises(TwinsertError) as e:
                c.plan("no_such_thing")
            self.assertEqual(e.exception.kind, "not_found")
            self.assertIn("manifold", str(e.exception))  # lists what there is
            with self.assertRaises(TwinsertError) as e:
                c.plan("usb_a")  # not in the scene, and no initial poses given
            self.assertEqual(e.exception.kind, "invalid_params")
            self.assertIn("params.initial", str(e.exception))
            with self.assertRaises(TwinsertError) as e:
                c.plan("manifold", options={"perpendicular_handover": "maybe"})
            self.assertIn("perpendicular_handover", str(e.exception))
            with self.assertRaises(TwinsertError) as e:
                c.plan("manifold", options={"sede": 3})
            self.assertIn("sede", str(e.exception))
            with self.assertRaises(TwinsertError) as e:
                c.plan("manifold", goal={"position": [2.0, 0.0, 1.0], "quaternion_xyzw": [0, 0, 0, 1]},
                       options={"time_budget_s": 5.0})
            self.assertEqual(e.exception.kind, "infeasible")
            self.assertIn("goal", str(e.exception))
            self.assertEqual(e.exception.data["failure_kind"], "goal_out_of_reach", e.exception.data)
            with self.assertRaises(TwinsertError) as e:
                c.plan("manifold", goal={"position": [0.3, 0.0], "quaternion_xyzw": [0, 0, 0, 1]})
            self.assertIn("params.goal.position", str(e.exception))
            with self.assertRaises(TwinsertError) as e:
                c.execute("plan-999")
            self.assertEqual(e.exception.kind, "not_found")


if __name__ == "__main__":
    unittest.main()
