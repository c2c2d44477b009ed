// bench_brain: embedded planning latency with the default knowledge base, and retrieval over
// 100,000 synthetic documents (HNSW vs exact search measured in the same run).
// Final lines: "<figure> <value>" with the bars.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <string>
#include <vector>

#include <thread>

#include <nlohmann/json.hpp>

#include "services/brain/brain.h"
#include "services/brain/embedder.h"
#include "services/brain/retriever.h"
#include "services/common/cli.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace {

using Clock = std::chrono::steady_clock;

// CPU time of the calling thread: unlike wall time it excludes time spent preempted, which
// dominates tails on a shared, loaded machine.
double ThreadCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

double LoadAverage() {
  double l = -1;
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &l) != 1) l = -1;
    std::fclose(f);
  }
  return l;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5));
  return v[i];
}

struct Rng {
  uint64_t s;
  uint64_t Next() {
    s = s * 6364136223846793005ULL + 1442695040888963407ULL;
    return s >> 33;
  }
};

}  // namespace

int main(int argc, char** argv) {
  using namespace behact;
  using namespace behact::brain;
  int docs_n = 100000, queries_n = 500, rounds = 20, threads = 2, ef = HnswOptions().ef_search;
  CLI::App app(
      "Embedded planning latency with the default knowledge base, and retrieval over synthetic documents "
      "(HNSW vs exact search in the same run); the last lines are the figures.",
      "bench_brain");
  cli::AddPositive(app, "--docs", &docs_n, "synthetic documents to index");
  cli::AddPositive(app, "--queries", &queries_n, "retrieval queries");
  cli::AddPositive(app, "--rounds", &rounds, "passes over the dev-set commands");
  cli::AddPositive(app, "--threads", &threads, "threads building the HNSW index");
  cli::AddPositive(app, "--ef", &ef, "HNSW ef at search time");
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  (void)log::Init("bench_brain", "error");

  // 1. Embedded planning through the Brain (validation + retrieval of 8 context items +
  //    planner), over every command of the dev sets, `rounds` times.
  auto brain = Brain::Create(BrainOptions{});
  if (!brain.ok()) {
    std::fprintf(stderr, "bench_brain: %s\n", brain.status().ToString().c_str());
    return 1;
  }
  auto dev = LoadJsonFile(ResolveProjectPath("services/brain/testdata/devset.json"));
  if (!dev.ok()) {
    std::fprintf(stderr, "bench_brain: %s\n", dev.status().ToString().c_str());
    return 1;
  }
  std::vector<std::string> commands;
  for (const auto& item : (*dev)["items"]) commands.push_back(item["command"]);
  // The free-form commands too: composed ones plan several clauses.
  for (const char* path :
       {"services/brain/testdata/devset_free.json", "services/brain/testdata/devset_free_heldout.json"}) {
    auto free_set = LoadJsonFile(ResolveProjectPath(path));
    if (!free_set.ok()) {
      std::fprintf(stderr, "bench_brain: %s\n", free_set.status().ToString().c_str());
      return 1;
    }
    for (const auto& item : (*free_set)["items"]) commands.push_back(item["command"]);
  }
  std::vector<double> plan_ms, plan_cpu_ms;
  for (int r = 0; r < rounds; ++r) {
    for (const std::string& c : commands) {
      PlanRequestIn req;
      req.command = c;
      const double c0 = ThreadCpuMs();
      const auto t0 = Clock::now();
      auto res = (*brain)->Plan(req);
      plan_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      plan_cpu_ms.push_back(ThreadCpuMs() - c0);
    }
  }
  std::printf("embedded planning: %zu plans (%zu commands x %d rounds), p50 %.3f ms, p90 %.3f ms, max %.3f ms\n",
              plan_ms.size(), commands.size(), rounds, Percentile(plan_ms, 0.5), Percentile(plan_ms, 0.9),
              Percentile(plan_ms, 1.0));

  // 2. Retrieval over synthetic documents with a topic hierarchy, so that similarity has the
  //    gradient real text has: 100 areas (40 words each) > 10 topics per area (30 words each)
  //    > families of 10 near-duplicates (like a KB's examples under object substitution).
  //    A document has 4 area words, 4 topic words and 4 family words; a variant replaces 2
  //    random positions by random words. A query is a fresh variant of a random family.
  Rng rng{12345};
  auto make_words = [&](int n) {
    std::vector<std::string> out;
    for (int i = 0; i < n; ++i) {
      std::string w;
      const int len = 4 + static_cast<int>(rng.Next() % 5);
      for (int k = 0; k < len; ++k) w.push_back(static_cast<char>('a' + (rng.Next() % 26)));
      out.push_back(w);
    }
    return out;
  };
  constexpr int kAreas = 100, kTopicsPerArea = 10, kFamily = 10;
  std::vector<std::vector<std::string>> area_words(kAreas), topic_words(kAreas * kTopicsPerArea);
  for (auto& a : area_words) a = make_words(40);
  for (auto& t : topic_words) t = make_words(30);
  const std::vector<std::string> global = make_words(20000);
  const int families = std::max(1, docs_n / kFamily);
  std::vector<std::vector<std::string>> bases(families);
  for (int f = 0; f < families; ++f) {
    const int topic = static_cast<int>(rng.Next() % topic_words.size());
    const auto& aw = area_words[topic / kTopicsPerArea];
    const auto& tw = topic_words[topic];
    for (int k = 0; k < 4; ++k) bases[f].push_back(aw[rng.Next() % aw.size()]);
    for (int k = 0; k < 4; ++k) bases[f].push_back(tw[rng.Next() % tw.size()]);
    for (int k = 0; k < 4; ++k) bases[f].push_back(global[rng.Next() % global.size()]);
  }
  auto variant = [&](const std::vector<std::string>& base) {
    std::vector<std::string> v = base;
    for (int r = 0; r < 2; ++r) v[rng.Next() % v.size()] = global[rng.Next() % global.size()];
    std::string t;
    for (const auto& w : v) t += w + " ";
    return t;
  };
  std::vector<std::string> docs, queries;
  docs.reserve(docs_n);
  for (int d = 0; d < docs_n; ++d) docs.push_back(variant(bases[d / kFamily % families]));
  for (int q = 0; q < queries_n; ++q) queries.push_back(variant(bases[rng.Next() % families]));
  auto embedder = std::make_shared<HashedEmbedder>(256);
  RetrieverOptions hnsw_opts;
  hnsw_opts.exact_max = 0;
  hnsw_opts.hnsw.threads = threads;
  hnsw_opts.hnsw.ef_search = ef;
  const auto b0 = Clock::now();
  auto hnsw = Retriever::Build(docs, embedder, nullptr, hnsw_opts);
  const double build_s = std::chrono::duration<double>(Clock::now() - b0).count();
  RetrieverOptions exact_opts;
  exact_opts.exact_max = docs_n + 1;
  auto exact = Retriever::Build(docs, embedder, nullptr, exact_opts);
  if (!hnsw.ok() || !exact.ok()) {
    std::fprintf(stderr, "bench_brain: retriever build failed\n");
    return 1;
  }
  std::printf("retrieval: %d docs, dim %d, HNSW M %d efC %d ef %d built in %.1f s (%d threads)\n", docs_n,
              embedder->dim(), hnsw_opts.hnsw.m, hnsw_opts.hnsw.ef_construction, hnsw_opts.hnsw.ef_search, build_s,
              threads);
  std::vector<double> hnsw_ms, hnsw_cpu_ms, exact_ms, hybrid_ms;
  int hit = 0, total = 0;
  for (const std::string& q : queries) {
    const double c0 = ThreadCpuMs();
    auto t0 = Clock::now();
    auto a = (*hnsw)->VectorSearch(q, 10);
    hnsw_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    hnsw_cpu_ms.push_back(ThreadCpuMs() - c0);
    t0 = Clock::now();
    auto e = (*exact)->VectorSearch(q, 10);
    exact_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    t0 = Clock::now();
    auto h = (*hnsw)->Retrieve(q, 10);
    hybrid_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    for (const auto& [i, s] : *e) {
      ++total;
      for (const auto& [j, t] : *a) hit += i == j;
    }
  }
  const double recall = total ? static_cast<double>(hit) / total : 0;
  std::printf(
      "retrieval top-10 over %zu queries: hnsw p50 %.3f ms, exact p50 %.3f ms (hnsw is %.0fx faster), hybrid p50 %.3f "
      "ms\n",
      queries.size(), Percentile(hnsw_ms, 0.5), Percentile(exact_ms, 0.5),
      Percentile(exact_ms, 0.5) / std::max(1e-9, Percentile(hnsw_ms, 0.5)), Percentile(hybrid_ms, 0.5));
  std::printf("machine load average (1 min): %.2f on %u cores\n", LoadAverage(), std::thread::hardware_concurrency());
  std::printf("embedded_plan_p99_ms %.3f (bar <= 2)\n", Percentile(plan_ms, 0.99));
  std::printf("embedded_plan_cpu_p99_ms %.3f (thread CPU time, excludes preemption)\n", Percentile(plan_cpu_ms, 0.99));
  std::printf("retrieval_100k_top10_hnsw_p99_ms %.3f (bar <= 1)\n", Percentile(hnsw_ms, 0.99));
  std::printf("retrieval_100k_top10_hnsw_cpu_p99_ms %.3f (thread CPU time)\n", Percentile(hnsw_cpu_ms, 0.99));
  std::printf("retrieval_100k_top10_hybrid_p99_ms %.3f (bm25 + hnsw + rrf)\n", Percentile(hybrid_ms, 0.99));
  std::printf("retrieval_100k_top10_exact_p99_ms %.3f (baseline)\n", Percentile(exact_ms, 0.99));
  std::printf("retrieval_100k_recall_at_10 %.3f (bar >= 0.95)\n", recall);
  return 0;
}
