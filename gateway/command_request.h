#pragma once
/// The JSON request bodies of the REST API (POST /v1/commands, POST /v1/plan), parsed and
/// validated apart from the HTTP server so that the rules are one function each (and the
/// fuzz target in fuzz/ reaches them). Errors are INVALID_ARGUMENT with the message the 400
/// answer carries. Pure functions; thread-safe.

#include <array>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "gateway/job.h"
#include "services/common/status.h"

namespace behact::gateway {

/// A validated POST /v1/commands body.
struct CommandRequest {
  std::string text;
  bool dry_run = false;
  std::optional<ActionSource> action_source;  ///< absent: the gateway's default
  Conditioning conditioning = Conditioning::kBehavior;
  int steps = 0;  ///< in [1, kMaxCommandSteps] with Conditioning::kCommand, else 0
  std::string cell;  ///< the cell to run on; "" for any free one
  bool supervised = false;  ///< every step waits for the operator's decision (actor source only)
};

/// A validated POST /v1/commands/{id}/steps/{n}/decision body: exactly one of
/// {"accept": true}, {"expert": true} or {"substitute": {"pixel": [u, v]} | {"voxel": [x, y, z]} |
/// {"position_m": [x, y, z]}} (with "rotation": [roll, pitch, yaw] bins and "suction_on" beside
/// it, each optional: the proposal's when absent).
struct OperatorDecision {
  enum class Kind { kAccept, kExpert, kSubstitute };
  /// What a substitute names: a pixel of the pending observation's first camera (u right, v
  /// down), a voxel of the cell grid, or a point in the robot base frame (metres).
  enum class Target { kPixel, kVoxel, kPosition };
  Kind kind = Kind::kAccept;
  Target target = Target::kVoxel;
  std::array<double, 3> value{};  ///< pixel (u, v, unused), voxel indices or position_m
  std::optional<std::array<int, 3>> rotation;  ///< rotation bins (roll, pitch, yaw)
  std::optional<bool> suction_on;
};

/// `body` as a JSON object (malformed JSON or another JSON type is refused).
StatusOr<nlohmann::json> ParseJsonObjectBody(std::string_view body);

/// The required string field "text" of a body object.
StatusOr<std::string> GetTextField(const nlohmann::json& body);

/// Parses and validates a POST /v1/commands body: "text" (string, required), "dry_run"
/// (boolean), "action_source" ("actor" | "expert"), "conditioning" ("behavior" | "command"),
/// "steps" (integer in [1, kMaxCommandSteps], required with and only allowed with "command"),
/// "cell" (a cell's name, 1 to 64 characters), "supervised" (boolean).
StatusOr<CommandRequest> ParseCommandRequest(std::string_view body);

/// Parses and validates an operator's decision body (see OperatorDecision); errors name the field.
StatusOr<OperatorDecision> ParseOperatorDecision(std::string_view body);

}  // namespace behact::gateway
