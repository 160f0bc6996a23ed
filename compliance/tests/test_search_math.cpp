#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "twinsert/compliance/parameters.hpp"
#include "twinsert/compliance/search_math.hpp"

namespace twinsert::compliance {
namespace {

TEST(SearchMath, RodriguesIsTheRotationAboutTheAxis) {
  const Eigen::Vector3d v = Eigen::Vector3d(1, -2, 0.5).normalized();
  for (double theta : {0.0, 0.3, 1.7, -2.9}) {
    const Eigen::Matrix3d expected = Eigen::AngleAxisd(theta, v).toRotationMatrix();
    EXPECT_LT((rodrigues(theta, v) - expected).norm(), 1e-14) << theta;
  }
}

TEST(SearchMath, SpiralFollowsThePapersUpdate) {
  const Eigen::Vector3d v(0, 0, -1), centre(0.3, 0.1, 1.1);
  const double dtheta = 12.5 * M_PI / 180.0, pitch = 0.0003, r0 = 0.0003;
  const SpiralPath s(centre, v, r0, pitch, dtheta);
  const Eigen::Vector3d u = planeStartDirection(v);
  EXPECT_NEAR(u.dot(v), 0.0, 1e-15);
  EXPECT_NEAR(u.norm(), 1.0, 1e-15);
  // θ_{i+1} = θ_i + δθ and r_{i+1} = r_i + δr with one pitch per turn.
  double theta = 0.0, r = r0;
  for (long i = 0; i < 200; ++i) {
    const Eigen::Vector3d expected = centre + r * (rodrigues(theta, v) * u);
    ASSERT_LT((s.point(i) - expected).norm(), 1e-15) << i;
    ASSERT_NEAR((s.point(i) - centre).dot(v), 0.0, 1e-15) << "stays in the plane normal to v";
    theta += dtheta;
    r += pitch * dtheta / (2 * M_PI);
  }
  const long per_turn = static_cast<long>(std::lround(2 * M_PI / dtheta));
  EXPECT_NEAR(s.radius(per_turn) - s.radius(0), pitch * per_turn * dtheta / (2 * M_PI), 1e-15);
  EXPECT_THROW(SpiralPath(centre, v, r0, 0.0, dtheta), std::invalid_argument);
}

TEST(SearchMath, ImpedanceMatchesAHandComputedSequence) {
  // m = 1, c = 2, k = 3, dt = 0.1, F = 1, 1, 1, 0: denominators m/dt² + c/dt + k = 123.
  ImpedanceFilter paper(1.0, 2.0, 3.0, 0.1, ImpedanceLaw::Paper);
  ImpedanceFilter spring(1.0, 2.0, 3.0, 0.1, ImpedanceLaw::SpringToStart);
  paper.reset(Eigen::Vector3d::Zero());
  spring.reset(Eigen::Vector3d::Zero());
  const double forces[] = {1, 1, 1, 0};
  const double expected_paper[] = {1.0 / 123.0, 0.02286998479740895, 0.042983727477568255, 0.05933636380290101};
  const double expected_spring[] = {1.0 / 123.0, 0.022671690131535464, 0.042071249584199194, 0.056817121100571355};
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d f(forces[i], -2.0 * forces[i], 0.0);
    EXPECT_NEAR(paper.update(f).x(), expected_paper[i], 1e-15) << i;
    EXPECT_NEAR(paper.position().y(), -2.0 * expected_paper[i], 1e-15);
    EXPECT_NEAR(spring.update(f).x(), expected_spring[i], 1e-15) << i;
  }
  EXPECT_THROW(ImpedanceFilter(1, 1, 1, 0.0, ImpedanceLaw::Paper), std::invalid_argument);
}

TEST(SearchMath, SpringToStartSettlesAtForceOverStiffness) {
  ImpedanceFilter f(0.5, 1000.0, 500.0, 0.008, ImpedanceLaw::SpringToStart);
  f.reset(Eigen::Vector3d::Zero());
  for (int i = 0; i < 5000; ++i) f.update(Eigen::Vector3d(10, 0, 0));
  EXPECT_NEAR(f.position().x(), 10.0 / 500.0, 1e-9);
}

TEST(SearchMath, DeadBandSuppressesNoiseAndShortensLargerForces) {
  EXPECT_EQ(deadBand(Eigen::Vector3d(1, 1, 1), 3.0), Eigen::Vector3d::Zero());
  const Eigen::Vector3d f = deadBand(Eigen::Vector3d(0, 0, -10), 3.0);
  EXPECT_NEAR(f.z(), -7.0, 1e-15);
}

TEST(InsertionParameters, EveryNameSetsItsFieldAndBadValuesAreRefused) {
  InsertionParameters p;
  for (const NumericParameterInfo& info : numericInsertionParameters()) {
    const double mid = 0.5 * (info.min + info.max);
    setInsertionParameter(p, info.name, std::to_string(mid));
    EXPECT_NEAR(p.*(info.member), mid, 1e-6 * (1.0 + mid)) << info.name;
    EXPECT_THROW(setInsertionParameter(p, info.name, std::to_string(info.max * 2.0 + 1.0)), std::invalid_argument)
        << info.name;
  }
  setInsertionParameter(p, "impedance_law", "spring_to_start");
  EXPECT_EQ(p.impedance_law, ImpedanceLaw::SpringToStart);
  EXPECT_THROW(setInsertionParameter(p, "impedance_law", "stiff"), std::invalid_argument);
  EXPECT_THROW(setInsertionParameter(p, "contact_force_n", "12N"), std::invalid_argument);
  try {
    setInsertionParameter(p, "sprial_pitch_m", "0.001");
    FAIL() << "a misspelt name must be refused";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("spiral_pitch_m"), std::string::npos) << "lists the known names";
  }
  EXPECT_EQ(insertionParameterNames().size(), numericInsertionParameters().size() + choiceInsertionParameters().size());
}

}  // namespace
}  // namespace twinsert::compliance
