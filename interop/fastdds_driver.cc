#include "interop/fastdds_driver.h"

#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "behact_msgs/msg/SuctionCommandPubSubTypes.h"
#include "behact_msgs/msg/SuctionStatePubSubTypes.h"
#include "interop/fastdds_participant.h"
#include "sensor_msgs/msg/JointStatePubSubTypes.h"
#include "services/common/log.h"
#include "trajectory_msgs/msg/JointTrajectoryPubSubTypes.h"

namespace behact::interop {

using Clock = std::chrono::steady_clock;
using JointStateWriter = Writer<sensor_msgs::msg::JointState, sensor_msgs::msg::JointStatePubSubType>;
using SuctionStateWriter = Writer<behact_msgs::msg::SuctionState, behact_msgs::msg::SuctionStatePubSubType>;
using TrajectoryReader = Reader<trajectory_msgs::msg::JointTrajectory, trajectory_msgs::msg::JointTrajectoryPubSubType>;
using SuctionCommandReader = Reader<behact_msgs::msg::SuctionCommand, behact_msgs::msg::SuctionCommandPubSubType>;

namespace {

int64_t SystemNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std_msgs::msg::Header HeaderNow(int64_t ns, const std::string& frame) {
  std_msgs::msg::Header h;
  h.stamp().sec(static_cast<int32_t>(ns / 1000000000));
  h.stamp().nanosec(static_cast<uint32_t>(ns % 1000000000));
  h.frame_id(frame);
  return h;
}

// One trajectory point in the driver's joint order.
struct Point {
  std::vector<double> q, qd;
  double t_s = 0.0;
};

}  // namespace

struct FastDdsDriver::Impl {
  FastDdsDriverOptions options;
  std::unique_ptr<Participant> participant;
  std::unique_ptr<JointStateWriter> joint_writer;
  std::unique_ptr<SuctionStateWriter> suction_writer;
  std::unique_ptr<TrajectoryReader> trajectory_reader;
  std::unique_ptr<SuctionCommandReader> suction_reader;

  mutable std::mutex mu;  // guards everything below
  mutable std::condition_variable cv;
  bool quit = false;
  bool publishing = true;
  std::vector<double> hold;   // position while no trajectory is followed
  std::vector<Point> active;  // empty: holding
  std::vector<double> active_from;
  Clock::time_point active_start;
  std::vector<trajectory_msgs::msg::JointTrajectory> trajectories;
  int stops = 0, refused = 0;
  std::vector<behact_msgs::msg::SuctionCommand> suction_commands;
  bool suction_on = false;
  std::vector<double> published_q;
  int64_t published_stamp_ns = 0;
  uint64_t published = 0;
  std::thread ticker;

