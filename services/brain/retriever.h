#pragma once
/// Hybrid retrieval: a keyword ranking (BM25) and a vector ranking (exact search for small
/// collections, HNSW for large ones) fused by reciprocal rank, score = sum 1 / (k + rank),
/// k = 60. Cosine scores bunch together, so ranks, not thresholds, are fused.
/// Immutable after Build; Retrieve is thread-safe.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "services/brain/embedder.h"
#include "services/brain/indices.h"
#include "services/common/status.h"

namespace behact::brain {

struct RetrieverOptions {
  /// Collections up to this size use exact vector search, larger ones HNSW.
  int exact_max = 5000;
  HnswOptions hnsw;
  int rrf_k = 60;
  /// How deep each ranking is read before fusion.
  int candidates = 50;
};

struct Hit {
  int index = 0;          // into the texts given to Build
  double score = 0;       // fused RRF score
  int keyword_rank = -1;  // 0-based, -1 when absent from that ranking
  int vector_rank = -1;
};

class Retriever {
 public:
  /// Embeds and indexes `texts`. `keywords` turns a text into keyword features (defaults to
  /// WordFeatures). Errors come from the embedder.
  static StatusOr<std::unique_ptr<Retriever>> Build(const std::vector<std::string>& texts,
                                                    std::shared_ptr<const Embedder> embedder, Featurizer keywords,
                                                    const RetrieverOptions& options);

  /// Top-k fused hits, best first.
  StatusOr<std::vector<Hit>> Retrieve(std::string_view query, int k) const;
  /// Vector ranking only (what the benchmark compares against exact search).
  StatusOr<Ranking> VectorSearch(std::string_view query, int k) const;

  const VectorIndex& vector_index() const { return *vectors_; }
  size_t size() const { return keyword_->size(); }

 private:
  Retriever() = default;
  std::shared_ptr<const Embedder> embedder_;
  Featurizer keywords_;
  RetrieverOptions options_;
  std::unique_ptr<KeywordIndex> keyword_;
  std::unique_ptr<VectorIndex> vectors_;
};

}  // namespace behact::brain
