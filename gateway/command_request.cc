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
  if (auto it = body.find("supervised"); it != body.end()) {
    if (!it->is_boolean()) return InvalidArgumentError("'supervised' must be a boolean");
    request.supervised = it->get<bool>();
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

namespace {

// `j` as `n` numbers (integers when `integers`) into `out`.
bool NumberArray(const nlohmann::json& j, size_t n, bool integers, std::array<double, 3>* out) {
  if (!j.is_array() || j.size() != n) return false;
  for (size_t i = 0; i < n; ++i) {
    if (integers ? !j[i].is_number_integer() : !j[i].is_number()) return false;
    (*out)[i] = j[i].get<double>();
  }
  return true;
}

}  // namespace

StatusOr<OperatorDecision> ParseOperatorDecision(std::string_view text_body) {
  StatusOr<nlohmann::json> parsed = ParseJsonObjectBody(text_body);
  if (!parsed.ok()) return parsed.status();
  const nlohmann::json& body = *parsed;
  for (const auto& [key, value] : body.items()) {
    if (key != "accept" && key != "expert" && key != "substitute" && key != "rotation" && key != "suction_on") {
      return InvalidArgumentError("unknown field '" + key +
                                  "' (a decision is \"accept\", \"expert\" or \"substitute\", with \"rotation\" "
                                  "and \"suction_on\" beside a substitute)");
    }
  }
  const int kinds = static_cast<int>(body.contains("accept")) + static_cast<int>(body.contains("expert")) +
                    static_cast<int>(body.contains("substitute"));
  if (kinds != 1) {
    return InvalidArgumentError(
        "a decision has exactly one of 'accept': true, 'expert': true or 'substitute': {pixel|voxel|position_m}");
  }
  OperatorDecision d;
  if (auto it = body.find("accept"); it != body.end()) {
    if (!it->is_boolean() || !it->get<bool>()) return InvalidArgumentError("'accept' must be true");
    d.kind = OperatorDecision::Kind::kAccept;
  } else if (auto ex = body.find("expert"); ex != body.end()) {
    if (!ex->is_boolean() || !ex->get<bool>()) return InvalidArgumentError("'expert' must be true");
    d.kind = OperatorDecision::Kind::kExpert;
  } else {
    const nlohmann::json& sub = body["substitute"];
    if (!sub.is_object() || sub.size() != 1) {
      return InvalidArgumentError("'substitute' must be an object with one of 'pixel', 'voxel' or 'position_m'");
    }
    d.kind = OperatorDecision::Kind::kSubstitute;
    if (sub.contains("pixel")) {
      d.target = OperatorDecision::Target::kPixel;
      if (!NumberArray(sub["pixel"], 2, false, &d.value)) {
        return InvalidArgumentError("'substitute.pixel' must be [u, v], two numbers (pixels)");
      }
    } else if (sub.contains("voxel")) {
      d.target = OperatorDecision::Target::kVoxel;
      if (!NumberArray(sub["voxel"], 3, true, &d.value)) {
        return InvalidArgumentError("'substitute.voxel' must be [x, y, z], three integers");
      }
    } else if (sub.contains("position_m")) {
      d.target = OperatorDecision::Target::kPosition;
      if (!NumberArray(sub["position_m"], 3, false, &d.value)) {
        return InvalidArgumentError("'substitute.position_m' must be [x, y, z], three numbers (metres, base frame)");
      }
    } else {
      return InvalidArgumentError("'substitute' must have one of 'pixel', 'voxel' or 'position_m'");
    }
  }
  const bool substitute = d.kind == OperatorDecision::Kind::kSubstitute;
  if (auto it = body.find("rotation"); it != body.end()) {
    std::array<double, 3> r{};
    if (!substitute) return InvalidArgumentError("'rotation' is only allowed with 'substitute'");
    if (!NumberArray(*it, 3, true, &r)) return InvalidArgumentError("'rotation' must be [roll, pitch, yaw], three integer bins");
    d.rotation = std::array<int, 3>{static_cast<int>(r[0]), static_cast<int>(r[1]), static_cast<int>(r[2])};
  }
  if (auto it = body.find("suction_on"); it != body.end()) {
    if (!substitute) return InvalidArgumentError("'suction_on' is only allowed with 'substitute'");
    if (!it->is_boolean()) return InvalidArgumentError("'suction_on' must be a boolean");
    d.suction_on = it->get<bool>();
  }
  return d;
}

}  // namespace behact::gateway
