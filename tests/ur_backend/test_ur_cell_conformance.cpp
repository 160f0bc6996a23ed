// The Cell conformance suite, unchanged, on UrCell over the UR protocols against the emulator:
// CB3 (125 Hz) and e-Series (500 Hz).
#include "emulated_ur_cell.hpp"
#include "twinsert/core/testkit/cell_interface_suite.hpp"

namespace twinsert::testing {
namespace {

template <ur::ControllerGeneration G>
struct UrOnEmulator {
  // The UR protocols carry no sequence number: a PC can answer a package after the next one left
  // (lock-step's hand-over from idle pacing decides which, as a real PC's latency does).
  static constexpr int kCommandLatencyCycles = 2;
  // The gripper is driven over the URCap's socket by UrCell's worker thread, in wall time.
  static constexpr bool kGripperOnWallClock = true;
  static std::unique_ptr<core::Cell> make() {
    ursim::EmulatorOptions o = emulatorOptions(G);
    // A loaded CI machine can keep the PC from answering for a while; the suite's exact clock
    // check wants no cycle missed. (Its tests never block the loop on the dashboard, which a
    // lock-step cycle would wait out.)
    o.lockstep_grace_s = 5.0;
    auto cell = std::make_unique<EmulatedUrCell>(std::move(o));
    cell->startup();
    return cell;
  }
};

using Cb3 = UrOnEmulator<ur::ControllerGeneration::Cb3>;
using ESeries = UrOnEmulator<ur::ControllerGeneration::ESeries>;

}  // namespace
}  // namespace twinsert::testing

namespace twinsert::core::testing {
INSTANTIATE_TYPED_TEST_SUITE_P(UrCb3, CellInterfaceSuite, twinsert::testing::Cb3);
INSTANTIATE_TYPED_TEST_SUITE_P(UrESeries, CellInterfaceSuite, twinsert::testing::ESeries);
}  // namespace twinsert::core::testing
