#pragma once
/// The JSON request bodies of the REST API (POST /v1/commands, POST /v1/plan), parsed and
/// validated apart from the HTTP server so that the rules are one function each (and the
/// fuzz target in fuzz/ reaches them). Errors are INVALID_ARGUMENT with the message the 400
/// answer carries. Pure functions; thread-safe.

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
};

/// `body` as a JSON object (malformed JSON or another JSON type is refused).
StatusOr<nlohmann::json> ParseJsonObjectBody(std::string_view body);

/// The required string field "text" of a body object.
StatusOr<std::string> GetTextField(const nlohmann::json& body);

/// Parses and validates a POST /v1/commands body: "text" (string, required), "dry_run"
/// (boolean), "action_source" ("actor" | "expert"), "conditioning" ("behavior" | "command"),
/// "steps" (integer in [1, kMaxCommandSteps], required with and only allowed with "command"),
/// "cell" (a cell's name, 1 to 64 characters).
StatusOr<CommandRequest> ParseCommandRequest(std::string_view body);

}  // namespace behact::gateway
