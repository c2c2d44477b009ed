#pragma once
/// The assembled bridge: the cell file, the arm model, the DDS arm client, the executor
/// and the gRPC service, owned together in dependency order. Used by behact-bridge's
/// main and by the tests.

#include <memory>
#include <string>

#include "robot_bridge/arm_executor.h"
#include "robot_bridge/bridge_service.h"
#include "robot_bridge/dds_arm_client.h"

namespace behact::bridge {

struct BridgeOptions {
  std::string cell_path = "configs/cell.json";
  uint32_t dds_domain = 0;
  ExecutorOptions executor;
  /// The folder MCAP recordings are written to (StartRecording); "" turns recording off.
  std::string record_dir;
};

class Bridge {
 public:
  /// Loads the cell (its optional obstacles and "ros" topics) and the URDF, and joins the DDS domain.
  /// Errors name the file or DDS call that failed.
  static StatusOr<std::unique_ptr<Bridge>> Create(const BridgeOptions& options);
  ~Bridge();

  const CellConfig& cell() const { return cell_; }
  const ArmModel& model() const { return *model_; }
  DdsArmClient& arm() { return *arm_; }
  ArmExecutor& executor() { return *executor_; }
  RobotBridgeService& service() { return *service_; }
  Recorder& recorder() { return *recorder_; }

 private:
  Bridge() = default;
  CellConfig cell_;
  std::unique_ptr<ArmModel> model_;
  std::unique_ptr<DdsArmClient> arm_;
  std::unique_ptr<ArmExecutor> executor_;
  std::unique_ptr<Recorder> recorder_;
  std::unique_ptr<RobotBridgeService> service_;
};

}  // namespace behact::bridge
