#pragma once
/// Embedders: text -> unit-length float vectors (cosine = dot product).
///  - HashedEmbedder: the offline default. Features (stemmed words, the analyzer's alias and
///    synonym expansions, character trigrams for typos) are hashed into `dim` signed buckets.
///  - OpenAiEmbedder: POST {base_url}/embeddings of an OpenAI-compatible server.
/// Both are thread-safe.

#include <atomic>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "services/brain/http_client.h"
#include "services/common/status.h"

namespace behact::brain {

/// Maps a text to weighted features. Features starting with '#' are character n-grams.
using Featurizer = std::function<std::vector<std::string>(std::string_view)>;

/// Stemmed words of a text.
std::vector<std::string> WordFeatures(std::string_view text);

class Embedder {
 public:
  virtual ~Embedder() = default;
  virtual std::string name() const = 0;
  virtual int dim() const = 0;
  /// One vector per text, each of dim() floats with unit L2 norm (or all zeros).
  virtual StatusOr<std::vector<std::vector<float>>> Embed(const std::vector<std::string>& texts) const = 0;
};

class HashedEmbedder : public Embedder {
 public:
  /// `features` defaults to WordFeatures; `trigram_weight` scales each character trigram.
  explicit HashedEmbedder(int dim = 256, Featurizer features = nullptr, float trigram_weight = 0.3f);
  std::string name() const override { return "hashed-lexical-" + std::to_string(dim_); }
  int dim() const override { return dim_; }
  StatusOr<std::vector<std::vector<float>>> Embed(const std::vector<std::string>& texts) const override;
  /// Embeds one text into `out` (dim() floats); no allocation beyond the featurizer's.
  void EmbedOne(std::string_view text, float* out) const;

 private:
  int dim_;
  Featurizer features_;
  float trigram_weight_;
};

class OpenAiEmbedder : public Embedder {
 public:
  /// `dim` is learned from the first answer when 0.
  OpenAiEmbedder(EndpointConfig endpoint, int dim) : endpoint_(std::move(endpoint)), dim_(dim) {}
  std::string name() const override { return "openai:" + endpoint_.model; }
  int dim() const override { return dim_; }
  StatusOr<std::vector<std::vector<float>>> Embed(const std::vector<std::string>& texts) const override;

 private:
  EndpointConfig endpoint_;
  mutable std::atomic<int> dim_;  // learned from the first answer when 0
};

}  // namespace behact::brain
