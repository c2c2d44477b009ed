#pragma once
/// The bridge's command -> state round trip as the benchmarks measure it: a suction command sent
/// through DdsArmClient, answered by an arm on the other side of DDS with a suction state. Shared
/// by bench_bridge (against the Cyclone echo arm) and interop's bench_bridge_interop (against the
/// Fast DDS driver as well), so that both figures come from the same code. Header-only.

#include <algorithm>
#include <chrono>
#include <vector>

#include "robot_bridge/dds_arm_client.h"

namespace behact::bridge::testing {

inline double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

/// The `p`-quantile (0..1) of `v`, 0 when empty.
inline double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * v.size()))];
}

/// One command -> state round trip: a suction toggle to `on`, until the arm's suction state
/// says `on`, microseconds in `*us`. Also, when given, the time until the state reached the
/// client's DDS listener and the time spent in the command's write call. UNAVAILABLE after 1 s
/// without the answer.
inline Status SuctionRoundTrip(DdsArmClient& arm, bool on, double* us, double* listener_us = nullptr,
                               double* write_us = nullptr) {
  using Clock = std::chrono::steady_clock;
  const ArmSnapshot before = arm.Snapshot();
  const auto t0 = Clock::now();
  BEHACT_RETURN_IF_ERROR(arm.SendSuction(on));
  if (write_us) *write_us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  uint64_t v = before.version;
  for (;;) {
    v = arm.WaitForUpdate(v, t0 + std::chrono::seconds(1));
    const ArmSnapshot s = arm.Snapshot();
    if (s.suction_count > before.suction_count && s.suction_on == on) {
      if (listener_us) *listener_us = std::chrono::duration<double, std::micro>(s.suction_received - t0).count();
      break;
    }
    if (Clock::now() - t0 > std::chrono::seconds(1)) return UnavailableError("no suction state echo");
  }
  *us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
  return Status::Ok();
}

}  // namespace behact::bridge::testing
