// Fuzzes the cell file loaders: LoadCellConfig (services/common/cell_config.h) and the ROS 2
// topic names of its "ros" section, LoadRosInterface (services/dds/ros_interface.h), on the
// bytes of a cell.json. A cell that loads must give a usable grid and rotation binner.

#include <cstdint>

#include "fuzz/fuzz_util.h"
#include "services/common/cell_config.h"
#include "services/dds/ros_interface.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = behact::fuzz::WriteScratchFile("cell.json", data, size);
  auto cell = behact::LoadCellConfig(path);
  if (cell.ok()) {
    // A cell that loads is one every service can use: a valid grid and rotation binner.
    const behact::VoxelGrid grid = cell->grid();
    if (!grid.Validate().ok()) __builtin_trap();
    const Eigen::Vector3d centre = 0.5 * (cell->bounds.min_m + cell->bounds.max_m);
    auto index = grid.PointToIndex(centre);
    if (!index.ok() || !grid.IndexToCenter(*index).ok()) __builtin_trap();
    if (!behact::RotationBinner::Create(cell->rotation_resolution_deg).ok()) __builtin_trap();
  }
  (void)behact::dds::LoadRosInterface(path);
  return 0;
}
