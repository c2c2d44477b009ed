#include "services/dds/ros_interface.h"

#include <unistd.h>

#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "services/common/config.h"

namespace behact::dds {
namespace {

// Writes configs/cell.json with a "ros" section to a temporary file and returns its path.
std::string WriteCell(const nlohmann::json& ros) {
  auto base = LoadJsonFile(ResolveProjectPath("configs/cell.json"));
  EXPECT_TRUE(base.ok()) << base.status().ToString();
  nlohmann::json doc = *base;
  doc["robot"]["urdf"] = ResolveProjectPath(doc["robot"]["urdf"].get<std::string>());
  if (!ros.is_null()) doc["ros"] = ros;
  const std::string path = "/tmp/behact_ros_interface_test_" + std::to_string(getpid()) + ".json";
  std::ofstream(path) << doc.dump(2);
  return path;
}

TEST(RosInterfaceTest, DefaultsAreTheTopicsOfTheShippedCell) {
  auto ros = LoadRosInterface(ResolveProjectPath("configs/cell.json"));
  ASSERT_TRUE(ros.ok()) << ros.status().ToString();
  EXPECT_EQ(ros->DdsTopic(ros->joint_states), "rt/joint_states");
  EXPECT_EQ(ros->DdsTopic(ros->joint_trajectory), "rt/joint_trajectory_controller/joint_trajectory");
  EXPECT_EQ(ros->DdsTopic(ros->suction_command), "rt/suction/command");
  EXPECT_EQ(ros->DdsTopic(ros->tf_static), "rt/tf_static");
  EXPECT_EQ(ros->suction, SuctionInterface::kBehactMsgs);
  ASSERT_NE(ros->Camera("front"), nullptr);
  EXPECT_EQ(ros->DdsTopic(ros->Camera("front")->depth), "rt/camera/front/depth/image_raw");
  EXPECT_EQ(ros->Camera("side"), nullptr);
}

TEST(RosInterfaceTest, NamespaceAppliesToRelativeNamesOnly) {
  const std::string path = WriteCell({{"namespace", "/cell1"},
                                      {"joint_trajectory", "scaled_joint_trajectory_controller/joint_trajectory"},
                                      {"tf_static", "/tf_static"},
                                      {"suction", {{"interface", "std_msgs/Bool"}, {"command", "tool/suction_on"}}},
                                      {"cameras", {{"front", {{"depth", "/camera/camera/depth/image_rect_raw"}}}}}});
  auto ros = LoadRosInterface(path);
  ASSERT_TRUE(ros.ok()) << ros.status().ToString();
  EXPECT_EQ(ros->DdsTopic(ros->joint_states), "rt/cell1/joint_states");
  EXPECT_EQ(ros->DdsTopic(ros->joint_trajectory), "rt/cell1/scaled_joint_trajectory_controller/joint_trajectory");
  EXPECT_EQ(ros->DdsTopic(ros->tf_static), "rt/tf_static");
  EXPECT_EQ(ros->suction, SuctionInterface::kStdBool);
  EXPECT_EQ(ros->DdsTopic(ros->suction_command), "rt/cell1/tool/suction_on");
  EXPECT_EQ(ros->DdsTopic(ros->Camera("front")->depth), "rt/camera/camera/depth/image_rect_raw");
  EXPECT_EQ(ros->DdsTopic(ros->Camera("front")->color), "rt/cell1/camera/front/color/image_raw");
  std::remove(path.c_str());
}

TEST(RosInterfaceTest, BadSectionsAreRefusedNamingTheKey) {
  const struct {
    nlohmann::json ros;
    std::string key;
  } cases[] = {
      {{{"namespace", "cell1"}}, "ros.namespace"},
      {{{"joint_states", "joint states"}}, "ros.joint_states"},
      {{{"joint_states", "a//b"}}, "ros.joint_states"},
      {{{"joint_states", "9lives"}}, "ros.joint_states"},
      {{{"suction", {{"interface", "vacuum"}}}}, "ros.suction.interface"},
      {{{"cameras", {{"rear", {{"color", "rear/image"}}}}}}, "ros.cameras.rear"},
      {{{"joint_states", "tf_static"}}, "ros.tf_static"},
  };
  for (const auto& c : cases) {
    const std::string path = WriteCell(c.ros);
    auto ros = LoadRosInterface(path);
    ASSERT_FALSE(ros.ok()) << c.ros.dump();
    EXPECT_NE(ros.status().message().find("'" + c.key), std::string::npos) << ros.status().ToString();
    std::remove(path.c_str());
  }
}

TEST(RosInterfaceTest, ValidatesRosNames) {
  EXPECT_TRUE(IsValidRosName("joint_states"));
  EXPECT_TRUE(IsValidRosName("/ur/joint_states"));
  EXPECT_FALSE(IsValidRosName(""));
  EXPECT_FALSE(IsValidRosName("/"));
  EXPECT_FALSE(IsValidRosName("a/"));
  EXPECT_FALSE(IsValidRosName("a-b"));
}

}  // namespace
}  // namespace behact::dds
