#include "services/brain/embedder.h"

#include <cmath>

#include <nlohmann/json.hpp>

#include "services/brain/text.h"

namespace behact::brain {

std::vector<std::string> WordFeatures(std::string_view text) {
  std::vector<std::string> out;
  for (const std::string& w : Tokenize(text)) out.push_back(Stem(w));
  return out;
}

HashedEmbedder::HashedEmbedder(int dim, Featurizer features, float trigram_weight)
    : dim_(dim),
      features_(features ? std::move(features) : Featurizer(WordFeatures)),
      trigram_weight_(trigram_weight) {}

void HashedEmbedder::EmbedOne(std::string_view text, float* out) const {
  std::fill(out, out + dim_, 0.0f);
  auto add = [&](std::string_view f, float w) {
    const uint64_t h = Hash64(f, 17);
    const float sign = (h >> 63) ? -1.0f : 1.0f;
    out[h % static_cast<uint64_t>(dim_)] += sign * w;
  };
  for (const std::string& f : features_(text)) {
    add(f, 1.0f);
    if (trigram_weight_ > 0 && f.find(':') == std::string::npos) {
      const std::string padded = "#" + f + "#";
      for (size_t i = 0; i + 3 <= padded.size(); ++i) add(std::string_view(padded).substr(i, 3), trigram_weight_);
    }
  }
  double norm = 0;
  for (int i = 0; i < dim_; ++i) norm += double(out[i]) * out[i];
  if (norm > 0) {
    const float inv = static_cast<float>(1.0 / std::sqrt(norm));
    for (int i = 0; i < dim_; ++i) out[i] *= inv;
  }
}

StatusOr<std::vector<std::vector<float>>> HashedEmbedder::Embed(const std::vector<std::string>& texts) const {
  std::vector<std::vector<float>> out(texts.size(), std::vector<float>(dim_));
  for (size_t i = 0; i < texts.size(); ++i) EmbedOne(texts[i], out[i].data());
  return out;
}

StatusOr<std::vector<std::vector<float>>> OpenAiEmbedder::Embed(const std::vector<std::string>& texts) const {
  nlohmann::json body = {{"model", endpoint_.model}, {"input", texts}};
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(endpoint_.timeout_ms * (endpoint_.max_retries + 1));
  BEHACT_ASSIGN_OR_RETURN(nlohmann::json j, PostJson(endpoint_, "/embeddings", body, deadline));
  if (!j.contains("data") || !j["data"].is_array() || j["data"].size() != texts.size()) {
    return DataLossError("embeddings answer: expected 'data' with one entry per input");
  }
  std::vector<std::vector<float>> out(texts.size());
  for (const auto& d : j["data"]) {
    if (!d.is_object() || !d.contains("embedding") || !d["embedding"].is_array()) {
      return DataLossError("embeddings answer: an entry has no 'embedding' array");
    }
    size_t index = out.size();
    if (d.contains("index") && d["index"].is_number_unsigned()) index = d["index"].get<size_t>();
    if (index >= out.size()) {
      for (index = 0; index < out.size() && !out[index].empty(); ++index) {
      }
    }
    if (index >= out.size()) return DataLossError("embeddings answer: bad index");
    std::vector<float> v;
    v.reserve(d["embedding"].size());
    for (const auto& x : d["embedding"]) {
      if (!x.is_number()) return DataLossError("embeddings answer: non-numeric value");
      v.push_back(x.get<float>());
    }
    double norm = 0;
    for (float x : v) norm += double(x) * x;
    if (norm > 0) {
      for (float& x : v) x = static_cast<float>(x / std::sqrt(norm));
    }
    if (dim_ == 0) dim_ = static_cast<int>(v.size());
    if (static_cast<int>(v.size()) != dim_) {
      return DataLossError("embeddings answer: dimension " + std::to_string(v.size()) + ", expected " +
                           std::to_string(dim_));
    }
    out[index] = std::move(v);
  }
  return out;
}

}  // namespace behact::brain
