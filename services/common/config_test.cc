#include "services/common/config.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "services/common/cell_config.h"
#include "services/common/path_list.h"

namespace behact {
namespace {

std::string WriteTemp(const std::string& name, const std::string& text) {
  const auto path = std::filesystem::temp_directory_path() / ("behact_config_test_" + name);
  std::ofstream(path) << text;
  return path.string();
}

TEST(ConfigTest, MissingFileNamesTheFile) {
  auto r = LoadJsonFile("/nonexistent/cell.json");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  EXPECT_NE(r.status().message().find("/nonexistent/cell.json"), std::string::npos);
}

TEST(ConfigTest, MalformedJsonNamesTheFileAndPosition) {
  const std::string path = WriteTemp("bad.json", "{\"a\": 1,, }");
  auto r = LoadJsonFile(path);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find(path), std::string::npos);
  EXPECT_NE(r.status().message().find("byte"), std::string::npos);
}

TEST(ConfigTest, WrongTypeNamesKeyAndExpectedType) {
  nlohmann::json doc = nlohmann::json::parse(R"({"grid": {"dims": "big"}, "x": [1, "a", 3]})");
  ConfigReader r(doc, "cell.json");
  auto dims = r.GetInt("grid.dims");
  ASSERT_FALSE(dims.ok());
  EXPECT_EQ(dims.status().message(), "cell.json: key 'grid.dims': expected an integer, got string");
  auto missing = r.GetDouble("grid.size");
  EXPECT_EQ(missing.status().message(), "cell.json: key 'grid.size': missing (expected a number)");
  auto vec = r.GetVector3("x");
  EXPECT_EQ(vec.status().message(), "cell.json: key 'x': element 1: expected a number, got string");
  auto child = r.Child("grid");
  ASSERT_TRUE(child.ok());
  EXPECT_EQ(child->GetBool("dims").status().message(), "cell.json: key 'grid.dims': expected a boolean, got string");
}

TEST(ConfigTest, DefaultsApplyOnlyWhenAbsent) {
  nlohmann::json doc = nlohmann::json::parse(R"({"a": 2.5, "b": "x"})");
  ConfigReader r(doc, "f.json");
  Status err;
  EXPECT_EQ(r.GetDoubleOr("a", 1.0, &err), 2.5);
  EXPECT_EQ(r.GetDoubleOr("c", 1.0, &err), 1.0);
  EXPECT_TRUE(err.ok());
  EXPECT_EQ(r.GetIntOr("b", 3, &err), 3);
  EXPECT_FALSE(err.ok());
}

TEST(CellConfigTest, ShippedCellLoads) {
  auto cell = LoadCellConfig(DefaultCellConfigPath());
  ASSERT_TRUE(cell.ok()) << cell.status().ToString();
  EXPECT_EQ(cell->grid_dims, Eigen::Vector3i::Constant(100));
  EXPECT_EQ(cell->rotation_resolution_deg, 5.0);
  ASSERT_FALSE(cell->cameras.empty());
  const CameraConfig& cam = cell->cameras[0];
  // The front camera looks at the workspace: its centre projects inside the image.
  const Eigen::Vector3d centre = 0.5 * (cell->bounds.min_m + cell->bounds.max_m);
  const Eigen::Vector3d p = cam.T_base_camera.inverse() * centre;
  ASSERT_GT(p.z(), 0);
  const double u = cam.intrinsics.fx * p.x() / p.z() + cam.intrinsics.cx;
  const double v = cam.intrinsics.fy * p.y() / p.z() + cam.intrinsics.cy;
  EXPECT_GT(u, 0);
  EXPECT_LT(u, cam.intrinsics.width);
  EXPECT_GT(v, 0);
  EXPECT_LT(v, cam.intrinsics.height);
}

TEST(CellConfigTest, BadCellNamesFileAndKey) {
  const std::string path = WriteTemp("cell.json", R"({
    "robot": {"urdf": "models/ur5e_suction.urdf"},
    "workspace": {"bounds_min_m": [0, 0, 0], "bounds_max_m": [1, 1, "high"]},
    "cameras": []})");
  auto cell = LoadCellConfig(path);
  ASSERT_FALSE(cell.ok());
  EXPECT_NE(cell.status().message().find(path), std::string::npos);
  EXPECT_NE(cell.status().message().find("workspace.bounds_max_m"), std::string::npos);
}

TEST(CellConfigTest, LookAtBuildsAnOpticalFrame) {
  const Eigen::Isometry3d T = LookAt({0, -1, 1}, {0, 0, 0});
  const Eigen::Vector3d z = T.linear().col(2);
  EXPECT_TRUE(z.isApprox(Eigen::Vector3d(0, 1, -1).normalized()));
  EXPECT_NEAR(T.linear().determinant(), 1.0, 1e-12);
  EXPECT_LT(T.linear().col(1).z(), 0) << "image y points down";
}

TEST(PathListTest, SplitsResolvesAndRefusesEmptyEntries) {
  auto one = ResolveProjectPathList("configs/cell.json");
  ASSERT_TRUE(one.ok());
  ASSERT_EQ(one->size(), 1u);
  EXPECT_EQ((*one)[0], ResolveProjectPath("configs/cell.json"));
  auto two = ResolveProjectPathList("/abs/a.pt,configs/cell.json");
  ASSERT_TRUE(two.ok());
  ASSERT_EQ(two->size(), 2u);
  EXPECT_EQ((*two)[0], "/abs/a.pt");
  EXPECT_EQ(JoinPathList(*two), "/abs/a.pt," + ResolveProjectPath("configs/cell.json"));
  for (const char* bad : {"", "a.pt,,b.pt", "a.pt,", ",a.pt"}) {
    auto r = ResolveProjectPathList(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(r.status().message().find("empty path"), std::string::npos) << r.status().ToString();
  }
}

}  // namespace
}  // namespace behact
