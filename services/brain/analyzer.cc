#include "services/brain/analyzer.h"

#include <algorithm>

#include "services/brain/text.h"

namespace behact::brain {

std::string Analyzer::Key(const std::string& word) const { return Stem(word); }

void Analyzer::AddPhrase(const std::string& phrase, Entry::Kind kind, const std::string& value) {
  std::vector<std::string> words = Tokenize(phrase);
  if (words.empty()) return;
  // Multi-word phrases match their last word by stem and the others exactly, so that
  // "decks of cards" is an alias hit but "play cards" is not "playing cards".
  std::vector<std::string> keys;
  for (size_t i = 0; i < words.size(); ++i) {
    vocabulary_.insert(words[i]);
    if (kind != Entry::kStop && kind != Entry::kNegation) content_vocabulary_.insert(words[i]);
    keys.push_back(i + 1 == words.size() ? Key(words[i]) : words[i]);
  }
  max_phrase_words_ = std::max(max_phrase_words_, words.size());
  std::vector<Entry>& entries = phrases_[Join(keys)];
  for (const Entry& e : entries) {
    if (e.kind == kind && e.value == value) return;
  }
  entries.push_back({kind, value});
}

Analyzer::Analyzer(const KnowledgeBase& kb) {
  const Lexicon& lex = kb.lexicon();
  for (const auto& [concept_name, phrases] : lex.actions) {
    AddPhrase(concept_name, Entry::kAction, concept_name);
    for (const std::string& p : phrases) AddPhrase(p, Entry::kAction, concept_name);
  }
  for (const auto& [concept_name, phrases] : lex.relations) {
    for (const std::string& p : phrases) AddPhrase(p, Entry::kRelation, concept_name);
  }
  for (const auto& [dir, phrases] : lex.directions) {
    for (const std::string& p : phrases) AddPhrase(p, Entry::kDirection, dir);
  }
  for (const std::string& w : lex.stopwords) AddPhrase(w, Entry::kStop, w);
  for (const std::string& w : lex.negations) AddPhrase(w, Entry::kNegation, w);
  // An unresolved pronoun is filler; the planner replaces resolved ones by their object.
  for (const std::string& w : lex.pronouns) AddPhrase(w, Entry::kStop, w);
  inverses_ = lex.inverses;
  for (const Document* o : kb.OfKind("object")) {
    object_names_.insert(o->name);
    AddPhrase(o->name, Entry::kObject, o->name);
    for (const std::string& a : o->aliases) AddPhrase(a, Entry::kObject, o->name);
    for (const ObjectGoal& g : o->goals) {
      for (const std::string& v : g.verbs) AddPhrase(v, Entry::kGoalVerb, o->name);
      goals_[o->name].push_back({g.verbs, g.command});
    }
  }
  for (const Document* e : kb.OfKind("example")) {
    for (const std::string& w : Tokenize(e->command)) vocabulary_.insert(w);
  }
  for (const Document* b : kb.OfKind("behavior")) {
    for (const std::string& w : Tokenize(b->name)) {
      vocabulary_.insert(w);
      content_vocabulary_.insert(w);
    }
  }
}

std::string Analyzer::CorrectWord(const std::string& w) const {
  if (w.size() < 3 || vocabulary_.count(w)) return w;
  if (phrases_.count(Key(w))) return w;
  {
    std::lock_guard<std::mutex> lock(cache_mu_);
    auto it = correction_cache_.find(w);
    if (it != correction_cache_.end()) return it->second;
  }
  std::string fixed = SearchCorrection(w);
  constexpr size_t kMaxCached = 20000;
  std::lock_guard<std::mutex> lock(cache_mu_);
  if (correction_cache_.size() < kMaxCached) correction_cache_.emplace(w, fixed);
  return fixed;
}

std::string Analyzer::SearchCorrection(const std::string& w) const {
  // Short words only get a one-letter fix towards a content word with the same initial.
  const int max_d = w.size() >= 5 ? 2 : 1;
  std::string best;
  int best_cost = 1 << 20;
  for (const std::string& v : vocabulary_) {
    if (v.size() < 3) continue;
    const bool content = content_vocabulary_.count(v) > 0;
    const bool same_initial = v[0] == w[0];
    if (w.size() == 3 && (!content || !same_initial)) continue;
    const int d = EditDistance(w, v, max_d);
    if (d > max_d) continue;
    if (d == 2 && !same_initial) continue;
    // Prefer fewer edits, then the same initial, then content words over stopwords.
    size_t prefix = 0;
    while (prefix < std::min({w.size(), v.size(), size_t{4}}) && w[prefix] == v[prefix]) ++prefix;
    const int cost = d * 10 + (same_initial ? 0 : 5) + (content ? 0 : 3) - static_cast<int>(prefix);
    if (cost < best_cost) {
      best_cost = cost;
      best = v;
    }
  }
  return best.empty() ? w : best;
}

Analysis Analyzer::Analyze(std::string_view text, bool correct_typos) const {
  Analysis a;
  a.tokens = Tokenize(text);
  if (correct_typos) {
    // Bounded work on long inputs: repeated words are corrected once, and only the first
    // kMaxCorrected tokens are looked at (commands are short; 4 KB of text is not one).
    constexpr size_t kMaxCorrected = 128;
    std::map<std::string, std::string> memo;
    for (size_t i = 0; i < a.tokens.size() && i < kMaxCorrected; ++i) {
      std::string& t = a.tokens[i];
      auto m = memo.find(t);
      std::string c = m != memo.end() ? m->second : (memo[t] = CorrectWord(t));
      if (c != t) {
        a.corrections.push_back(t + "->" + c);
        if (!content_vocabulary_.count(c)) a.corrected_to_filler = true;
        t = c;
      }
    }
  }
  std::vector<std::string> keys;
  keys.reserve(a.tokens.size());
  for (const std::string& t : a.tokens) keys.push_back(Key(t));

  std::string pending_relation;  // the last relation since the previous mention
  // Where that relation is in a.relations: a relation that no object or direction follows
  // ("use the bowl to cover", "I'd like you to put") is an infinitive marker, not a relation.
  int pending_relation_index = -1;
  bool seen_content = false;
  std::set<std::string> mentioned;
  size_t i = 0;
  while (i < keys.size()) {
    // Longest phrase starting at i; "placing" also tries "place" (stem + e).
    const std::vector<Entry>* entries = nullptr;
    size_t len = 0;
    for (size_t n = std::min(max_phrase_words_, keys.size() - i); n >= 1 && !entries; --n) {
      std::string k = n == 1 ? keys[i] : a.tokens[i];
      for (size_t m = 1; m < n; ++m) k += " " + (m + 1 == n ? keys[i + m] : a.tokens[i + m]);
      auto it = phrases_.find(k);
      if (it == phrases_.end() && n == 1) it = phrases_.find(Key(keys[i] + "e"));
      if (it != phrases_.end()) {
        entries = &it->second;
        len = n;
      }
    }
    if (!entries) {
      a.unknown.push_back(a.tokens[i]);
      if (!seen_content) {
        seen_content = true;
        a.first_content_word = a.tokens[i];
        a.first_content_unknown = true;
      }
      ++i;
      continue;
    }
    // An object word directly followed by a determiner is used as a verb ("cover the oil").
    const bool before_determiner = i + len < a.tokens.size() && determiners_.count(a.tokens[i + len]);
    bool has_object = false, has_action = false, has_relation = false, has_direction = false, has_goal = false;
    bool has_negation = false, has_stop = false;
    for (const Entry& e : *entries) {
      has_object |= e.kind == Entry::kObject;
      has_action |= e.kind == Entry::kAction;
      has_relation |= e.kind == Entry::kRelation;
      has_direction |= e.kind == Entry::kDirection;
      has_goal |= e.kind == Entry::kGoalVerb;
      has_negation |= e.kind == Entry::kNegation;
      has_stop |= e.kind == Entry::kStop;
    }
    // ... and so is one in verb position, before any other action ("cover up the cream").
    const bool verb_position = !seen_content && a.actions.empty();
    const bool as_object = has_object && !(has_action && (before_determiner || verb_position));
    std::string phrase = a.tokens[i];
    for (size_t m = 1; m < len; ++m) phrase += " " + a.tokens[i + m];
    if (has_negation) a.negated = true;
    if (!as_object && (has_action || has_goal) && !has_relation && pending_relation_index >= 0) {
      a.relations.erase(a.relations.begin() + pending_relation_index);
      pending_relation.clear();
      pending_relation_index = -1;
    }
    if (as_object) {
      for (const Entry& e : *entries) {
        if (e.kind != Entry::kObject) continue;
        std::string role = "theme";
        if (pending_relation == "in" || pending_relation == "on" || pending_relation == "to") role = "goal";
        if (pending_relation == "with") role = "with";
        std::string relation = role == "goal" ? pending_relation : "";
        if (auto inv = inverses_.find(pending_relation); inv != inverses_.end()) {
          // "X under Y" states "Y on X": Y is what is placed, X where it goes.
          for (Mention& m : a.mentions) {
            if (m.role != "theme") continue;
            m.role = "goal";
            m.relation = inv->second;
          }
        }
        a.mentions.push_back({e.value, role, i, relation});
        pending_relation.clear();
        pending_relation_index = -1;
        break;  // one object per phrase
      }
      seen_content = true;
    } else if (has_action || has_relation || has_direction || has_goal) {
      if (!seen_content && (has_action || has_goal) && !has_relation) {
        seen_content = true;
        a.first_content_word = phrase;
      }
      ActionWord word{phrase, {}};
      // A direction right before "in" is a particle of the verb ("put it back in the box").
      bool particle = false;
      if (has_direction && i + len < keys.size()) {
        auto next = phrases_.find(keys[i + len]);
        if (next != phrases_.end()) {
          for (const Entry& e : next->second) particle |= e.kind == Entry::kRelation && e.value == "in";
        }
      }
      for (const Entry& e : *entries) {
        if (e.kind == Entry::kAction) {
          a.actions.push_back(e.value);
          word.concepts.push_back(e.value);
        }
        if (e.kind == Entry::kRelation) {
          // Of two relations in a row only the one next to the object counts ("to end up on").
          if (e.value != "and" && pending_relation_index >= 0) {
            a.relations.erase(a.relations.begin() + pending_relation_index);
            pending_relation_index = -1;
          }
          auto inv = inverses_.find(e.value);
          a.relations.push_back(inv != inverses_.end() ? inv->second : e.value);
          pending_relation = e.value == "and" ? "" : e.value;
          pending_relation_index = pending_relation.empty() ? -1 : static_cast<int>(a.relations.size()) - 1;
        }
        if (e.kind == Entry::kDirection) {
          if (particle) break;
          a.directions.push_back(e.value);
          // The direction is where the relation points ("to the left"), not an object's place.
          if (pending_relation_index >= 0) a.relations.erase(a.relations.begin() + pending_relation_index);
          pending_relation.clear();
          pending_relation_index = -1;
          break;
        }
      }
      if (!word.concepts.empty()) a.action_words.push_back(std::move(word));
      if (has_goal) {
        for (const Entry& e : *entries) {
          if (e.kind != Entry::kGoalVerb) continue;
          auto g = goals_.find(e.value);
          if (g == goals_.end()) continue;
          for (const auto& [verbs, cmd] : g->second) {
            for (const std::string& v : verbs) {
              if (v == phrase) a.goal_commands.push_back(cmd);
            }
          }
        }
      }
    } else if (!has_stop && !has_negation) {
      a.unknown.push_back(phrase);
    }
    i += len;
  }
  // Goal verbs count only when their object is mentioned.
  std::vector<std::string> goals;
  for (const std::string& cmd : a.goal_commands) {
    for (const Mention& m : a.mentions) {
      if (cmd.find(m.object) != std::string::npos) {
        goals.push_back(cmd);
        break;
      }
    }
  }
  a.goal_commands = goals;
  return a;
}

std::vector<std::string> Analyzer::ExpandForRetrieval(std::string_view text) const {
  std::vector<std::string> out;
  const std::vector<std::string> words = Tokenize(text);
  for (const std::string& w : words) out.push_back(Stem(w));
  if (words.size() > 200) return out;  // long documents: words only
  const Analysis a = Analyze(text, /*correct_typos=*/true);
  for (const Mention& m : a.mentions) out.push_back("obj:" + m.object);
  for (const std::string& c : a.actions) out.push_back("act:" + c);
  for (const std::string& c : a.relations) out.push_back("rel:" + c);
  for (const std::string& d : a.directions) out.push_back("dir:" + d);
  for (const std::string& c : a.corrections) out.push_back(Stem(c.substr(c.find("->") + 2)));
  return out;
}

}  // namespace behact::brain
