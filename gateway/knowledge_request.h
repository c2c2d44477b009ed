#pragma once
/// The JSON bodies of the knowledge-base routes (POST /v1/knowledge, POST /v1/behaviors,
/// GET /v1/knowledge?kind=), parsed and validated apart from the HTTP server, and the brain's
/// documents as the API shows them. A refusal is a KnowledgeError: the offending field and the
/// message of the 400 answer. Pure functions; thread-safe.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace behact::gateway {

/// Longest behavior or object name accepted, in bytes. The brain bounds document ids at 200
/// bytes; a name, which is also the actor's instruction, is held to the same bound.
inline constexpr size_t kMaxKnowledgeNameBytes = 200;
/// Longest text, description or restrictions accepted, in bytes (a command's bound).
inline constexpr size_t kMaxKnowledgeTextBytes = 4096;
/// Most behaviors of an example, and most aliases of an object.
inline constexpr size_t kMaxKnowledgeListItems = 10;

/// One knowledge-base document in the brain's contract (proto/behact/v1/brain.proto
/// `Document`). Which fields are used depends on `kind`:
///  - "behavior": `command` is its name; `text` its effect, followed by " Restrictions: ..."
///    when it has restrictions.
///  - "object":   `command` is its name, `text` its description, `behaviors` its aliases.
///  - "example":  `command` and `behaviors` are the breakdown; `text` an optional note.
///  - "scene":    `text`.
struct KnowledgeDocument {
  std::string id;  ///< "" in a request: the brain assigns one
  std::string kind;
  std::string text;
  std::string command;
  std::vector<std::string> behaviors;
};

/// Why a body was refused: `field` names the JSON field ("" when the body as a whole is not a
/// JSON object) and `message` is the 400 answer's message.
struct KnowledgeError {
  std::string field;
  std::string message;
};

/// A parsed body, or the reason it was refused.
template <typename T>
struct KnowledgeParse {
  std::optional<T> value;
  KnowledgeError error;
  bool ok() const { return value.has_value(); }
};

/// The separator between a behavior's effect and its restrictions in `KnowledgeDocument::text`
/// (what the brain splits on).
inline constexpr std::string_view kRestrictionsSeparator = " Restrictions: ";

/// "behavior", "object", "scene" or "example".
bool IsKnowledgeKind(std::string_view kind);

/// Parses and validates a POST /v1/knowledge body: "kind" (required, a known kind), "text"
/// (required and not blank for scene, behavior and object; an optional note for an example),
/// "command" (the name of a behavior or object, the command of an example; required for
/// those three), "behaviors" (an array of strings: an example's breakdown, 1..10 items,
/// required; an object's aliases, optional; refused for the other kinds), "id" (optional,
/// 1..200 bytes). Unknown fields are refused. Names are at most kMaxKnowledgeNameBytes and
/// texts at most kMaxKnowledgeTextBytes, without control characters.
KnowledgeParse<KnowledgeDocument> ParseKnowledgeDocument(std::string_view body);

/// Parses a POST /v1/behaviors body {"name", "description", "restrictions"?} into the brain's
/// behavior document (kind "behavior", command = name, text = description, plus
/// " Restrictions: " and the restrictions when given). "name" and "description" are required
/// and not blank; the description may not contain " Restrictions: " (the brain would split
/// it there). Unknown fields are refused.
KnowledgeParse<KnowledgeDocument> ParseBehaviorRequest(std::string_view body);

/// The `kind` query parameter of GET /v1/knowledge: "" (every kind) or a known kind.
std::optional<KnowledgeError> CheckKnowledgeKind(std::string_view kind);

/// A document as GET /v1/knowledge shows it: {"id", "kind", "text", "command", "behaviors"}
/// (the POST /v1/knowledge shape), plus "name", "effect" and "restrictions" for a behavior and
/// "name" and "aliases" for an object.
nlohmann::json KnowledgeDocumentToJson(const KnowledgeDocument& d);

}  // namespace behact::gateway
