// Floater's mean value weights (core/mean_value.h): hand-built triangles with exact answers and the
// degenerate-angle rule.
#include "core/mean_value.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace pdemesh {
namespace {

// tan and atan2 are within an ulp or two; 1e-15 relative leaves margin.
constexpr double kRounding = 1e-15;

TEST(MeanValueShare, RightAngleGivesTanOfFortyFiveDegreesOverEachSide) {
  const MeanValueShare w = mean_value_share({0, 0, 0}, {2, 0, 0}, {0, 4, 0}, 0);
  EXPECT_NEAR(w.p, 1.0 / 2, kRounding);
  EXPECT_NEAR(w.q, 1.0 / 4, kRounding);
}

TEST(MeanValueShare, EquilateralTriangleAndOrientationDoNotMatter) {
  const Vec3 apex{1, 1, 1}, p{2, 1, 1}, q{1.5, 1 + std::sqrt(3.0) / 2, 1};
  const MeanValueShare w = mean_value_share(apex, p, q, 0);
  EXPECT_NEAR(w.p, 1 / std::sqrt(3.0), kRounding);
  EXPECT_NEAR(w.q, 1 / std::sqrt(3.0), kRounding);
  const MeanValueShare back = mean_value_share(apex, q, p, 0);  // the other orientation
  EXPECT_EQ(back.p, w.q);
  EXPECT_EQ(back.q, w.p);
}

TEST(MeanValueShare, FlatAngleIsClampedToAFiniteWeight) {
  // apex on the segment between p and q: theta = pi exactly.
  const MeanValueShare w = mean_value_share({0, 0, 0}, {-1, 0, 0}, {1, 0, 0}, 0);
  EXPECT_EQ(w.p, kMeanValueMaxTan);
  EXPECT_EQ(w.q, kMeanValueMaxTan);
  EXPECT_NEAR(kMeanValueMaxTan, std::tan(0.5 * (std::numbers::pi - 1e-9)), 1e-6 * kMeanValueMaxTan);
}

TEST(MeanValueShare, ZeroAngleContributesNothing) {
  const MeanValueShare w = mean_value_share({0, 0, 0}, {1, 0, 0}, {3, 0, 0}, 0);
  EXPECT_EQ(w.p, 0);
  EXPECT_EQ(w.q, 0);
}

TEST(MeanValueShare, NearlyFlatAngleKeepsItsDigits) {
  // 1e-5 short of flat: tan(theta / 2) = 1 / tan(5e-6), met to ~2e-11 (the rounding of q); the
  // one-sided |a x b| / (|a||b| + a.b) is off by 8e-8 here.
  const double delta = 1e-5;
  const Vec3 q{std::cos(std::numbers::pi - delta), std::sin(std::numbers::pi - delta), 0};
  const MeanValueShare w = mean_value_share({0, 0, 0}, {1, 0, 0}, q, 0);
  const double exact = 1 / std::tan(0.5 * delta);
  EXPECT_NEAR(w.p / exact, 1, 1e-9);
}

TEST(MeanValueShare, ObtuseAndAcuteAnglesAgreeWithTheHalfAngle) {
  for (double theta : {0.3, 1.2, std::numbers::pi / 2, 2.0, 3.0}) {
    const MeanValueShare w = mean_value_share({0, 0, 0}, {1, 0, 0}, {std::cos(theta), std::sin(theta), 0}, 0);
    EXPECT_NEAR(w.p / std::tan(0.5 * theta), 1, 1e-14) << theta;  // q rounded to doubles
  }
}

TEST(MeanValueShare, ZeroLengthSideContributesNothing) {
  const MeanValueShare w = mean_value_share({0, 0, 0}, {0, 0, 0}, {0, 1, 0}, 0);
  EXPECT_EQ(w.p, 0);
  EXPECT_EQ(w.q, 0);
}

TEST(MeanValueShare, SidesShorterThanTheFloorCountAsTheFloor) {
  const MeanValueShare w = mean_value_share({0, 0, 0}, {1e-20, 0, 0}, {0, 1, 0}, 1e-10);
  EXPECT_NEAR(w.p, 1 / 1e-10, 1 / 1e-10 * kRounding);
  EXPECT_NEAR(w.q, 1, kRounding);
}

}  // namespace
}  // namespace pdemesh
