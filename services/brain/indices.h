#pragma once
/// Search indices of the retriever.
///  - KeywordIndex: BM25 (k1 1.2, b 0.75) over feature lists, with the non-negative IDF
///    log(1 + (N - df + 0.5) / (df + 0.5)): unlike FTS5's bm25, a term found in more than
///    half of a small library still counts.
///  - VectorIndex: exact (brute-force inner product) or HNSW (hnswlib), on unit vectors.
/// Built once, then searched concurrently (Search is const and thread-safe).

#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

namespace behact::brain {

/// (document index, score), best first.
using Ranking = std::vector<std::pair<int, float>>;

class KeywordIndex {
 public:
  /// Document i's features are docs[i].
  explicit KeywordIndex(const std::vector<std::vector<std::string>>& docs);
  Ranking Search(const std::vector<std::string>& query, int k) const;
  size_t size() const { return doc_len_.size(); }

 private:
  std::unordered_map<std::string, std::vector<std::pair<int, int>>> postings_;  // term -> (doc, tf)
  std::vector<int> doc_len_;
  double avg_len_ = 0;
};

class VectorIndex {
 public:
  virtual ~VectorIndex() = default;
  /// Top-k by inner product; `query` has dim floats.
  virtual Ranking Search(const float* query, int k) const = 0;
  virtual size_t size() const = 0;
  virtual std::string name() const = 0;
};

struct HnswOptions {
  int m = 16;
  int ef_construction = 100;
  int ef_search = 32;
  unsigned seed = 100;
  int threads = 1;  // build threads
};

/// Brute force over a contiguous row-major matrix (n x dim).
std::unique_ptr<VectorIndex> MakeExactIndex(std::vector<float> vectors, int dim);
/// hnswlib HierarchicalNSW with the inner-product space.
std::unique_ptr<VectorIndex> MakeHnswIndex(const std::vector<float>& vectors, int dim, const HnswOptions& options);

}  // namespace behact::brain
