#include "services/wire/wire.h"

#include <gtest/gtest.h>

namespace behact::wire {
namespace {

RgbdFrame SmallFrame() {
  RgbdFrame f;
  f.camera_name = "front";
  f.intrinsics = {4, 3, 10, 10, 1.5, 1};
  f.rgb.assign(4 * 3 * 3, 7);
  f.depth_m.assign(12, 0.5f);
  f.T_base_camera.translation() = Eigen::Vector3d(0.1, -1, 0.6);
  return f;
}

TEST(WireTest, FrameRoundTrips) {
  v1::RgbdFrame msg;
  ToProto(SmallFrame(), &msg);
  auto back = FromProto(msg);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->rgb, SmallFrame().rgb);
  EXPECT_EQ(back->depth_m, SmallFrame().depth_m);
  EXPECT_TRUE(back->T_base_camera.isApprox(SmallFrame().T_base_camera));
}

TEST(WireTest, WrongSizesAndMissingIntrinsicsAreInvalid) {
  v1::RgbdFrame msg;
  ToProto(SmallFrame(), &msg);
  v1::RgbdFrame short_rgb = msg;
  short_rgb.set_rgb("abc");
  EXPECT_EQ(FromProto(short_rgb).status().code(), StatusCode::kInvalidArgument);
  v1::RgbdFrame no_fx = msg;
  no_fx.mutable_intrinsics()->set_fx(0);
  EXPECT_NE(FromProto(no_fx).status().message().find("intrinsics"), std::string::npos);
  v1::RgbdFrame no_pose = msg;
  no_pose.clear_base_from_camera();
  EXPECT_NE(FromProto(no_pose).status().message().find("extrinsics"), std::string::npos);
  v1::Observation empty;
  EXPECT_FALSE(FromProto(empty).ok());
}

TEST(WireTest, StatusMapsToGrpcCodes) {
  const grpc::Status g = ToGrpc(FailedPreconditionError("the arm is not homed"));
  EXPECT_EQ(g.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(FromGrpc(g).code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(ToProtoError(InvalidArgumentError("x")).code(), "invalid_argument");
}

TEST(WireTest, NonUnitQuaternionIsRejected) {
  v1::Pose p = ToProto(Eigen::Isometry3d::Identity());
  p.mutable_orientation()->set_w(2.0);
  EXPECT_FALSE(FromProto(p).ok());
}

}  // namespace
}  // namespace behact::wire
