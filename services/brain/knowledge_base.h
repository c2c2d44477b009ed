#pragma once
/// The brain's knowledge base: scene documents, the behavior library, objects (with aliases
/// and goals), expert breakdown examples, and the lexicon of the embedded planner.
///
/// The file format is configs/knowledge_base.json (documented in services/brain/README.md).
/// Everything but the lexicon is a Document, which is also what SQLite stores and what the
/// admin calls add, list and remove. Value type; not synchronised (Brain swaps snapshots).

#include <map>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "services/common/status.h"

namespace behact::brain {

/// A verb whose meaning, applied to an object, is a whole command ("play" the poker means
/// "put the poker in the box").
struct ObjectGoal {
  std::vector<std::string> verbs;
  std::string command;
};

/// One knowledge-base entry. Which fields are used depends on `kind`:
///  - "scene":    text.
///  - "behavior": name, text (its effect), restrictions, index (library order).
///  - "object":   name, text (description), aliases, goals.
///  - "example":  command, behaviors (every one a library name), text (optional note).
struct Document {
  std::string id;
  std::string kind;
  std::string text;
  std::string name;
  std::string restrictions;
  int index = -1;
  std::vector<std::string> aliases;
  std::vector<ObjectGoal> goals;
  std::string command;
  std::vector<std::string> behaviors;

  /// The text that retrieval indexes and that prompts show.
  std::string RetrievalText() const;
};

nlohmann::json DocumentToJson(const Document& d);
/// INVALID_ARGUMENT naming `source` and the field when the JSON is malformed.
StatusOr<Document> DocumentFromJson(const nlohmann::json& j, const std::string& source);

/// Words the embedded planner understands (see the "lexicon" section of the KB file).
struct Lexicon {
  std::map<std::string, std::vector<std::string>> actions;     // concept -> phrases
  std::map<std::string, std::vector<std::string>> relations;   // concept -> phrases
  std::map<std::string, std::vector<std::string>> directions;  // direction -> phrases
  std::vector<std::string> stopwords;
  std::vector<std::string> negations;
  /// Words that stand for an object named in an earlier clause ("put it in the box").
  std::vector<std::string> pronouns;
  /// Relation -> the relation it states with its two objects swapped ("X under Y" is
  /// "Y on X"); both must be relation concepts.
  std::map<std::string, std::string> inverses;
};

/// The knowledge base: documents plus lexicon, with derived views.
class KnowledgeBase {
 public:
  KnowledgeBase() = default;
  KnowledgeBase(std::vector<Document> documents, Lexicon lexicon);

  /// Parses a knowledge-base JSON document (`source` names it in errors).
  static StatusOr<KnowledgeBase> FromJson(const nlohmann::json& j, const std::string& source);
  /// Loads configs/knowledge_base.json-style files; NOT_FOUND / INVALID_ARGUMENT.
  static StatusOr<KnowledgeBase> LoadFile(const std::string& path);

  const std::vector<Document>& documents() const { return documents_; }
  const Lexicon& lexicon() const { return lexicon_; }

  /// Behavior documents in library order (the paper's 40 entries, duplicates included).
  std::vector<const Document*> Library() const;
  /// The unique behavior names, sorted.
  const std::set<std::string>& BehaviorNames() const { return names_; }
  bool HasBehavior(const std::string& name) const { return names_.count(name) > 0; }
  std::vector<const Document*> OfKind(const std::string& kind) const;
  const Document* Find(const std::string& id) const;

  /// Checks a document against this KB: kind known, required fields set, example behaviors
  /// in the library, 1..10 of them. INVALID_ARGUMENT with the reason.
  Status Validate(const Document& d) const;

 private:
  std::vector<Document> documents_;
  Lexicon lexicon_;
  std::set<std::string> names_;
};

/// "behavior", "object", "example", "scene".
bool IsKnownKind(const std::string& kind);

}  // namespace behact::brain
