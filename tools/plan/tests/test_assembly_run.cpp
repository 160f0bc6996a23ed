// The whole job on the twin for the five connectors besides the manifold (the manifold's runs
// through the server in server_python_assembly_job): parts dropped at seeded random stable poses,
// plan from their true poses, execution through the Cell interface (grasps form where the parts
// really are), compliant insertion, and the ground truth must show each connector mated. Two
// seeds per assembly, ones that plan (the plan rates per assembly are in docs/planning.md).
#include <gtest/gtest.h>

#include <map>
#include <memory>
#include <ostream>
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

// Readable test output instead of the bytes of the struct.
void PrintTo(const Case& c, std::ostream* os) { *os << c.assembly << " seed " << c.seed; }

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

// The same with the twin's seeded error injection on: parts placed 1 mm / 2° off where they are
// dropped, and each grasp displaced 0.5 mm and turned 0.01 rad in the hand at closure. The plan
// still comes from the parts' true poses (as a camera would give them), so only the in-hand errors
// are left for the handover, the straight descent and the compliant phase to absorb.
TEST(AssemblyOnTwinWithErrors, GraspErrorsAreAbsorbed) {
  for (const Case& c : {Case{"power_plug", 1}, Case{"usb_a", 4}}) {
    const core::AssemblyModel model = core::loadAssembly(std::string(TWINSERT_ASSETS_DIR) + "/parts/" + c.assembly);
    const planning::AssemblyPlanner planner(cell(), model);
    AssemblyRunOptions o;
    o.seed = c.seed;
    o.twin.errors.part_position_sigma_m = 0.001;
    o.twin.errors.part_yaw_sigma_rad = 0.035;
    o.twin.errors.grasp_offset_sigma_m = 0.0005;
    o.twin.errors.grasp_rotation_sigma_rad = 0.01;
    const AssemblyRunResult r = runAssemblyOnTwin(cell(), model, planner, o);
    ASSERT_TRUE(r.plan.success) << c.assembly << ": " << r.plan.failure_reason;
    ASSERT_TRUE(r.executed) << c.assembly << ": " << r.failure;
    EXPECT_GT(r.preassembly_lateral_error_m, 1e-5) << c.assembly << ": the injected grasp error left no trace";
    EXPECT_TRUE(r.inserted) << c.assembly << ": " << r.failure << " (pre-assembly lateral error "
                            << r.preassembly_lateral_error_m << " m)";
  }
}

}  // namespace
}  // namespace twinsert::tools
