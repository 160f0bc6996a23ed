// The feature contact model's geometry (twin/src/feature_contact.hpp): the exact signed distances
// it is built on, and its description of every assembly of the part library.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "feature_contact.hpp"
#include "twinsert/core/part_model.hpp"
#include "twinsert/twin/part_spec.hpp"

namespace twinsert::twin::detail {
namespace {

TEST(FeatureGeometry, ChamferedCornerDistanceIsExactInsideAndOutside) {
  const double c = 0.5;
  double gx = 0.0, gy = 0.0;
  // Deep in the wall, nearest the side wall.
  EXPECT_DOUBLE_EQ(chamferedCornerDistance(0.2, 3.0, c, gx, gy), -0.2);
  EXPECT_DOUBLE_EQ(gx, -1.0);
  EXPECT_DOUBLE_EQ(gy, 0.0);
  // Under the entry face.
  EXPECT_DOUBLE_EQ(chamferedCornerDistance(3.0, 0.1, c, gx, gy), -0.1);
  EXPECT_DOUBLE_EQ(gy, -1.0);
  // Behind the chamfer: (x + y - c) / sqrt 2, normal along the chamfer's.
  EXPECT_NEAR(chamferedCornerDistance(0.4, 0.4, c, gx, gy), -0.3 / std::sqrt(2.0), 1e-15);
  EXPECT_NEAR(gx, -1.0 / std::sqrt(2.0), 1e-15);
  // In the cavity beside the wall, above the entry face, and off the chamfer's corner.
  EXPECT_DOUBLE_EQ(chamferedCornerDistance(-0.1, 2.0, c, gx, gy), 0.1);
  EXPECT_DOUBLE_EQ(gx, -1.0);
  EXPECT_DOUBLE_EQ(chamferedCornerDistance(2.0, -0.3, c, gx, gy), 0.3);
  // Nearest the chamfer's middle, (0.3, 0.2): the face's and the wall's corners are farther.
  EXPECT_NEAR(chamferedCornerDistance(-0.3, -0.4, c, gx, gy), 0.6 * std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(gx, -1.0 / std::sqrt(2.0), 1e-12);
  // No chamfer: a square corner.
  EXPECT_NEAR(chamferedCornerDistance(-0.3, -0.4, 0.0, gx, gy), 0.5, 1e-15);
}

TEST(FeatureGeometry, ProfilesMeasureTrueDistances) {
  Eigen::Vector2d g;
  const Profile circle = Profile::circle(0.003);
  EXPECT_NEAR(circle.distance({0.0031, 0.0}, g), 1e-4, 1e-15);
  EXPECT_NEAR(g.x(), 1.0, 1e-15);
  EXPECT_NEAR(circle.distance({0.0, -0.002}, g), -0.001, 1e-15);
  const Profile square = Profile::polygon({{-1, -1}, {1, -1}, {1, 1}, {-1, 1}});
  EXPECT_DOUBLE_EQ(square.distance({0.5, 0.2}, g), -0.5);
  EXPECT_DOUBLE_EQ(g.x(), 1.0);
  EXPECT_DOUBLE_EQ(square.distance({2.0, 3.0}, g), std::sqrt(5.0));  // off the corner
  // Clockwise input is taken counter-clockwise; a dent is refused.
  const Profile cw = Profile::polygon({{-1, 1}, {1, 1}, {1, -1}, {-1, -1}});
  EXPECT_DOUBLE_EQ(cw.distance({0.0, 0.0}, g), -1.0);
  EXPECT_THROW(Profile::polygon({{0, 0}, {2, 0}, {1, 0.2}, {2, 2}, {0, 2}}), std::invalid_argument);
  // Offset samples: a unit square grown by 0.5 has its corners at ±1.5, at most 0.3 apart.
  std::vector<size_t> corners;
  const auto pts = square.sample(0.5, 0.3, &corners);
  ASSERT_EQ(corners.size(), 4u);
  EXPECT_NEAR(pts[corners[0]].x(), -1.5, 1e-12);
  EXPECT_NEAR(pts[corners[0]].y(), -1.5, 1e-12);
  for (size_t i = 0; i < pts.size(); ++i) EXPECT_LE((pts[(i + 1) % pts.size()] - pts[i]).norm(), 0.3 + 1e-12);
}

// A manifold bore (6.2 mm, 0.5 mm chamfer, 12 mm deep) as the model sees it, in its own frame:
// material outside the true circle below the chamfer, nothing beyond its depth or its tile.
TEST(FeatureGeometry, HoleMaterialFollowsTheTrueCircleAndChamfer) {
  const core::AssemblyModel m = core::loadAssembly(TWINSERT_ASSETS_DIR "/parts/manifold");
  const PartSpec spec = partSpecFromModel(m.assembly, true);
  const PartSpec mate = partSpecFromModel(m.mating, false);
  auto model =
      makeFeaturePair(spec, core::Pose::Identity(), 1e-4, nullptr, mate, core::Pose::Identity(), 1e-4, nullptr);
  ASSERT_TRUE(model);
  const FeatureSolid* c1 = nullptr;
  for (const auto& f : model->a.features)
    if (f.name() == "c1") c1 = &f;
  ASSERT_TRUE(c1);
  EXPECT_FALSE(c1->isPeg());
  Eigen::Vector3d n;
  // The bore's feature z points into the part; the entry is at z = 0.
  EXPECT_NEAR(c1->signedDistance({0.0031, 0.0, 0.005}, n), 0.0, 1e-12);   // on the wall
  EXPECT_NEAR(c1->signedDistance({0.0, 0.0030, 0.005}, n), 1e-4, 1e-12);  // a peg's wall, 0.1 mm off
  EXPECT_NEAR(n.y(), -1.0, 1e-12);                                        // out of the material, towards the axis
  EXPECT_NEAR(c1->signedDistance({0.0032, 0.0, 0.005}, n), -1e-4, 1e-12);
  // On the chamfer halfway: 0.25 mm in and 0.25 mm down from the mouth's edge at r = 3.6 mm.
  EXPECT_NEAR(c1->signedDistance({0.00335, 0.0, 0.00025}, n), 0.0, 1e-12);
  EXPECT_NEAR(n.z(), -1.0 / std::sqrt(2.0), 1e-12);
  // Beyond the bore's depth: not this feature's material.
  EXPECT_TRUE(std::isinf(c1->signedDistance({0.004, 0.0, 0.013}, n)));
}

// Every assembly of the library gets a feature model, with every pair of its assembly file.
TEST(FeatureGeometry, EveryAssemblyHasAFeatureModelForEachPair) {
  for (const std::string& name : core::listAssemblies(TWINSERT_ASSETS_DIR "/parts")) {
    const core::AssemblyModel m = core::loadAssembly(std::string(TWINSERT_ASSETS_DIR "/parts/") + name);
    auto model = makeFeaturePair(partSpecFromModel(m.mating, false), core::Pose::Identity(), 1e-4, nullptr,
                                 partSpecFromModel(m.assembly, true), core::Pose::Identity(), 1e-4, nullptr);
    ASSERT_TRUE(model) << name;
    EXPECT_EQ(model->a.features.size(), m.pairs.size()) << name;
    EXPECT_EQ(model->b.features.size(), m.pairs.size()) << name;
    for (const auto* side : {&model->a, &model->b})
      for (const auto& f : side->features) EXPECT_FALSE(f.rings().empty()) << name << " " << f.name();
  }
}

// A hole tagged on a piece that reaches into its cavity (a floor) is not what the model assumes:
// the pair keeps the compound model.
TEST(FeatureGeometry, AWallPieceInsideTheCavityKeepsTheCompoundModel) {
  const core::AssemblyModel m = core::loadAssembly(TWINSERT_ASSETS_DIR "/parts/vacuum_tube");
  PartSpec hole = partSpecFromModel(m.assembly, true);
  core::CollisionGeometry floor;
  floor.type = core::GeometryType::Box;
  floor.box_size = Eigen::Vector3d(0.004, 0.004, 0.001);
  floor.T_link_geometry.translation() = Eigen::Vector3d(0.0, 0.0, 0.015);  // inside the bore
  hole.geometry.push_back(floor);
  hole.piece_features.push_back({"bore"});
  EXPECT_FALSE(makeFeaturePair(partSpecFromModel(m.mating, false), core::Pose::Identity(), 1e-4, nullptr, hole,
                               core::Pose::Identity(), 1e-4, nullptr));
}

}  // namespace
}  // namespace twinsert::twin::detail
