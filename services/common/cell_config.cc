#include "services/common/cell_config.h"

#include <cmath>

#include <nlohmann/json.hpp>

#include "services/common/config.h"

namespace behact {

Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();  // optical axis
  Eigen::Vector3d x = z.cross(up);                        // image right
  if (x.norm() < 1e-9) x = z.unitOrthogonal();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);  // image down
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

std::string DefaultCellConfigPath() { return ResolveProjectPath("configs/cell.json"); }

namespace {

StatusOr<CameraConfig> ParseCamera(const ConfigReader& r) {
  CameraConfig cam;
  BEHACT_ASSIGN_OR_RETURN(cam.name, r.GetString("name"));
  BEHACT_ASSIGN_OR_RETURN(cam.intrinsics.width, r.GetInt("width"));
  BEHACT_ASSIGN_OR_RETURN(cam.intrinsics.height, r.GetInt("height"));
  if (cam.intrinsics.width < 8 || cam.intrinsics.height < 8 || cam.intrinsics.width > 4096 ||
      cam.intrinsics.height > 4096) {
    return r.Error("width", "image size must be within 8..4096 pixels");
  }
  BEHACT_ASSIGN_OR_RETURN(double fov_y_deg, r.GetDouble("fov_y_deg"));
  if (!(fov_y_deg > 1.0 && fov_y_deg < 170.0)) return r.Error("fov_y_deg", "must be in (1, 170) degrees");
  const double fy = 0.5 * cam.intrinsics.height / std::tan(0.5 * fov_y_deg * M_PI / 180.0);
  cam.intrinsics.fx = fy;
  cam.intrinsics.fy = fy;
  cam.intrinsics.cx = 0.5 * cam.intrinsics.width - 0.5;
  cam.intrinsics.cy = 0.5 * cam.intrinsics.height - 0.5;
  BEHACT_ASSIGN_OR_RETURN(Eigen::Vector3d eye, r.GetVector3("position_m"));
  BEHACT_ASSIGN_OR_RETURN(Eigen::Vector3d target, r.GetVector3("look_at_m"));
  if ((eye - target).norm() < 1e-6) return r.Error("look_at_m", "must differ from position_m");
  cam.T_base_camera = LookAt(eye, target);
  Status error;
  cam.depth_noise_std_m = r.GetDoubleOr("depth_noise_std_m", 0.0, &error);
  cam.max_range_m = r.GetDoubleOr("max_range_m", 3.0, &error);
  BEHACT_RETURN_IF_ERROR(error);
  if (cam.depth_noise_std_m < 0) return r.Error("depth_noise_std_m", "must be >= 0");
  return cam;
}

}  // namespace

StatusOr<CellConfig> LoadCellConfig(const std::string& path) {
  BEHACT_ASSIGN_OR_RETURN(nlohmann::json doc, LoadJsonFile(path));
  ConfigReader r(doc, path);
  CellConfig cell;
  cell.source = path;
  BEHACT_ASSIGN_OR_RETURN(std::string urdf, r.GetString("robot.urdf"));
  cell.urdf_path = ResolveProjectPath(urdf);
  Status error;
  cell.base_link = r.GetStringOr("robot.base_link", cell.base_link, &error);
  cell.tool_link = r.GetStringOr("robot.tool_link", cell.tool_link, &error);
  cell.table_height_m = r.GetDoubleOr("table.height_m", 0.0, &error);
  cell.rotation_resolution_deg = r.GetDoubleOr("grid.rotation_resolution_deg", 5.0, &error);
  BEHACT_RETURN_IF_ERROR(error);

  BEHACT_ASSIGN_OR_RETURN(cell.bounds.min_m, r.GetVector3("workspace.bounds_min_m"));
  BEHACT_ASSIGN_OR_RETURN(cell.bounds.max_m, r.GetVector3("workspace.bounds_max_m"));
  if (Status s = cell.bounds.Validate(); !s.ok()) return r.Error("workspace", s.message());

  const nlohmann::json* dims = r.Find("grid.dims");
  if (dims && dims->is_number_integer()) {
    cell.grid_dims = Eigen::Vector3i::Constant(dims->get<int>());
  } else if (dims && dims->is_array() && dims->size() == 3 && (*dims)[0].is_number_integer() &&
             (*dims)[1].is_number_integer() && (*dims)[2].is_number_integer()) {
    cell.grid_dims = {(*dims)[0].get<int>(), (*dims)[1].get<int>(), (*dims)[2].get<int>()};
  } else if (dims) {
    return r.Error("grid.dims", "expected an integer or an array of 3 integers");
  }
  if (Status s = cell.grid().Validate(); !s.ok()) return r.Error("grid.dims", s.message());
  if (auto b = RotationBinner::Create(cell.rotation_resolution_deg); !b.ok()) {
    return r.Error("grid.rotation_resolution_deg", b.status().message());
  }

  const nlohmann::json* cams = r.Find("cameras");
  if (!cams || !cams->is_array() || cams->empty()) {
    return r.Error("cameras", "expected a non-empty array of camera objects");
  }
  for (size_t i = 0; i < cams->size(); ++i) {
    const std::string key = "cameras[" + std::to_string(i) + "]";
    if (!(*cams)[i].is_object()) return r.Error(key, "expected an object");
    ConfigReader cr((*cams)[i], path + ": " + key);
    BEHACT_ASSIGN_OR_RETURN(CameraConfig cam, ParseCamera(cr));
    cell.cameras.push_back(std::move(cam));
  }
  return cell;
}

}  // namespace behact
