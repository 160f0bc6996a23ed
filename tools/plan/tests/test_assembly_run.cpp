// The whole job on the twin for the five connectors besides the manifold (the manifold's runs
// through the server in server_python_assembly_job): parts dropped at seeded random stable poses,
// plan from their true poses, execution through the Cell interface (grasps form where the parts
// really are), compliant insertion, and the ground truth must show each connector mated. Two
// seeds per assembly, ones that plan (the plan rates per assembly are in docs/planning.md).
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <string>

#include "twinsert/core/cell.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/tools/assembly_run.hpp"

namespace twinsert::tools {
namespace {

const core::CellDescription& cell() {
  static const core::CellDescription c = core::loadCell(std::string(TWINSERT_ASSETS_DIR) + "/cells/dual_ur3.json");
  return c;
}

struct Case {
  std::string assembly;
  std::uint64_t seed;
};

class AssemblyOnTwin : public ::testing::TestWithParam<Case> {};

TEST_P(AssemblyOnTwin, PlansExecutesAndMates) {
  const Case& c = GetParam();
  const core::AssemblyModel model = core::loadAssembly(std::string(TWINSERT_ASSETS_DIR) + "/parts/" + c.assembly);
  const planning::AssemblyPlanner planner(cell(), model);
  AssemblyRunOptions o;
  o.seed = c.seed;
  const AssemblyRunResult r = runAssemblyOnTwin(cell(), model, planner, o);
  ASSERT_TRUE(r.plan.success) << r.plan.failure_reason;
  EXPECT_TRUE(r.plan.plan.handovers > 0 || !r.plan.plan.warnings.empty())
      << "the mating part's plan has no handover and says nothing about it";
  ASSERT_TRUE(r.executed) << r.failure;
  // The plan brought the mating part to pre-assembly within what the compliant phase absorbs.
  EXPECT_LT(r.preassembly_lateral_error_m, 0.0015);
  EXPECT_LT(r.preassembly_angle_error_rad, 0.035);
  EXPECT_TRUE(r.insertion.success) << r.insertion.message;
  EXPECT_TRUE(r.inserted) << "short " << r.final_depth_short_m << " m, lateral " << r.final_lateral_error_m << " m";
  EXPECT_LT(r.insertion.peak_force_n, 40.0);
}

INSTANTIATE_TEST_SUITE_P(Connectors, AssemblyOnTwin,
                         ::testing::Values(Case{"power_plug", 1}, Case{"power_plug", 2}, Case{"usb_a", 4},
                                           Case{"usb_a", 5}, Case{"rj45", 4}, Case{"rj45", 5}, Case{"vacuum_tube", 2},
                                           Case{"vacuum_tube", 4}, Case{"dsub25", 2}, Case{"dsub25", 3}),
                         [](const auto& p) { return p.param.assembly + "_seed" + std::to_string(p.param.seed); });

}  // namespace
}  // namespace twinsert::tools
