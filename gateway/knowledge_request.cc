#include "gateway/knowledge_request.h"

#include <algorithm>
#include <initializer_list>
#include <utility>

namespace behact::gateway {
namespace {

using nlohmann::json;

template <typename T>
KnowledgeParse<T> Refuse(std::string field, std::string message) {
  KnowledgeParse<T> out;
  out.error = {std::move(field), std::move(message)};
  return out;
}

bool Blank(std::string_view s) { return s.find_first_not_of(" \t\r\n") == std::string_view::npos; }

/// Control characters other than tab and line breaks (which a description may hold).
bool HasControl(std::string_view s, bool allow_line_breaks) {
  return std::any_of(s.begin(), s.end(), [&](char ch) {
    const auto c = static_cast<unsigned char>(ch);
    if (allow_line_breaks && (c == '\n' || c == '\r' || c == '\t')) return false;
    return c < 0x20 || c == 0x7f;
  });
}

/// A refusal of `value` as the field `field`, or nullopt. A name is one line of at most
/// kMaxKnowledgeNameBytes; a text may span lines, up to kMaxKnowledgeTextBytes.
std::optional<KnowledgeError> CheckString(const std::string& field, const std::string& value, bool required,
                                          bool name) {
  if (required && Blank(value)) return KnowledgeError{field, "'" + field + "' must not be empty"};
  const size_t max = name ? kMaxKnowledgeNameBytes : kMaxKnowledgeTextBytes;
  if (value.size() > max) {
    return KnowledgeError{field, "'" + field + "' is " + std::to_string(value.size()) + " bytes; at most " +
                                     std::to_string(max) + " are accepted"};
  }
  if (HasControl(value, !name)) {
    return KnowledgeError{field, "'" + field + "' must not contain control characters"};
  }
  return std::nullopt;
}

/// Reads the optional string field `key` of `body` into `out`; a refusal when it is not a string.
std::optional<KnowledgeError> ReadString(const json& body, const std::string& key, std::string* out) {
  auto it = body.find(key);
  if (it == body.end()) return std::nullopt;
  if (!it->is_string()) return KnowledgeError{key, "'" + key + "' must be a string"};
  *out = it->get<std::string>();
  return std::nullopt;
}

std::optional<KnowledgeError> UnknownField(const json& body, std::initializer_list<std::string_view> known,
                                           const std::string& shape) {
  for (const auto& [key, value] : body.items()) {
    if (std::find(known.begin(), known.end(), key) == known.end()) {
      return KnowledgeError{key, "unknown field '" + key + "' (" + shape + ")"};
    }
  }
  return std::nullopt;
}

std::optional<json> ParseObject(std::string_view body, KnowledgeError* error) {
  json j = json::parse(body, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    *error = {"", "malformed JSON body (expected an object such as {\"kind\": \"scene\", \"text\": \"...\"})"};
    return std::nullopt;
  }
  if (!j.is_object()) {
    *error = {"", "the body must be a JSON object"};
    return std::nullopt;
  }
  return j;
}

}  // namespace

bool IsKnowledgeKind(std::string_view kind) {
  return kind == "behavior" || kind == "object" || kind == "scene" || kind == "example";
}

std::optional<KnowledgeError> CheckKnowledgeKind(std::string_view kind) {
  if (kind.empty() || IsKnowledgeKind(kind)) return std::nullopt;
  return KnowledgeError{"kind", "unknown kind '" + std::string(kind) +
                                    "' (\"behavior\", \"object\", \"scene\" or \"example\")"};
}

KnowledgeParse<KnowledgeDocument> ParseKnowledgeDocument(std::string_view text_body) {
  using Parse = KnowledgeParse<KnowledgeDocument>;
  KnowledgeError error;
  std::optional<json> parsed = ParseObject(text_body, &error);
  if (!parsed) return Refuse<KnowledgeDocument>(error.field, error.message);
  const json& body = *parsed;
  if (auto e = UnknownField(body, {"kind", "text", "id", "command", "behaviors"},
                            "a document has \"kind\", \"text\", \"id\", \"command\" and \"behaviors\"")) {
    return Parse{std::nullopt, *e};
  }
  KnowledgeDocument d;
  using Field = std::pair<const char*, std::string*>;
  for (const auto& [key, out] : std::initializer_list<Field>{
           {"kind", &d.kind}, {"text", &d.text}, {"id", &d.id}, {"command", &d.command}}) {
    if (auto e = ReadString(body, key, out)) return Parse{std::nullopt, *e};
  }
  if (!body.contains("kind")) return Refuse<KnowledgeDocument>("kind", "missing required field 'kind'");
  if (auto e = CheckKnowledgeKind(d.kind); e || d.kind.empty()) {
    return Parse{std::nullopt, e.value_or(KnowledgeError{"kind", "'kind' must not be empty"})};
  }
  if (body.contains("id")) {
    if (d.id.empty() || d.id.size() > 200 || HasControl(d.id, false)) {
      return Refuse<KnowledgeDocument>("id", "'id' must be 1 to 200 bytes without control characters");
    }
  }
  if (auto it = body.find("behaviors"); it != body.end()) {
    const std::string what = d.kind == "object" ? "aliases" : "behavior names";
    if (!it->is_array() || !std::all_of(it->begin(), it->end(), [](const json& e) { return e.is_string(); })) {
      return Refuse<KnowledgeDocument>("behaviors", "'behaviors' must be an array of strings (" + what + ")");
    }
    for (const json& e : *it) d.behaviors.push_back(e.get<std::string>());
  }
  const bool example = d.kind == "example";
  const bool named = d.kind == "behavior" || d.kind == "object";
  if (auto e = CheckString("text", d.text, /*required=*/!example, /*name=*/false)) return Parse{std::nullopt, *e};
  if (d.kind == "scene" && body.contains("command")) {
    return Refuse<KnowledgeDocument>("command", "a scene document has no 'command'");
  }
  if (example || named) {
    if (!body.contains("command")) {
      return Refuse<KnowledgeDocument>(
          "command", std::string("missing required field 'command' (") +
                         (example ? "the example's command" : "the " + d.kind + "'s name") + ")");
    }
    if (auto e = CheckString("command", d.command, /*required=*/true, /*name=*/named)) {
      return Parse{std::nullopt, *e};
    }
  }
  if (d.kind == "behavior" && d.text.find(kRestrictionsSeparator) == 0) {
    return Refuse<KnowledgeDocument>("text", "'text' must start with the behavior's effect, before ' Restrictions: '");
  }
  if (example) {
    if (d.behaviors.empty() || d.behaviors.size() > kMaxKnowledgeListItems) {
      return Refuse<KnowledgeDocument>("behaviors", "an example needs 1 to " + std::to_string(kMaxKnowledgeListItems) +
                                                        " behaviors, got " + std::to_string(d.behaviors.size()));
    }
  } else if (d.kind == "object") {
    if (d.behaviors.size() > kMaxKnowledgeListItems * 2) {
      return Refuse<KnowledgeDocument>("behaviors", "an object has at most " +
                                                        std::to_string(kMaxKnowledgeListItems * 2) + " aliases");
    }
  } else if (!d.behaviors.empty()) {
    return Refuse<KnowledgeDocument>("behaviors", "a " + d.kind + " document has no 'behaviors'");
  }
  for (const std::string& b : d.behaviors) {
    if (auto e = CheckString("behaviors", b, /*required=*/true, /*name=*/true)) return Parse{std::nullopt, *e};
  }
  return Parse{std::move(d), {}};
}

KnowledgeParse<KnowledgeDocument> ParseBehaviorRequest(std::string_view text_body) {
  using Parse = KnowledgeParse<KnowledgeDocument>;
  KnowledgeError error;
  std::optional<json> parsed = ParseObject(text_body, &error);
  if (!parsed) return Refuse<KnowledgeDocument>(error.field, error.message);
  const json& body = *parsed;
  if (auto e = UnknownField(body, {"name", "description", "restrictions"},
                            "a behavior has \"name\", \"description\" and \"restrictions\"")) {
    return Parse{std::nullopt, *e};
  }
  std::string name, description, restrictions;
  using Field = std::pair<const char*, std::string*>;
  for (const auto& [key, out] :
       std::initializer_list<Field>{{"name", &name}, {"description", &description}, {"restrictions", &restrictions}}) {
    if (auto e = ReadString(body, key, out)) return Parse{std::nullopt, *e};
  }
  if (!body.contains("name")) return Refuse<KnowledgeDocument>("name", "missing required field 'name'");
  if (auto e = CheckString("name", name, true, true)) return Parse{std::nullopt, *e};
  if (!body.contains("description")) {
    return Refuse<KnowledgeDocument>("description", "missing required field 'description' (what the behavior does)");
  }
  if (auto e = CheckString("description", description, true, false)) return Parse{std::nullopt, *e};
  if (description.find(kRestrictionsSeparator) != std::string::npos) {
    return Refuse<KnowledgeDocument>("description",
                                     "'description' must not contain ' Restrictions: '; give them as 'restrictions'");
  }
  if (auto e = CheckString("restrictions", restrictions, false, false)) return Parse{std::nullopt, *e};
  KnowledgeDocument d;
  d.kind = "behavior";
  d.command = name;
  d.text = description;
  if (!Blank(restrictions)) d.text += std::string(kRestrictionsSeparator) + restrictions;
  return Parse{std::move(d), {}};
}

nlohmann::json KnowledgeDocumentToJson(const KnowledgeDocument& d) {
  json j = {{"id", d.id}, {"kind", d.kind}, {"text", d.text}, {"command", d.command}, {"behaviors", d.behaviors}};
  if (d.kind == "behavior") {
    const size_t r = d.text.find(kRestrictionsSeparator);
    j["name"] = d.command;
    j["effect"] = r == std::string::npos ? d.text : d.text.substr(0, r);
    j["restrictions"] = r == std::string::npos ? "" : d.text.substr(r + kRestrictionsSeparator.size());
  } else if (d.kind == "object") {
    j["name"] = d.command;
    j["aliases"] = d.behaviors;
  }
  return j;
}

}  // namespace behact::gateway
