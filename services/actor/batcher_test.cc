#include "services/actor/batcher.h"

#include <atomic>
#include <condition_variable>
#include <future>
#include <mutex>

#include <gtest/gtest.h>

namespace behact::actor {
namespace {

using Clock = std::chrono::steady_clock;

// A compute function whose first call blocks until released, so that the test controls when the
// worker is busy without sleeping.
class GatedCompute {
 public:
  std::vector<StatusOr<Prediction>> operator()(const std::vector<PredictInput>& in, PredictTiming*) {
    {
      std::unique_lock<std::mutex> l(mu_);
      batch_sizes_.push_back(int(in.size()));
      entered_ = true;
      cv_.notify_all();
      cv_.wait(l, [&] { return open_; });
    }
    std::vector<StatusOr<Prediction>> out;
    for (const auto& i : in) {
      if (i.instruction == "bad")
        out.push_back(InvalidArgumentError("bad item"));
      else
        out.push_back(Prediction{});
    }
    return out;
  }
  void WaitEntered() {
    std::unique_lock<std::mutex> l(mu_);
    cv_.wait(l, [&] { return entered_; });
  }
  void Open() {
    std::lock_guard<std::mutex> l(mu_);
    open_ = true;
    cv_.notify_all();
  }
  std::vector<int> batch_sizes() {
    std::lock_guard<std::mutex> l(mu_);
    return batch_sizes_;
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool entered_ = false, open_ = false;
  std::vector<int> batch_sizes_;
};

struct Collector {
  std::mutex mu;
  std::condition_variable cv;
  std::vector<Status> results;
  std::vector<int> batch_sizes;
  void Add(const StatusOr<Prediction>& p, const RequestTiming& t) {
    std::lock_guard<std::mutex> l(mu);
    results.push_back(p.ok() ? Status::Ok() : p.status());
    batch_sizes.push_back(t.batch_size);
    cv.notify_all();
  }
  void WaitFor(size_t n) {
    std::unique_lock<std::mutex> l(mu);
    ASSERT_TRUE(cv.wait_for(l, std::chrono::seconds(30), [&] { return results.size() >= n; }));
  }
};

std::unique_ptr<BatchRequest> MakeRequest(Collector* c, std::string instruction = "ok") {
  auto r = std::make_unique<BatchRequest>();
  r->instruction = std::move(instruction);
  r->done = [c](const StatusOr<Prediction>& p, const RequestTiming& t) { c->Add(p, t); };
  return r;
}

TEST(BatcherTest, ManyCallersShareBatches) {
  GatedCompute gate;
  ActorMetrics metrics;
  BatcherOptions o;
  o.max_batch_size = 8;
  o.max_queue_delay_ms = 1;
  DynamicBatcher b(o, std::ref(gate), &metrics);
  Collector c;
  ASSERT_TRUE(b.Submit(MakeRequest(&c)).ok());
  gate.WaitEntered();  // the worker is now busy with a batch of one
  std::vector<std::thread> callers;
  for (int i = 0; i < 8; ++i)
    callers.emplace_back([&, i] { ASSERT_TRUE(b.Submit(MakeRequest(&c, i == 3 ? "bad" : "ok")).ok()); });
  for (auto& t : callers) t.join();
  gate.Open();
  c.WaitFor(9);
  const auto sizes = gate.batch_sizes();
  ASSERT_EQ(sizes.size(), 2u);
  EXPECT_EQ(sizes[0], 1);
  EXPECT_EQ(sizes[1], 8);
  int invalid = 0;
  for (const Status& s : c.results) invalid += s.code() == StatusCode::kInvalidArgument;
  EXPECT_EQ(invalid, 1);  // the bad item fails alone
  const std::string text = metrics.Render();
  EXPECT_NE(text.find("behact_actor_batch_size_bucket{le=\"8\"} 2"), std::string::npos) << text;
  EXPECT_NE(text.find("behact_actor_request_failures_total{code=\"invalid_argument\"} 1"), std::string::npos) << text;
}

TEST(BatcherTest, FullQueueIsResourceExhausted) {
  GatedCompute gate;
  BatcherOptions o;
  o.max_batch_size = 1;
  o.max_queue_size = 2;
  DynamicBatcher b(o, std::ref(gate), nullptr);
  Collector c;
  ASSERT_TRUE(b.Submit(MakeRequest(&c)).ok());
  gate.WaitEntered();
  EXPECT_TRUE(b.Submit(MakeRequest(&c)).ok());
  EXPECT_TRUE(b.Submit(MakeRequest(&c)).ok());
  Status full = b.Submit(MakeRequest(&c));
  EXPECT_EQ(full.code(), StatusCode::kResourceExhausted);
  gate.Open();
  c.WaitFor(3);
  for (const Status& s : c.results) EXPECT_TRUE(s.ok());
}

TEST(BatcherTest, ExpiredRequestsAreDroppedBeforeCompute) {
  GatedCompute gate;
  BatcherOptions o;
  o.max_batch_size = 4;
  DynamicBatcher b(o, std::ref(gate), nullptr);
  Collector c;
  ASSERT_TRUE(b.Submit(MakeRequest(&c)).ok());
  gate.WaitEntered();
  auto expired = MakeRequest(&c);
  expired->deadline = Clock::now();  // already due when the next batch forms
  ASSERT_TRUE(b.Submit(std::move(expired)).ok());
  ASSERT_TRUE(b.Submit(MakeRequest(&c)).ok());
  gate.Open();
  c.WaitFor(3);
  int deadline = 0;
  for (const Status& s : c.results) deadline += s.code() == StatusCode::kDeadlineExceeded;
  EXPECT_EQ(deadline, 1);
  const auto sizes = gate.batch_sizes();
  ASSERT_EQ(sizes.size(), 2u);
  EXPECT_EQ(sizes[1], 1);  // only the live request was computed
}

TEST(BatcherTest, ShutdownCompletesEveryRequest) {
  GatedCompute gate;
  BatcherOptions o;
  auto b = std::make_unique<DynamicBatcher>(o, std::ref(gate), nullptr);
  Collector c;
  ASSERT_TRUE(b->Submit(MakeRequest(&c)).ok());
  gate.WaitEntered();
  ASSERT_TRUE(b->Submit(MakeRequest(&c)).ok());
  gate.Open();
  b->Shutdown(Clock::now() + std::chrono::seconds(10));
  c.WaitFor(2);
  EXPECT_EQ(b->Submit(MakeRequest(&c)).code(), StatusCode::kUnavailable);
}

}  // namespace
}  // namespace behact::actor
