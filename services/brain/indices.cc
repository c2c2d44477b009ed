#include "services/brain/indices.h"

#include <algorithm>
#include <cmath>
#include <thread>

#include <hnswlib/hnswlib.h>

namespace behact::brain {
namespace {

Ranking TopK(std::vector<std::pair<int, float>>& scored, int k) {
  const size_t kk = std::min<size_t>(k, scored.size());
  auto better = [](const auto& a, const auto& b) {
    return a.second > b.second || (a.second == b.second && a.first < b.first);
  };
  std::partial_sort(scored.begin(), scored.begin() + kk, scored.end(), better);
  scored.resize(kk);
  return scored;
}

class ExactIndex : public VectorIndex {
 public:
  ExactIndex(std::vector<float> v, int dim) : v_(std::move(v)), dim_(dim) {}
  Ranking Search(const float* q, int k) const override {
    const size_t n = size();
    std::vector<std::pair<int, float>> scored(n);
    for (size_t i = 0; i < n; ++i) {
      const float* row = v_.data() + i * dim_;
      float dot = 0;
      for (int d = 0; d < dim_; ++d) dot += row[d] * q[d];
      scored[i] = {static_cast<int>(i), dot};
    }
    return TopK(scored, k);
  }
  size_t size() const override { return dim_ ? v_.size() / dim_ : 0; }
  std::string name() const override { return "exact"; }

 private:
  std::vector<float> v_;
  int dim_;
};

class HnswIndex : public VectorIndex {
 public:
  HnswIndex(const std::vector<float>& v, int dim, const HnswOptions& o) : space_(dim), dim_(dim) {
    const size_t n = dim ? v.size() / dim : 0;
    index_ = std::make_unique<hnswlib::HierarchicalNSW<float>>(&space_, std::max<size_t>(n, 1), o.m, o.ef_construction,
                                                               o.seed);
    const int threads = std::max(1, o.threads);
    if (n > 0) index_->addPoint(v.data(), 0);  // the entry point first, single-threaded
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) {
      pool.emplace_back([&, t] {
        for (size_t i = 1 + t; i < n; i += threads) index_->addPoint(v.data() + i * dim, i);
      });
    }
    for (auto& th : pool) th.join();
    index_->setEf(o.ef_search);
  }
  Ranking Search(const float* q, int k) const override {
    auto pq = index_->searchKnn(q, k);
    Ranking out(pq.size());
    for (size_t i = pq.size(); i-- > 0;) {
      out[i] = {static_cast<int>(pq.top().second), 1.0f - pq.top().first};
      pq.pop();
    }
    return out;
  }
  size_t size() const override { return index_->cur_element_count; }
  std::string name() const override { return "hnsw"; }

 private:
  hnswlib::InnerProductSpace space_;
  int dim_;
  std::unique_ptr<hnswlib::HierarchicalNSW<float>> index_;
};

}  // namespace

KeywordIndex::KeywordIndex(const std::vector<std::vector<std::string>>& docs) {
  doc_len_.resize(docs.size());
  double total = 0;
  for (size_t i = 0; i < docs.size(); ++i) {
    std::unordered_map<std::string, int> tf;
    for (const std::string& t : docs[i]) ++tf[t];
    for (const auto& [t, c] : tf) postings_[t].push_back({static_cast<int>(i), c});
    doc_len_[i] = static_cast<int>(docs[i].size());
    total += docs[i].size();
  }
  avg_len_ = docs.empty() ? 1 : std::max(1.0, total / docs.size());
}

Ranking KeywordIndex::Search(const std::vector<std::string>& query, int k) const {
  constexpr double k1 = 1.2, b = 0.75;
  const double n = static_cast<double>(doc_len_.size());
  std::unordered_map<int, float> acc;
  std::vector<std::string> terms = query;
  std::sort(terms.begin(), terms.end());
  terms.erase(std::unique(terms.begin(), terms.end()), terms.end());
  for (const std::string& t : terms) {
    auto it = postings_.find(t);
    if (it == postings_.end()) continue;
    const double df = static_cast<double>(it->second.size());
    const double idf = std::log(1.0 + (n - df + 0.5) / (df + 0.5));
    for (const auto& [doc, tf] : it->second) {
      const double norm = k1 * (1 - b + b * doc_len_[doc] / avg_len_);
      acc[doc] += static_cast<float>(idf * tf * (k1 + 1) / (tf + norm));
    }
  }
  std::vector<std::pair<int, float>> scored(acc.begin(), acc.end());
  return TopK(scored, k);
}

std::unique_ptr<VectorIndex> MakeExactIndex(std::vector<float> vectors, int dim) {
  return std::make_unique<ExactIndex>(std::move(vectors), dim);
}

std::unique_ptr<VectorIndex> MakeHnswIndex(const std::vector<float>& vectors, int dim, const HnswOptions& options) {
  return std::make_unique<HnswIndex>(vectors, dim, options);
}

}  // namespace behact::brain
