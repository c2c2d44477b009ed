#pragma once
/// A raw-socket HTTP/1.1 client for the HTTP server's tests and benchmarks: what a
/// library client hides (pipelining, partial requests, floods, chosen source addresses)
/// is what they need. Blocking, bounded by explicit timeouts; loopback only.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

namespace behact::gateway::testing {

using namespace std::chrono_literals;

/// Raises RLIMIT_NOFILE to its hard limit (thousands of held connections need it).
inline void RaiseFdLimit() {
  rlimit lim{};
  if (getrlimit(RLIMIT_NOFILE, &lim) == 0 && lim.rlim_cur < lim.rlim_max) {
    lim.rlim_cur = lim.rlim_max;
    setrlimit(RLIMIT_NOFILE, &lim);
  }
}

/// This process's resident memory (VmRSS), kB.
inline long RssKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

/// A loopback TCP connection from source address 127.0.0.`source` (spreads clients over
/// several addresses, as distinct hosts would be). -1 on failure.
inline int Connect(int port, int source = 1) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return -1;
  int one = 1;
  setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof(one));
  sockaddr_in src{};
  src.sin_family = AF_INET;
  src.sin_addr.s_addr = htonl(0x7f000000u | static_cast<uint32_t>(source));
  if (source != 1 && ::bind(fd, reinterpret_cast<sockaddr*>(&src), sizeof(src)) != 0) {
    ::close(fd);
    return -1;
  }
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    // A signal (a profiler's or libFuzzer's timer) interrupts connect, which then completes in
    // the background: wait for it and read its outcome.
    int err = errno;
    if (err == EINTR) {
      pollfd p{fd, POLLOUT, 0};
      while (::poll(&p, 1, 5000) < 0 && errno == EINTR) {
      }
      socklen_t len = sizeof(err);
      if (::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) != 0) err = errno;
    }
    if (err != 0) {
      ::close(fd);
      errno = err;
      return -1;
    }
  }
  return fd;
}

inline bool SendAll(int fd, const std::string& data) {
  size_t off = 0;
  while (off < data.size()) {
    const ssize_t n = ::send(fd, data.data() + off, data.size() - off, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    off += static_cast<size_t>(n);
  }
  return true;
}

/// Reads until `done(buffer)` or the peer closes or `timeout` passes; returns what came.
template <class Done>
std::string ReadUntil(int fd, Done done, std::chrono::milliseconds timeout = 5000ms) {
  std::string buf;
  const auto end = std::chrono::steady_clock::now() + timeout;
  char tmp[8192];
  while (!done(buf)) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) break;
    const ssize_t n = ::recv(fd, tmp, sizeof(tmp), 0);
    if (n <= 0) break;
    buf.append(tmp, static_cast<size_t>(n));
  }
  return buf;
}

struct Reply {
  int status = 0;
  std::string head;
  std::string body;
};

/// Parses the responses with Content-Length in `raw`, in order.
inline std::vector<Reply> ParseReplies(const std::string& raw) {
  std::vector<Reply> out;
  size_t pos = 0;
  while (pos < raw.size()) {
    const size_t end = raw.find("\r\n\r\n", pos);
    if (end == std::string::npos) break;
    Reply r;
    r.head = raw.substr(pos, end - pos);
    r.status = std::atoi(r.head.c_str() + 9);
    size_t len = 0;
    const size_t cl = r.head.find("Content-Length: ");
    if (cl != std::string::npos) len = std::stoul(r.head.substr(cl + 16));
    if (end + 4 + len > raw.size()) break;
    r.body = raw.substr(end + 4, len);
    out.push_back(r);
    pos = end + 4 + len;
  }
  return out;
}

inline size_t CountReplies(const std::string& raw) { return ParseReplies(raw).size(); }

/// One request on a fresh connection; the first reply (status 0 when none came).
inline Reply Exchange(int port, const std::string& request, int source = 1,
                      std::chrono::milliseconds timeout = 5000ms) {
  const int fd = Connect(port, source);
  if (fd < 0) return {};
  SendAll(fd, request);
  const std::string raw = ReadUntil(
      fd, [](const std::string& b) { return CountReplies(b) >= 1; }, timeout);
  ::close(fd);
  auto replies = ParseReplies(raw);
  return replies.empty() ? Reply{} : replies.front();
}

}  // namespace behact::gateway::testing