  void Evaluate(Clock::time_point now, std::vector<double>* q, std::vector<double>* qd);
  void OnTrajectory(const trajectory_msgs::msg::JointTrajectory& m);
  void OnSuctionCommand(const behact_msgs::msg::SuctionCommand& m);
  void PublishJoints(const std::vector<double>& q, const std::vector<double>& qd);
  void PublishSuction(bool on);
  void Run();
};

// Called with mu held. Linear in time between points; the last point is held (and becomes the
// hold position once passed).
void FastDdsDriver::Impl::Evaluate(Clock::time_point now, std::vector<double>* q, std::vector<double>* qd) {
  const size_t n = options.joint_names.size();
  qd->assign(n, 0.0);
  if (active.empty()) {
    *q = hold;
    return;
  }
  const double t = std::chrono::duration<double>(now - active_start).count();
  if (t >= active.back().t_s) {
    hold = active.back().q;
    active.clear();
    *q = hold;
    cv.notify_all();
    return;
  }
  std::vector<double> prev_q = active_from, prev_qd(n, 0.0);
  double prev_t = 0.0;
  for (const Point& p : active) {
    if (t < p.t_s) {
      const double span = p.t_s - prev_t;
      const double a = span > 0.0 ? std::clamp((t - prev_t) / span, 0.0, 1.0) : 1.0;
      q->resize(n);
      for (size_t j = 0; j < n; ++j) {
        (*q)[j] = prev_q[j] + a * (p.q[j] - prev_q[j]);
        (*qd)[j] = prev_qd[j] + a * (p.qd[j] - prev_qd[j]);
      }
      return;
    }
    prev_q = p.q;
    prev_qd = p.qd;
    prev_t = p.t_s;
  }
  *q = active.back().q;
}

void FastDdsDriver::Impl::OnTrajectory(const trajectory_msgs::msg::JointTrajectory& m) {
  const size_t n = options.joint_names.size();
  // The column of each of our joints in the message.
  std::vector<size_t> column(n, n);
  std::string refusal;
  if (!m.points().empty()) {
    if (m.joint_names().size() != n) {
      refusal = "has " + std::to_string(m.joint_names().size()) + " joint names, the arm " + std::to_string(n);
    }
    for (size_t j = 0; j < n && refusal.empty(); ++j) {
      const auto it = std::find(m.joint_names().begin(), m.joint_names().end(), options.joint_names[j]);
      if (it == m.joint_names().end()) refusal = "lacks joint '" + options.joint_names[j] + "'";
      column[j] = static_cast<size_t>(it - m.joint_names().begin());
    }
  }
  std::vector<Point> points;
  for (size_t i = 0; i < m.points().size() && refusal.empty(); ++i) {
    const auto& p = m.points()[i];
    if (p.positions().size() != n || (!p.velocities().empty() && p.velocities().size() != n)) {
      refusal = "point " + std::to_string(i) + " has " + std::to_string(p.positions().size()) + " positions and " +
                std::to_string(p.velocities().size()) + " velocities";
      break;
    }
    Point pt;
    pt.t_s = p.time_from_start().sec() + p.time_from_start().nanosec() * 1e-9;
    for (size_t j = 0; j < n; ++j) {
      pt.q.push_back(p.positions()[column[j]]);
      pt.qd.push_back(p.velocities().empty() ? 0.0 : p.velocities()[column[j]]);
    }
    points.push_back(std::move(pt));
  }
  std::unique_lock<std::mutex> lock(mu);
  if (!refusal.empty()) {
    ++refused;
    lock.unlock();
    cv.notify_all();
    log::Warn("interop.driver.trajectory_refused", {{"reason", refusal}});
    return;
  }
  std::vector<double> q, qd;
  const auto now = Clock::now();
  Evaluate(now, &q, &qd);
  if (points.empty()) {
    ++stops;
    hold = q;
    active.clear();
  } else {
    trajectories.push_back(m);
    active = std::move(points);
    active_from = q;
    active_start = now;
  }
  cv.notify_all();
}

void FastDdsDriver::Impl::OnSuctionCommand(const behact_msgs::msg::SuctionCommand& m) {
  bool reply;
  {
    std::lock_guard<std::mutex> lock(mu);
    suction_on = m.on();
    suction_commands.push_back(m);
    reply = publishing;
  }
  cv.notify_all();
  if (reply) PublishSuction(m.on());  // a driver reports an IO change at once
}

void FastDdsDriver::Impl::PublishJoints(const std::vector<double>& q, const std::vector<double>& qd) {
  sensor_msgs::msg::JointState m;
  const int64_t now_ns = SystemNowNs();
  m.header(HeaderNow(now_ns, ""));
  m.name(options.joint_names);
  m.position(q);
  m.velocity(qd);
  if (!joint_writer->Write(m).ok()) log::Warn("interop.driver.write_failed", {{"topic", options.joint_states_topic}});
  {
    std::lock_guard<std::mutex> lock(mu);
    published_q = q;
    published_stamp_ns = now_ns;
    ++published;
  }
  cv.notify_all();
}

void FastDdsDriver::Impl::PublishSuction(bool on) {
  behact_msgs::msg::SuctionState m;
  m.header(HeaderNow(SystemNowNs(), "tool0"));
  m.on(on);
  // No vacuum sensor here: the cup never reports a seal.
  m.holding(false);
  if (!suction_writer->Write(m).ok())
    log::Warn("interop.driver.write_failed", {{"topic", options.suction_state_topic}});
}

void FastDdsDriver::Impl::Run() {
  const auto period =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / options.state_rate_hz));
  auto next = Clock::now();
  for (;;) {
    std::vector<double> q, qd;
    bool publish, on;
    {
      std::unique_lock<std::mutex> lock(mu);
      if (cv.wait_until(lock, next, [this] { return quit; })) return;
      const auto now = Clock::now();
      next += period;
      if (next < now) next = now + period;  // fell behind (a loaded machine): do not burst
      Evaluate(now, &q, &qd);
      publish = publishing;
      on = suction_on;
    }
    if (!publish) continue;
    PublishJoints(q, qd);
    PublishSuction(on);
  }
}

