#include "gateway/command_request.h"

#include <cstdint>

#include "gateway/orchestrator.h"

namespace behact::gateway {

StatusOr<nlohmann::json> ParseJsonObjectBody(std::string_view body) {
  nlohmann::json j = nlohmann::json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    return InvalidArgumentError("malformed JSON body (expected an object such as {\"text\": \"...\"})");
  }
  if (!j.is_object()) return InvalidArgumentError("the body must be a JSON object");
  return j;
}

StatusOr<std::string> GetTextField(const nlohmann::json& body) {
  auto it = body.find("text");
  if (it == body.end()) return InvalidArgumentError("missing required field 'text'");
  if (!it->is_string()) return InvalidArgumentError("'text' must be a string");
  return it->get<std::string>();
}

StatusOr<CommandRequest> ParseCommandRequest(std::string_view text_body) {
  StatusOr<nlohmann::json> parsed = ParseJsonObjectBody(text_body);
  if (!parsed.ok()) return parsed.status();
  const nlohmann::json& body = *parsed;
  CommandRequest request;
  StatusOr<std::string> text = GetTextField(body);
  if (!text.ok()) return text.status();
  request.text = std::move(*text);
  if (auto it = body.find("dry_run"); it != body.end()) {
    if (!it->is_boolean()) return InvalidArgumentError("'dry_run' must be a boolean");
    request.dry_run = it->get<bool>();
  }
  if (auto it = body.find("action_source"); it != body.end()) {
    request.action_source = it->is_string() ? ParseActionSource(it->get<std::string>()) : std::nullopt;
    if (!request.action_source) return InvalidArgumentError("'action_source' must be \"actor\" or \"expert\"");
  }
  if (auto it = body.find("conditioning"); it != body.end()) {
    const auto conditioning = it->is_string() ? ParseConditioning(it->get<std::string>()) : std::nullopt;
    if (!conditioning) return InvalidArgumentError("'conditioning' must be \"behavior\" or \"command\"");
    request.conditioning = *conditioning;
  }
  if (auto it = body.find("cell"); it != body.end()) {
    if (!it->is_string() || it->get<std::string>().empty() || it->get<std::string>().size() > 64) {
      return InvalidArgumentError("'cell' must be a cell's name (a string of 1 to 64 characters)");
    }
    request.cell = it->get<std::string>();
  }
  const bool command = request.conditioning == Conditioning::kCommand;
  const std::string steps_range = "an integer in [1, " + std::to_string(kMaxCommandSteps) + "]";
  if (auto it = body.find("steps"); it != body.end()) {
    if (!command) return InvalidArgumentError("'steps' is only allowed with \"conditioning\": \"command\"");
    if (!it->is_number_integer() || it->get<int64_t>() < 1 || it->get<int64_t>() > kMaxCommandSteps) {
      return InvalidArgumentError("'steps' must be " + steps_range);
    }
    request.steps = it->get<int>();
  } else if (command) {
    return InvalidArgumentError("missing field 'steps' (" + steps_range +
                                "), required with \"conditioning\": \"command\"");
  }
  return request;
}

}  // namespace behact::gateway
