#pragma once
/// Command analysis with the knowledge base's lexicon: typo correction against the KB's
/// vocabulary, object mentions (names and aliases, longest match), directions, action and
/// relation concepts, negation, unknown words. Used by the embedded planner (to align a
/// command with examples) and by retrieval (alias and synonym expansion).
/// Immutable after construction apart from an internal, locked cache; thread-safe.

#include <map>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "services/brain/knowledge_base.h"

namespace behact::brain {

/// One object mentioned in a command.
struct Mention {
  std::string object;  // canonical name, e.g. "poker" for "deck of cards"
  /// "theme" (what is acted on), "goal" (after in/on/to...), "with" (after with/using).
  std::string role;
  size_t position = 0;  // token index of the first word
  /// The relation concept that attaches a "goal" to the theme ("in" for "in the box"); for
  /// an inverse relation the one it states ("on" for "under").
  std::string relation;
};

/// An action word or phrase of a command with the concepts it may mean.
struct ActionWord {
  std::string phrase;
  std::vector<std::string> concepts;
};

struct Analysis {
  std::vector<std::string> tokens;         // lower-case, typo-corrected
  std::vector<Mention> mentions;           // in command order
  std::vector<std::string> directions;     // canonical, in order
  std::vector<std::string> actions;        // action concepts (a word may give several)
  std::vector<ActionWord> action_words;    // the same, per word, in command order
  std::vector<std::string> relations;      // relation concepts
  std::vector<std::string> unknown;        // content words the lexicon does not know
  std::vector<std::string> corrections;    // "pokr->poker"
  std::vector<std::string> goal_commands;  // from object goals whose verb appears
  std::string first_content_word;          // the word in verb position
  bool first_content_unknown = false;
  bool negated = false;
  /// A typo fix turned a word into a stopword ("pour" -> "our"): the word may be a verb the
  /// lexicon lacks, so the command is not read as a bare outcome.
  bool corrected_to_filler = false;
};

class Analyzer {
 public:
  explicit Analyzer(const KnowledgeBase& kb);

  /// Analyses a command. `correct_typos` corrects unknown words within a small edit distance
  /// of a vocabulary word.
  Analysis Analyze(std::string_view text, bool correct_typos = true) const;

  /// Retrieval features for a text: stemmed words plus canonical object names and concepts
  /// (prefixed "obj:", "act:", "rel:", "dir:").
  std::vector<std::string> ExpandForRetrieval(std::string_view text) const;

  const std::set<std::string>& object_names() const { return object_names_; }

 private:
  struct Entry {
    enum Kind { kObject, kAction, kRelation, kDirection, kStop, kNegation, kGoalVerb } kind;
    std::string value;
  };
  void AddPhrase(const std::string& phrase, Entry::Kind kind, const std::string& value);
  std::string CorrectWord(const std::string& w) const;
  std::string SearchCorrection(const std::string& w) const;
  std::string Key(const std::string& word) const;

  // Phrases keyed by their stemmed words joined with ' '.
  std::map<std::string, std::vector<Entry>> phrases_;
  size_t max_phrase_words_ = 1;
  std::set<std::string> vocabulary_;          // raw words of every phrase and example
  std::set<std::string> content_vocabulary_;  // the same without stopwords and negations
  std::set<std::string> object_names_;
  std::map<std::string, std::vector<std::pair<std::vector<std::string>, std::string>>>
      goals_;                                    // object -> (verbs, cmd)
  std::map<std::string, std::string> inverses_;  // relation -> relation with the objects swapped
  // Typo corrections already computed (bounded; guarded by cache_mu_).
  mutable std::mutex cache_mu_;
  mutable std::unordered_map<std::string, std::string> correction_cache_;
  std::set<std::string> determiners_ = {"the", "a", "an", "this", "that", "these", "those", "my", "your", "its"};
};

}  // namespace behact::brain
