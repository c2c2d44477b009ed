// The actor's instruction encoders: word tokens trained with the network, or a frozen TorchScript module.
#include "services/actor/text_encoder.h"

#include <cctype>
#include <filesystem>
#include <set>

#include "services/common/config.h"

namespace behact::actor {

TokenTextEncoder::TokenTextEncoder(std::vector<std::string> vocab, int tokens, int dim, bool closed)
    : vocab_(std::move(vocab)), tokens_(tokens), dim_(dim), closed_(closed) {
  for (size_t i = 0; i < vocab_.size(); ++i) ids_[vocab_[i]] = int64_t(i) + 2;
}

std::vector<std::string> TokenTextEncoder::Words(const std::string& text) {
  std::vector<std::string> words;
  std::string cur;
  for (char ch : text) {
    if (std::isalnum(static_cast<unsigned char>(ch))) {
      cur.push_back(char(std::tolower(static_cast<unsigned char>(ch))));
    } else if (!cur.empty()) {
      words.push_back(cur), cur.clear();
    }
  }
  if (!cur.empty()) words.push_back(cur);
  return words;
}

std::vector<std::string> TokenTextEncoder::BuildVocab(const std::vector<std::string>& texts) {
  std::set<std::string> s;
  for (const auto& t : texts)
    for (auto& w : Words(t)) s.insert(w);
  return {s.begin(), s.end()};
}

StatusOr<torch::Tensor> TokenTextEncoder::Encode(const std::string& text) {
  const auto words = Words(text);
  if (words.empty()) return InvalidArgumentError("empty instruction");
  if (int(words.size()) > tokens_) {
    return InvalidArgumentError("instruction '" + text + "' has " + std::to_string(words.size()) +
                                " words; the encoder takes at most " + std::to_string(tokens_));
  }
  auto ids = torch::zeros({tokens_}, torch::kInt64);
  auto* p = ids.data_ptr<int64_t>();
  for (size_t i = 0; i < words.size(); ++i) {
    auto it = ids_.find(words[i]);
    if (it == ids_.end()) {
      if (closed_) {
        return InvalidArgumentError("unknown word '" + words[i] + "' in instruction '" + text +
                                    "' (closed vocabulary of " + std::to_string(vocab_.size()) + " words)");
      }
      p[i] = 1;
    } else {
      p[i] = it->second;
    }
  }
  return ids;
}

nlohmann::json TokenTextEncoder::ToJson() const {
  return {{"type", "token"}, {"vocab", vocab_}, {"tokens", tokens_}, {"dim", dim_}, {"closed", closed_}};
}

StatusOr<std::unique_ptr<TorchScriptTextEncoder>> TorchScriptTextEncoder::Load(const std::string& path, int tokens,
                                                                               int dim) {
  std::unique_ptr<TorchScriptTextEncoder> e(new TorchScriptTextEncoder());
  e->path_ = path;
  e->tokens_ = tokens;
  e->dim_ = dim;
  if (!std::filesystem::exists(path)) return NotFoundError("text encoder not found: " + path);
  try {
    e->module_ = torch::jit::load(path);
    e->module_.eval();
  } catch (const std::exception& ex) {
    return InvalidArgumentError("cannot load TorchScript text encoder " + path + ": " + ex.what());
  }
  // Probe once so that a module with the wrong signature or shape fails at load, not at serve time.
  auto probe = e->Encode("probe");
  if (!probe.ok()) return probe.status();
  e->cache_.clear();
  return e;
}

StatusOr<torch::Tensor> TorchScriptTextEncoder::Encode(const std::string& text) {
  if (text.empty()) return InvalidArgumentError("empty instruction");
  auto it = cache_.find(text);
  if (it != cache_.end()) return it->second;
  try {
    torch::NoGradGuard no_grad;
    c10::List<std::string> texts;
    texts.push_back(text);
    torch::Tensor out = module_.forward({texts}).toTensor();
    if (out.dim() != 3 || out.size(0) != 1 || out.size(1) != tokens_ || out.size(2) != dim_) {
      return InvalidArgumentError("TorchScript text encoder " + path_ + " returned shape " + c10::str(out.sizes()) +
                                  ", expected [1, " + std::to_string(tokens_) + ", " + std::to_string(dim_) + "]");
    }
    torch::Tensor t = out[0].to(torch::kFloat32).contiguous();
    if (cache_.size() > 4096) cache_.clear();
    cache_[text] = t;
    return t;
  } catch (const std::exception& ex) {
    return InvalidArgumentError("TorchScript text encoder failed on '" + text + "': " + ex.what());
  }
}

nlohmann::json TorchScriptTextEncoder::ToJson() const {
  return {{"type", "torchscript"}, {"path", path_}, {"tokens", tokens_}, {"dim", dim_}};
}

StatusOr<std::unique_ptr<TextEncoder>> MakeTextEncoder(const ActorConfig& c, const std::vector<std::string>& vocab) {
  if (c.text.type == "torchscript") {
    BEHACT_ASSIGN_OR_RETURN(auto e,
                            TorchScriptTextEncoder::Load(ResolveProjectPath(c.text.path), c.text.tokens, c.text.dim));
    return std::unique_ptr<TextEncoder>(std::move(e));
  }
  return std::unique_ptr<TextEncoder>(
      std::make_unique<TokenTextEncoder>(vocab, c.text.tokens, c.text.dim, c.text.unknown_words == "error"));
}

}  // namespace behact::actor
