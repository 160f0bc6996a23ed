// The Cell conformance suite, unchanged, on UrCell over the UR protocols against the emulator:
// CB3 (125 Hz) and e-Series (500 Hz).
#include "emulated_ur_cell.hpp"
#include "twinsert/core/testkit/cell_interface_suite.hpp"

namespace twinsert::testing {
namespace {

template <ur::ControllerGeneration G>
struct UrOnEmulator {
  static std::unique_ptr<core::Cell> make() {
    auto cell = std::make_unique<EmulatedUrCell>(emulatorOptions(G));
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
