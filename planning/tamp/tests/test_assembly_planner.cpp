#include <gtest/gtest.h>

#include "twinsert/core/cell.hpp"
#include "twinsert/planning/assembly_planner.hpp"

namespace twinsert::planning {
namespace {
TEST(AssemblyPlanner, Placeholder) { SUCCEED(); }
}  // namespace
}  // namespace twinsert::planning
