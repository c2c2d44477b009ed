#include "services/wire/wire.h"

#include <cmath>
#include <cstring>

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

namespace behact::wire {

v1::Vector3 ToProto(const Eigen::Vector3d& v) {
  v1::Vector3 out;
  out.set_x(v.x());
  out.set_y(v.y());
  out.set_z(v.z());
  return out;
}

Eigen::Vector3d FromProto(const v1::Vector3& v) { return {v.x(), v.y(), v.z()}; }

v1::Quaternion ToProto(const Eigen::Quaterniond& q) {
  v1::Quaternion out;
  out.set_x(q.x());
  out.set_y(q.y());
  out.set_z(q.z());
  out.set_w(q.w());
  return out;
}

Eigen::Quaterniond FromProto(const v1::Quaternion& q) { return Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()); }

v1::Pose ToProto(const Eigen::Isometry3d& T) {
  v1::Pose out;
  *out.mutable_position_m() = ToProto(Eigen::Vector3d(T.translation()));
  *out.mutable_orientation() = ToProto(Eigen::Quaterniond(T.linear()));
  return out;
}

StatusOr<Eigen::Isometry3d> FromProto(const v1::Pose& p) {
  const Eigen::Vector3d t = FromProto(p.position_m());
  Eigen::Quaterniond q = FromProto(p.orientation());
  if (!t.allFinite() || !q.coeffs().allFinite()) return InvalidArgumentError("pose is not finite");
  if (std::abs(q.norm() - 1.0) > 1e-3) {
    return InvalidArgumentError("pose orientation must be a unit quaternion, norm is " + std::to_string(q.norm()));
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = q.normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

v1::Action ToProto(const Action& a) {
  v1::Action out;
  out.mutable_voxel()->set_x(a.voxel.x());
  out.mutable_voxel()->set_y(a.voxel.y());
  out.mutable_voxel()->set_z(a.voxel.z());
  out.mutable_rotation()->set_roll(a.rotation_bins.x());
  out.mutable_rotation()->set_pitch(a.rotation_bins.y());
  out.mutable_rotation()->set_yaw(a.rotation_bins.z());
  out.set_suction_on(a.suction_on);
  return out;
}

Action FromProto(const v1::Action& a) {
  Action out;
  out.voxel = {a.voxel().x(), a.voxel().y(), a.voxel().z()};
  out.rotation_bins = {a.rotation().roll(), a.rotation().pitch(), a.rotation().yaw()};
  out.suction_on = a.suction_on();
  return out;
}

v1::GridSpec ToProto(const VoxelGrid& grid, double rotation_resolution_deg) {
  v1::GridSpec out;
  *out.mutable_bounds_min_m() = ToProto(grid.bounds().min_m);
  *out.mutable_bounds_max_m() = ToProto(grid.bounds().max_m);
  out.mutable_dims()->set_x(grid.dims().x());
  out.mutable_dims()->set_y(grid.dims().y());
  out.mutable_dims()->set_z(grid.dims().z());
  out.set_rotation_resolution_deg(rotation_resolution_deg);
  return out;
}

void ToProto(const RgbdFrame& f, v1::RgbdFrame* out) {
  out->set_camera_name(f.camera_name);
  auto* in = out->mutable_intrinsics();
  in->set_width(f.intrinsics.width);
  in->set_height(f.intrinsics.height);
  in->set_fx(f.intrinsics.fx);
  in->set_fy(f.intrinsics.fy);
  in->set_cx(f.intrinsics.cx);
  in->set_cy(f.intrinsics.cy);
  *out->mutable_base_from_camera() = ToProto(f.T_base_camera);
  out->set_rgb(f.rgb.data(), f.rgb.size());
  out->set_depth_m(reinterpret_cast<const char*>(f.depth_m.data()), f.depth_m.size() * sizeof(float));
  out->set_stamp_ns(f.stamp_ns);
}

StatusOr<RgbdFrame> FromProto(const v1::RgbdFrame& f) {
  RgbdFrame out;
  out.camera_name = f.camera_name();
  const auto& in = f.intrinsics();
  if (in.width() == 0 || in.height() == 0 || in.width() > 8192 || in.height() > 8192) {
    return InvalidArgumentError("frame '" + f.camera_name() + "': missing or invalid image size " +
                                std::to_string(in.width()) + "x" + std::to_string(in.height()));
  }
  if (!(in.fx() > 0 && in.fy() > 0) || !std::isfinite(in.cx()) || !std::isfinite(in.cy())) {
    return InvalidArgumentError("frame '" + f.camera_name() + "': missing or invalid intrinsics (fx, fy must be > 0)");
  }
  out.intrinsics = {static_cast<int>(in.width()), static_cast<int>(in.height()), in.fx(), in.fy(), in.cx(), in.cy()};
  const size_t pixels = size_t{in.width()} * in.height();
  if (f.rgb().size() != pixels * 3) {
    return InvalidArgumentError("frame '" + f.camera_name() + "': rgb has " + std::to_string(f.rgb().size()) +
                                " bytes, expected " + std::to_string(pixels * 3));
  }
  if (f.depth_m().size() != pixels * sizeof(float)) {
    return InvalidArgumentError("frame '" + f.camera_name() + "': depth has " + std::to_string(f.depth_m().size()) +
                                " bytes, expected " + std::to_string(pixels * sizeof(float)));
  }
  if (!f.has_base_from_camera()) {
    return InvalidArgumentError("frame '" + f.camera_name() + "': missing camera extrinsics (base_from_camera)");
  }
  auto T = FromProto(f.base_from_camera());
  if (!T.ok()) return T.status().WithContext("frame '" + f.camera_name() + "' extrinsics");
  out.T_base_camera = *T;
  out.rgb.assign(f.rgb().begin(), f.rgb().end());
  out.depth_m.resize(pixels);
  std::memcpy(out.depth_m.data(), f.depth_m().data(), pixels * sizeof(float));
  out.stamp_ns = f.stamp_ns();
  return out;
}

void ToProto(const Observation& obs, v1::Observation* out) {
  out->clear_frames();
  for (const auto& f : obs.frames) ToProto(f, out->add_frames());
  out->set_suction_on(obs.suction_on);
  out->clear_joint_positions_rad();
  for (double q : obs.joint_positions_rad) out->add_joint_positions_rad(q);
  out->set_stamp_ns(obs.stamp_ns);
}

StatusOr<Observation> FromProto(const v1::Observation& obs) {
  if (obs.frames().empty()) return InvalidArgumentError("observation has no camera frames");
  Observation out;
  for (const auto& f : obs.frames()) {
    BEHACT_ASSIGN_OR_RETURN(RgbdFrame frame, FromProto(f));
    out.frames.push_back(std::move(frame));
  }
  out.suction_on = obs.suction_on();
  out.joint_positions_rad.assign(obs.joint_positions_rad().begin(), obs.joint_positions_rad().end());
  out.stamp_ns = obs.stamp_ns();
  return out;
}

grpc::Status ToGrpc(const Status& s) {
  if (s.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(static_cast<int>(s.code())), s.message());
}

Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return Status::Ok();
  return Status(static_cast<StatusCode>(static_cast<int>(s.error_code())), s.error_message());
}

v1::Error ToProtoError(const Status& s) {
  v1::Error e;
  e.set_code(std::string(StatusCodeName(s.code())));
  e.set_message(s.message());
  return e;
}

StatusOr<std::unique_ptr<grpc::Server>> StartGrpcServer(grpc::Service* service, const std::string& listen, int* port,
                                                        std::string_view service_name,
                                                        std::shared_ptr<grpc::ServerCredentials> credentials) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder builder;
  builder.AddListeningPort(listen, credentials ? credentials : grpc::InsecureServerCredentials(), port);
  builder.RegisterService(service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || *port == 0) return UnavailableError("cannot listen on " + listen);
  if (grpc::HealthCheckServiceInterface* health = server->GetHealthCheckService()) {
    health->SetServingStatus(true);
    if (!service_name.empty()) health->SetServingStatus(std::string(service_name), true);
  }
  return server;
}

}  // namespace behact::wire
