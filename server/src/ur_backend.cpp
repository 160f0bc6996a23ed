#include "twinsert/server/ur_backend.hpp"

#include "twinsert/ur/ur_cell.hpp"

namespace twinsert::server {

namespace {

class UrBackend final : public Backend {
 public:
  UrBackend(const core::CellDescription& cell, const ur::UrCellConfig& config)
      : description_(cell), cell_(cell, config) {}
  std::string kind() const override { return "ur"; }
  core::Cell& cell() override { return cell_; }
  const core::CellDescription& description() const override { return description_; }
  bool pacedByCell() const override { return true; }

  protocol::Json connections() const override {
    protocol::Json arms = protocol::Json::array();
    for (int i = 0; i < static_cast<int>(description_.arms.size()); ++i) {
      const ur::UrArmStatus s = cell_.status(i);
      arms.push_back({{"arm", s.arm},
                      {"state", std::string(ur::urArmPhaseName(s.phase))},
                      {"reason", s.reason},
                      {"robot_address", s.robot_address},
                      {"controller_version", s.controller_version},
                      {"links",
                       {{"rtde", s.rtde},
                        {"dashboard", s.dashboard},
                        {"gripper", s.gripper},
                        {"ft300", s.ft300},
                        {"program", s.program}}},
                      {"last_text_message", s.last_text_message},
                      {"missed_packages", s.missed_packages}});
    }
    return arms;
  }

  void requestStartup(int arm) override { cell_.requestStartup(arm); }

  StartupProgress startupProgress(int arm) const override {
    const ur::UrArmStatus s = cell_.status(arm);
    StartupProgress p;
    p.ready = s.phase == ur::UrArmPhase::Ready;
    p.finished = s.phase != ur::UrArmPhase::Starting;
    p.reason = s.reason;
    return p;
  }

 private:
  core::CellDescription description_;
  ur::UrCell cell_;
};

}  // namespace

std::unique_ptr<Backend> makeUrBackend(const core::CellDescription& cell) {
  return std::make_unique<UrBackend>(cell, ur::loadUrCellConfig(cell.source_file, cell));
}

}  // namespace twinsert::server
