#include "services/brain/retriever.h"

#include <algorithm>
#include <unordered_map>

namespace behact::brain {

StatusOr<std::unique_ptr<Retriever>> Retriever::Build(const std::vector<std::string>& texts,
                                                      std::shared_ptr<const Embedder> embedder, Featurizer keywords,
                                                      const RetrieverOptions& options) {
  std::unique_ptr<Retriever> r(new Retriever());
  r->embedder_ = std::move(embedder);
  r->keywords_ = keywords ? std::move(keywords) : Featurizer(WordFeatures);
  r->options_ = options;
  std::vector<std::vector<std::string>> features;
  features.reserve(texts.size());
  for (const std::string& t : texts) features.push_back(r->keywords_(t));
  r->keyword_ = std::make_unique<KeywordIndex>(features);

  std::vector<float> matrix;
  int dim = r->embedder_->dim();
  const auto* hashed = dynamic_cast<const HashedEmbedder*>(r->embedder_.get());
  if (hashed) {
    matrix.resize(texts.size() * static_cast<size_t>(dim));
    for (size_t i = 0; i < texts.size(); ++i) hashed->EmbedOne(texts[i], matrix.data() + i * dim);
  } else {
    constexpr size_t kBatch = 64;
    for (size_t i = 0; i < texts.size(); i += kBatch) {
      std::vector<std::string> batch(texts.begin() + i, texts.begin() + std::min(texts.size(), i + kBatch));
      BEHACT_ASSIGN_OR_RETURN(auto vecs, r->embedder_->Embed(batch));
      dim = r->embedder_->dim();
      for (const auto& v : vecs) matrix.insert(matrix.end(), v.begin(), v.end());
    }
  }
  if (static_cast<int>(texts.size()) <= options.exact_max) {
    r->vectors_ = MakeExactIndex(std::move(matrix), dim);
  } else {
    r->vectors_ = MakeHnswIndex(matrix, dim, options.hnsw);
  }
  return r;
}

StatusOr<Ranking> Retriever::VectorSearch(std::string_view query, int k) const {
  const int dim = embedder_->dim();
  std::vector<float> q(dim);
  if (const auto* hashed = dynamic_cast<const HashedEmbedder*>(embedder_.get())) {
    hashed->EmbedOne(query, q.data());
  } else {
    BEHACT_ASSIGN_OR_RETURN(auto vecs, embedder_->Embed({std::string(query)}));
    q = std::move(vecs.front());
  }
  return vectors_->Search(q.data(), k);
}

StatusOr<std::vector<Hit>> Retriever::Retrieve(std::string_view query, int k) const {
  if (k <= 0 || size() == 0) return std::vector<Hit>{};
  const int depth = std::max(k, options_.candidates);
  const Ranking keyword = keyword_->Search(keywords_(query), depth);
  BEHACT_ASSIGN_OR_RETURN(Ranking vector, VectorSearch(query, depth));
  std::unordered_map<int, Hit> fused;
  for (size_t r = 0; r < keyword.size(); ++r) {
    Hit& h = fused[keyword[r].first];
    h.index = keyword[r].first;
    h.keyword_rank = static_cast<int>(r);
    h.score += 1.0 / (options_.rrf_k + r + 1);
  }
  for (size_t r = 0; r < vector.size(); ++r) {
    Hit& h = fused[vector[r].first];
    h.index = vector[r].first;
    h.vector_rank = static_cast<int>(r);
    h.score += 1.0 / (options_.rrf_k + r + 1);
  }
  std::vector<Hit> out;
  out.reserve(fused.size());
  for (auto& [i, h] : fused) out.push_back(h);
  std::sort(out.begin(), out.end(),
            [](const Hit& a, const Hit& b) { return a.score > b.score || (a.score == b.score && a.index < b.index); });
  if (static_cast<int>(out.size()) > k) out.resize(k);
  return out;
}

}  // namespace behact::brain
