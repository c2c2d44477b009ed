#include "robot_bridge/bridge.h"

#include <fstream>
#include <iterator>

#include "robot_bridge/cell_obstacles.h"
#include "services/common/config.h"

namespace behact::bridge {

StatusOr<std::unique_ptr<Bridge>> Bridge::Create(const BridgeOptions& options) {
  std::unique_ptr<Bridge> b(new Bridge());
  BEHACT_ASSIGN_OR_RETURN(b->cell_, LoadCellConfig(ResolveProjectPath(options.cell_path)));
  BEHACT_ASSIGN_OR_RETURN(std::vector<BoxObstacle> obstacles, LoadCellObstacles(options.cell_path));
  BEHACT_ASSIGN_OR_RETURN(ArmModel model, ArmModel::FromUrdfFile(ResolveProjectPath(b->cell_.urdf_path),
                                                                 b->cell_.base_link, b->cell_.tool_link));
  b->model_ = std::make_unique<ArmModel>(std::move(model));
  DdsArmClientOptions arm;
  arm.domain_id = options.dds_domain;
  BEHACT_ASSIGN_OR_RETURN(arm.ros, dds::LoadRosInterface(ResolveProjectPath(options.cell_path)));
  arm.joint_names = b->model_->joint_names();
  arm.cameras = b->cell_.cameras;
  BEHACT_ASSIGN_OR_RETURN(b->arm_, DdsArmClient::Create(arm));
  CollisionOptions collision;
  collision.table_height_m = b->cell_.table_height_m;
  collision.obstacles = std::move(obstacles);
  b->executor_ =
      std::make_unique<ArmExecutor>(b->cell_, b->model_.get(), std::move(collision), b->arm_.get(), options.executor);
  RecorderOptions rec;
  rec.domain_id = options.dds_domain;
  rec.ros = b->arm_->ros();
  rec.model = b->model_.get();
  rec.record_dir = options.record_dir;
  {
    std::ifstream urdf(ResolveProjectPath(b->cell_.urdf_path));
    rec.robot_description.assign(std::istreambuf_iterator<char>(urdf), {});
  }
  BEHACT_ASSIGN_OR_RETURN(b->recorder_, Recorder::Create(std::move(rec)));
  b->service_ = std::make_unique<RobotBridgeService>(b->executor_.get(), b->recorder_.get());
  return b;
}

Bridge::~Bridge() {
  service_.reset();
  recorder_.reset();
  executor_.reset();
  arm_.reset();
}

}  // namespace behact::bridge
