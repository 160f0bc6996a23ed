#include "twinsert/server/backend.hpp"

#include <stdexcept>

#include "twinsert/server/mock_cell.hpp"

#include "twinsert/server/mirror_backend.hpp"
#include "twinsert/server/ur_backend.hpp"

#ifdef TWINSERT_SERVER_HAVE_TWIN
#include "twinsert/server/twin_backend.hpp"
#endif

namespace twinsert::server {

MatingError matingError(const core::Pose& T_world_assembly, const core::Pose& T_world_mating,
                        const core::Pose& T_assembly_mating_reference, const Eigen::Vector3d& direction_assembly) {
  const core::Pose T_assembly_mating = T_world_assembly.inverse() * T_world_mating;
  const Eigen::Vector3d d = T_assembly_mating.translation() - T_assembly_mating_reference.translation();
  const Eigen::Vector3d v = direction_assembly.normalized();
  MatingError e;
  e.axial_m = -d.dot(v);  // moving along the insertion direction closes the gap
  e.lateral_m = (d - d.dot(v) * v).norm();
  e.angle_rad =
      Eigen::AngleAxisd(T_assembly_mating_reference.linear().transpose() * T_assembly_mating.linear()).angle();
  return e;
}

protocol::Json Backend::reset(const protocol::ParamReader&) {
  throw protocol::ProtocolError(protocol::ErrorCode::NotSupported,
                                "scene.reset is not supported on the " + kind() + " backend (twin only)");
}

void Backend::requestStartup(int) {
  throw protocol::ProtocolError(protocol::ErrorCode::NotSupported,
                                "cell.startup is not supported on the " + kind() + " backend (physical cell only)");
}

namespace {

class MockBackend final : public Backend {
 public:
  explicit MockBackend(const core::CellDescription& cell) : description_(cell), cell_(cell) {}
  std::string kind() const override { return "mock"; }
  core::Cell& cell() override { return cell_; }
  const core::CellDescription& description() const override { return description_; }

 private:
  core::CellDescription description_;
  MockCell cell_;
};

}  // namespace

std::vector<std::string> availableBackends() {
#ifdef TWINSERT_SERVER_HAVE_TWIN
  return {"twin", "mock", "ur"};
#else
  return {"mock", "ur"};
#endif
}

std::unique_ptr<Backend> makeBackend(const std::string& kind, const core::CellDescription& cell) {
  if (kind == "mock") return std::make_unique<MockBackend>(cell);
  if (kind == "ur") return makeUrBackend(cell);
#ifdef TWINSERT_SERVER_HAVE_TWIN
  if (kind == "twin") return makeTwinBackend(cell);
#else
  if (kind == "twin")
    throw std::invalid_argument(
        "backend 'twin' is not available in this build (twin/ was not built with the server); use --backend mock");
#endif
  std::string names;
  for (const auto& n : availableBackends()) names += (names.empty() ? "" : ", ") + n;
  throw std::invalid_argument("unknown backend '" + kind + "'; available: " + names);
}

std::unique_ptr<Backend> makeMirror(std::unique_ptr<Backend> real, const core::CellDescription& cell,
                                    const std::string& parts_dir, const MirrorOptions& options) {
#ifdef TWINSERT_SERVER_HAVE_TWIN
  const double period = real->cell().controlPeriod();
  return makeMirroredBackend(std::move(real), makeTwinBackend(cell, period), parts_dir, options);
#else
  (void)real;
  (void)cell;
  (void)parts_dir;
  (void)options;
  throw std::invalid_argument("--mirror twin is not available in this build (twin/ was not built with the server)");
#endif
}

}  // namespace twinsert::server