StatusOr<std::unique_ptr<FastDdsDriver>> FastDdsDriver::Create(const FastDdsDriverOptions& options) {
  if (options.joint_names.empty()) return InvalidArgumentError("the driver needs joint names");
  if (!options.initial_position_rad.empty() && options.initial_position_rad.size() != options.joint_names.size()) {
    return InvalidArgumentError("initial_position_rad needs one value per joint");
  }
  if (!(options.state_rate_hz >= 0.0)) return InvalidArgumentError("state_rate_hz must be >= 0");
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->hold = options.initial_position_rad;
  impl->hold.resize(options.joint_names.size(), 0.0);
  BEHACT_ASSIGN_OR_RETURN(impl->participant, Participant::Create(options.domain_id, "behact_fastdds_driver"));
  Participant* p = impl->participant.get();
  BEHACT_ASSIGN_OR_RETURN(impl->joint_writer, JointStateWriter::Create(p, options.joint_states_topic, StateQos()));
  BEHACT_ASSIGN_OR_RETURN(impl->suction_writer, SuctionStateWriter::Create(p, options.suction_state_topic, StateQos()));
  Impl* raw = impl.get();
  BEHACT_ASSIGN_OR_RETURN(impl->trajectory_reader,
                          TrajectoryReader::Create(
                              p, options.trajectory_topic, CommandQos(),
                              [raw](const trajectory_msgs::msg::JointTrajectory& m) { raw->OnTrajectory(m); }, 1));
  BEHACT_ASSIGN_OR_RETURN(impl->suction_reader,
                          SuctionCommandReader::Create(
                              p, options.suction_command_topic, CommandQos(),
                              [raw](const behact_msgs::msg::SuctionCommand& m) { raw->OnSuctionCommand(m); }, 1));
  if (options.state_rate_hz > 0.0) impl->ticker = std::thread([raw] { raw->Run(); });
  return std::unique_ptr<FastDdsDriver>(new FastDdsDriver(std::move(impl)));
}

FastDdsDriver::FastDdsDriver(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

FastDdsDriver::~FastDdsDriver() {
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    impl_->quit = true;
  }
  impl_->cv.notify_all();
  if (impl_->ticker.joinable()) impl_->ticker.join();
  // Readers first: their listeners use the writers and the state.
  impl_->trajectory_reader.reset();
  impl_->suction_reader.reset();
  impl_->joint_writer.reset();
  impl_->suction_writer.reset();
  impl_->participant.reset();
}

void FastDdsDriver::SetPublishing(bool on) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->publishing = on;
}

std::vector<double> FastDdsDriver::position() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  std::vector<double> q, qd;
  impl_->Evaluate(Clock::now(), &q, &qd);
  return q;
}

std::vector<trajectory_msgs::msg::JointTrajectory> FastDdsDriver::trajectories() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->trajectories;
}

int FastDdsDriver::stops_received() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->stops;
}

int FastDdsDriver::trajectories_refused() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->refused;
}

std::vector<behact_msgs::msg::SuctionCommand> FastDdsDriver::suction_commands() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->suction_commands;
}

std::vector<double> FastDdsDriver::last_published_position() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->published_q;
}

int64_t FastDdsDriver::last_published_stamp_ns() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->published_stamp_ns;
}

bool FastDdsDriver::WaitForTrajectories(size_t n, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(impl_->mu);
  return impl_->cv.wait_for(lock, timeout, [&] { return impl_->trajectories.size() >= n; });
}

bool FastDdsDriver::WaitForStops(int n, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(impl_->mu);
  return impl_->cv.wait_for(lock, timeout, [&] { return impl_->stops >= n; });
}

bool FastDdsDriver::WaitForSuctionCommands(size_t n, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(impl_->mu);
  return impl_->cv.wait_for(lock, timeout, [&] { return impl_->suction_commands.size() >= n; });
}

bool FastDdsDriver::WaitForRefused(int n, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(impl_->mu);
  return impl_->cv.wait_for(lock, timeout, [&] { return impl_->refused >= n; });
}

bool FastDdsDriver::WaitForIdle(std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(impl_->mu);
  return impl_->cv.wait_for(lock, timeout, [&] { return impl_->active.empty(); });
}

bool FastDdsDriver::WaitForCommandWriters(std::chrono::milliseconds timeout) const {
  const auto until = Clock::now() + timeout;
  if (!impl_->trajectory_reader->matched().WaitFor(1, timeout)) return false;
  const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - Clock::now());
  return impl_->suction_reader->matched().WaitFor(1, std::max(left, std::chrono::milliseconds(0)));
}

bool FastDdsDriver::WaitForStateReaders(std::chrono::milliseconds timeout) const {
  return impl_->joint_writer->matched().WaitFor(1, timeout);
}

uint64_t FastDdsDriver::states_published() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->published;
}

bool FastDdsDriver::WaitForStatesPublished(uint64_t n, std::chrono::milliseconds timeout) const {
  std::unique_lock<std::mutex> lock(impl_->mu);
  return impl_->cv.wait_for(lock, timeout, [&] { return impl_->published >= n; });
}

}  // namespace behact::interop
