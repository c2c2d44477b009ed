#pragma once
/// Scenes of the paper's cell: the object catalogue (sizes, colours) and seeded layouts
/// per task variation. Same variation, seed and distractor count -> the same scene.

#include <cstdint>
#include <string>
#include <vector>

#include "services/common/status.h"
#include "sim/tasks.h"
#include "sim/world.h"

namespace behact::sim {

/// Every object name of the cell, in catalogue order.
const std::vector<std::string>& CatalogueNames();
/// The object at the origin, upright, yaw 0; NOT_FOUND for an unknown name.
StatusOr<SceneObject> MakeObject(const std::string& name);

/// The region object centres are drawn from, metres (inside the workspace bounds and
/// comfortably reachable with the tool pointing down).
struct PlacementRegion {
  double x_min = -0.26, x_max = 0.26, y_min = -0.68, y_max = -0.34;
};

/// Lays out `variation` from `seed`: the objects its command needs (in the poses its
/// expert and success check assume, e.g. the bowl upside down over the object for
/// Uncover) plus up to `distractors` other objects. No two objects overlap (bounding
/// circles 3 cm apart), and the places the task will move objects to are kept free.
/// INVALID_ARGUMENT for a variation naming an unknown object; INTERNAL when no layout
/// is found (does not happen for the shipped variations).
StatusOr<World> BuildScene(const TaskVariation& variation, uint64_t seed, int distractors,
                           const PlacementRegion& region = {});

/// The direction of "left" / "right" / "back" in the world, unit vector in the xy plane.
/// Left and right are as seen in the front camera (left = -x); back is away from the
/// camera, towards the robot (+y).
Eigen::Vector2d DirectionOf(const std::string& word);

}  // namespace behact::sim
