#include "services/brain/knowledge_base.h"

#include <algorithm>
#include <cctype>

#include <nlohmann/json.hpp>

#include "services/common/config.h"

namespace behact::brain {

using nlohmann::json;

bool IsKnownKind(const std::string& kind) {
  return kind == "scene" || kind == "behavior" || kind == "object" || kind == "example";
}

std::string Document::RetrievalText() const {
  std::string out;
  if (kind == "behavior") {
    out = "behavior '" + name + "': " + text;
    if (!restrictions.empty()) out += " Restrictions: " + restrictions;
  } else if (kind == "object") {
    out = "object '" + name + "'";
    if (!aliases.empty()) {
      out += " (also called";
      for (size_t i = 0; i < aliases.size(); ++i) out += (i ? ", " : " ") + aliases[i];
      out += ")";
    }
    out += ": " + text;
  } else if (kind == "example") {
    out = "example: \"" + command + "\" -> ";
    for (size_t i = 0; i < behaviors.size(); ++i) out += (i ? ", " : "") + behaviors[i];
    if (!text.empty()) out += " (" + text + ")";
  } else {
    out = text;
  }
  return out;
}

json DocumentToJson(const Document& d) {
  json j = {{"id", d.id}, {"kind", d.kind}};
  if (!d.text.empty()) j["text"] = d.text;
  if (!d.name.empty()) j["name"] = d.name;
  if (!d.restrictions.empty()) j["restrictions"] = d.restrictions;
  if (d.index >= 0) j["index"] = d.index;
  if (!d.aliases.empty()) j["aliases"] = d.aliases;
  if (!d.goals.empty()) {
    json goals = json::array();
    for (const ObjectGoal& g : d.goals) goals.push_back({{"verbs", g.verbs}, {"command", g.command}});
    j["goals"] = goals;
  }
  if (!d.command.empty()) j["command"] = d.command;
  if (!d.behaviors.empty()) j["behaviors"] = d.behaviors;
  return j;
}

namespace {

Status ReadString(const json& j, const char* key, const std::string& source, std::string* out) {
  if (!j.contains(key)) return Status::Ok();
  if (!j[key].is_string()) return InvalidArgumentError(source + ": key '" + key + "': expected a string");
  *out = j[key].get<std::string>();
  return Status::Ok();
}

Status ReadStrings(const json& j, const char* key, const std::string& source, std::vector<std::string>* out) {
  if (!j.contains(key)) return Status::Ok();
  if (!j[key].is_array()) return InvalidArgumentError(source + ": key '" + key + "': expected an array of strings");
  for (const json& e : j[key]) {
    if (!e.is_string()) return InvalidArgumentError(source + ": key '" + key + "': expected an array of strings");
    out->push_back(e.get<std::string>());
  }
  return Status::Ok();
}

std::string Slug(const std::string& s) {
  std::string out;
  for (char c : s)
    out.push_back(std::isalnum(static_cast<unsigned char>(c)) ? static_cast<char>(std::tolower(c)) : '_');
  return out;
}

Status ReadPhraseMap(const json& j, const char* key, const std::string& source,
                     std::map<std::string, std::vector<std::string>>* out) {
  if (!j.contains(key)) return Status::Ok();
  if (!j[key].is_object()) return InvalidArgumentError(source + ": key 'lexicon." + key + "': expected an object");
  for (auto it = j[key].begin(); it != j[key].end(); ++it) {
    if (it.key().rfind("//", 0) == 0) continue;
    std::vector<std::string> phrases;
    BEHACT_RETURN_IF_ERROR(ReadStrings(j[key], it.key().c_str(), source + ": lexicon." + key, &phrases));
    (*out)[it.key()] = std::move(phrases);
  }
  return Status::Ok();
}

}  // namespace

StatusOr<Document> DocumentFromJson(const json& j, const std::string& source) {
  if (!j.is_object()) return InvalidArgumentError(source + ": expected an object");
  Document d;
  BEHACT_RETURN_IF_ERROR(ReadString(j, "id", source, &d.id));
  BEHACT_RETURN_IF_ERROR(ReadString(j, "kind", source, &d.kind));
  BEHACT_RETURN_IF_ERROR(ReadString(j, "text", source, &d.text));
  if (d.kind == "behavior" || j.contains("effect")) BEHACT_RETURN_IF_ERROR(ReadString(j, "effect", source, &d.text));
  if (d.kind == "object" || j.contains("description"))
    BEHACT_RETURN_IF_ERROR(ReadString(j, "description", source, &d.text));
  BEHACT_RETURN_IF_ERROR(ReadString(j, "name", source, &d.name));
  BEHACT_RETURN_IF_ERROR(ReadString(j, "restrictions", source, &d.restrictions));
  BEHACT_RETURN_IF_ERROR(ReadString(j, "command", source, &d.command));
  BEHACT_RETURN_IF_ERROR(ReadStrings(j, "aliases", source, &d.aliases));
  BEHACT_RETURN_IF_ERROR(ReadStrings(j, "behaviors", source, &d.behaviors));
  if (j.contains("index")) {
    if (!j["index"].is_number_integer()) return InvalidArgumentError(source + ": key 'index': expected an integer");
    d.index = j["index"].get<int>();
  }
  if (j.contains("goals")) {
    if (!j["goals"].is_array()) return InvalidArgumentError(source + ": key 'goals': expected an array");
    for (const json& g : j["goals"]) {
      ObjectGoal goal;
      BEHACT_RETURN_IF_ERROR(ReadStrings(g, "verbs", source + ": goals", &goal.verbs));
      BEHACT_RETURN_IF_ERROR(ReadString(g, "command", source + ": goals", &goal.command));
      d.goals.push_back(std::move(goal));
    }
  }
  return d;
}

KnowledgeBase::KnowledgeBase(std::vector<Document> documents, Lexicon lexicon)
    : documents_(std::move(documents)), lexicon_(std::move(lexicon)) {
  for (const Document& d : documents_) {
    if (d.kind == "behavior" && !d.name.empty()) names_.insert(d.name);
  }
}

StatusOr<KnowledgeBase> KnowledgeBase::FromJson(const json& j, const std::string& source) {
  if (!j.is_object()) return InvalidArgumentError(source + ": expected a JSON object");
  std::vector<Document> docs;
  auto section = [&](const char* key, const char* kind) -> Status {
    if (!j.contains(key)) return Status::Ok();
    if (!j[key].is_array()) return InvalidArgumentError(source + ": key '" + key + "': expected an array");
    int n = 0;
    for (const json& e : j[key]) {
      const std::string where = source + ": " + key + "[" + std::to_string(n) + "]";
      BEHACT_ASSIGN_OR_RETURN(Document d, DocumentFromJson(e, where));
      d.kind = kind;
      if (d.kind == "behavior" && d.index < 0) d.index = n;
      if (d.id.empty()) {
        if (d.kind == "behavior")
          d.id = "behavior/" + std::to_string(d.index) + "/" + Slug(d.name);
        else if (d.kind == "object")
          d.id = "object/" + Slug(d.name);
        else
          d.id = std::string(kind) + "/" + std::to_string(n);
      }
      docs.push_back(std::move(d));
      ++n;
    }
    return Status::Ok();
  };
  BEHACT_RETURN_IF_ERROR(section("scene", "scene"));
  BEHACT_RETURN_IF_ERROR(section("behaviors", "behavior"));
  BEHACT_RETURN_IF_ERROR(section("objects", "object"));
  BEHACT_RETURN_IF_ERROR(section("examples", "example"));

  Lexicon lex;
  if (j.contains("lexicon")) {
    const json& l = j["lexicon"];
    if (!l.is_object()) return InvalidArgumentError(source + ": key 'lexicon': expected an object");
    BEHACT_RETURN_IF_ERROR(ReadPhraseMap(l, "actions", source, &lex.actions));
    BEHACT_RETURN_IF_ERROR(ReadPhraseMap(l, "relations", source, &lex.relations));
    BEHACT_RETURN_IF_ERROR(ReadPhraseMap(l, "directions", source, &lex.directions));
    BEHACT_RETURN_IF_ERROR(ReadStrings(l, "stopwords", source + ": lexicon", &lex.stopwords));
    BEHACT_RETURN_IF_ERROR(ReadStrings(l, "negations", source + ": lexicon", &lex.negations));
    BEHACT_RETURN_IF_ERROR(ReadStrings(l, "pronouns", source + ": lexicon", &lex.pronouns));
    if (l.contains("inverses")) {
      if (!l["inverses"].is_object())
        return InvalidArgumentError(source + ": key 'lexicon.inverses': expected an object");
      for (auto it = l["inverses"].begin(); it != l["inverses"].end(); ++it) {
        if (it.key().rfind("//", 0) == 0) continue;
        if (!it.value().is_string() || !lex.relations.count(it.key()) ||
            !lex.relations.count(it.value().get<std::string>())) {
          return InvalidArgumentError(source + ": key 'lexicon.inverses." + it.key() +
                                      "': expected the name of a relation, and a relation as the key");
        }
        lex.inverses[it.key()] = it.value().get<std::string>();
      }
    }
  }
  KnowledgeBase kb(std::move(docs), std::move(lex));
  std::set<std::string> ids;
  for (const Document& d : kb.documents()) {
    if (!ids.insert(d.id).second) return InvalidArgumentError(source + ": duplicate document id '" + d.id + "'");
    if (d.kind == "behavior") continue;
    Status s = kb.Validate(d);
    if (!s.ok()) return s.WithContext(source + ": " + d.id);
  }
  return kb;
}

StatusOr<KnowledgeBase> KnowledgeBase::LoadFile(const std::string& path) {
  BEHACT_ASSIGN_OR_RETURN(json j, LoadJsonFile(path));
  return FromJson(j, path);
}

std::vector<const Document*> KnowledgeBase::Library() const {
  std::vector<const Document*> out = OfKind("behavior");
  std::stable_sort(out.begin(), out.end(), [](const Document* a, const Document* b) { return a->index < b->index; });
  return out;
}

std::vector<const Document*> KnowledgeBase::OfKind(const std::string& kind) const {
  std::vector<const Document*> out;
  for (const Document& d : documents_) {
    if (kind.empty() || d.kind == kind) out.push_back(&d);
  }
  return out;
}

const Document* KnowledgeBase::Find(const std::string& id) const {
  for (const Document& d : documents_) {
    if (d.id == id) return &d;
  }
  return nullptr;
}

Status KnowledgeBase::Validate(const Document& d) const {
  if (!IsKnownKind(d.kind)) {
    return InvalidArgumentError("unknown document kind '" + d.kind + "' (scene, behavior, object, example)");
  }
  if (d.kind == "scene" && d.text.empty()) return InvalidArgumentError("a scene document needs text");
  if ((d.kind == "behavior" || d.kind == "object") && d.name.empty()) {
    return InvalidArgumentError("a " + d.kind + " document needs a name");
  }
  if (d.kind == "example") {
    if (d.command.empty()) return InvalidArgumentError("an example needs a command");
    if (d.behaviors.empty() || d.behaviors.size() > 10) {
      return InvalidArgumentError("an example needs 1 to 10 behaviors, got " + std::to_string(d.behaviors.size()));
    }
    for (const std::string& b : d.behaviors) {
      if (!HasBehavior(b)) return InvalidArgumentError("example behavior '" + b + "' is not in the library");
    }
  }
  return Status::Ok();
}

}  // namespace behact::brain
