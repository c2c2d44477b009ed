#include "services/actor/batcher.h"

namespace behact::actor {
namespace {
using Clock = std::chrono::steady_clock;
double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }
}  // namespace

DynamicBatcher::DynamicBatcher(const BatcherOptions& o, ComputeFn compute, ActorMetrics* metrics)
    : options_(o), compute_(std::move(compute)), metrics_(metrics) {
  const int n = std::max(1, options_.workers);
  for (int i = 0; i < n; ++i) workers_.emplace_back([this] { WorkerLoop(); });
}

DynamicBatcher::~DynamicBatcher() { Shutdown(Clock::now() + std::chrono::seconds(5)); }

Status DynamicBatcher::Submit(std::unique_ptr<BatchRequest> r) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (stopping_) return UnavailableError("the actor is shutting down");
    if (int(queue_.size()) >= options_.max_queue_size) {
      return ResourceExhaustedError("actor queue full (" + std::to_string(options_.max_queue_size) + " requests)");
    }
    r->enqueued = Clock::now();
    queue_.push_back(std::move(r));
    if (metrics_) metrics_->SetQueueDepth(int64_t(queue_.size()));
  }
  cv_.notify_one();
  return Status::Ok();
}

size_t DynamicBatcher::queue_size() const {
  std::lock_guard<std::mutex> l(mu_);
  return queue_.size();
}

void DynamicBatcher::Shutdown(Clock::time_point drain_deadline) {
  {
    std::lock_guard<std::mutex> l(mu_);
    if (stopping_ && workers_.empty()) return;
    stopping_ = true;
    drain_deadline_ = drain_deadline;
  }
  cv_.notify_all();
  for (auto& t : workers_)
    if (t.joinable()) t.join();
  workers_.clear();
}

void DynamicBatcher::WorkerLoop() {
  const auto max_delay = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double, std::milli>(options_.max_queue_delay_ms));
  const size_t max_batch = size_t(std::max(1, options_.max_batch_size));
  for (;;) {
    std::vector<std::unique_ptr<BatchRequest>> batch;
    std::vector<std::unique_ptr<BatchRequest>> expired, abandoned;
    {
      std::unique_lock<std::mutex> l(mu_);
      cv_.wait(l, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping and drained
      // Wait for a full batch or until the oldest request has waited max_queue_delay.
      const auto flush_at = queue_.front()->enqueued + max_delay;
      while (!stopping_ && queue_.size() < max_batch && Clock::now() < flush_at) {
        cv_.wait_until(l, flush_at);
      }
      const auto now = Clock::now();
      if (stopping_ && now >= drain_deadline_) {
        while (!queue_.empty()) abandoned.push_back(std::move(queue_.front())), queue_.pop_front();
      }
      while (!queue_.empty() && batch.size() < max_batch) {
        auto r = std::move(queue_.front());
        queue_.pop_front();
        if (r->deadline <= now)
          expired.push_back(std::move(r));
        else
          batch.push_back(std::move(r));
      }
      if (metrics_) metrics_->SetQueueDepth(int64_t(queue_.size()));
    }
    const auto now = Clock::now();
    for (auto& r : expired) {
      RequestTiming t;
      t.queue_ms = Ms(now - r->enqueued);
      if (metrics_) metrics_->RecordFailure("deadline_exceeded");
      r->done(DeadlineExceededError("deadline passed while queued; dropped before compute"), t);
    }
    for (auto& r : abandoned) {
      if (metrics_) metrics_->RecordFailure("unavailable");
      r->done(UnavailableError("the actor shut down before this request ran"), RequestTiming{});
    }
    if (batch.empty()) continue;
    std::vector<PredictInput> inputs;
    inputs.reserve(batch.size());
    for (auto& r : batch) inputs.push_back({&r->observation, r->instruction});
    const auto t0 = Clock::now();
    PredictTiming pt;
    auto results = compute_(inputs, &pt);
    const double compute_ms = Ms(Clock::now() - t0);
    if (metrics_) metrics_->RecordBatch(int(batch.size()), compute_ms);
    for (size_t i = 0; i < batch.size(); ++i) {
      RequestTiming t;
      t.queue_ms = Ms(t0 - batch[i]->enqueued);
      t.compute_ms = compute_ms;
      t.batch_size = int(batch.size());
      if (metrics_) {
        metrics_->RecordQueueTime(t.queue_ms);
        if (!results[i].ok()) metrics_->RecordFailure(std::string(StatusCodeName(results[i].status().code())));
      }
      batch[i]->done(results[i], t);
    }
  }
}

}  // namespace behact::actor
