#pragma once
/// Success checks per task family, from the object states alone (no partial credit).

#include <string>

#include "sim/tasks.h"
#include "sim/world.h"

namespace behact::sim {

struct SuccessResult {
  bool success = false;
  std::string reason;  ///< why it failed, or what was achieved
};

/// Judges `world` against the command of `variation`. Criteria (metres, degrees):
/// Put in: the object rests inside the container's inner footprint, below its rim.
/// Move: displaced >= 0.08 along the direction (< 0.06 across), resting on the table.
/// Stack: resting on the lower block's top, centres within 0.015.
/// Cover: the upside-down bowl rests on the table with the object inside it.
/// Uncover: the object is held at least 0.03 above the table and the bowl no longer covers it.
/// Hit: the object moved >= 0.03. Rotate: yaw changed >= 45 (mod 180), back on the table, released.
/// Bring: footprints within 0.05 of each other. Press: the button registered a press.
/// Push: displaced >= 0.05 along the direction (< 0.05 across). Close: the cover rests on
/// the cream centred within 0.012 and was twisted >= 45.
SuccessResult CheckSuccess(const TaskVariation& variation, const World& world);

}  // namespace behact::sim
