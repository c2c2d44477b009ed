#pragma once
/// What the tests on a private PostgreSQL server (postgres_server.h) share: one server per test
/// binary, SQL of the test's own for set-up and inspection, a fresh database per case, and a
/// loopback port that refuses connections. Header-only; needs behact_postgres and GoogleTest at link time.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <memory>
#include <string>
#include <vector>

#include "services/common/postgres.h"
#include "services/common/testing/postgres_server.h"

namespace behact::testing {

/// One server for the cases of a test binary that do not stop it: started on first use, stopped at
/// exit; `status` says why there is none (NOT_FOUND: PostgreSQL's server is not installed).
struct SharedServer {
  std::unique_ptr<PostgresServer> server;
  Status status;
};

inline SharedServer& Shared() {
  static SharedServer shared = [] {
    SharedServer s;
    auto started = PostgresServer::Start();
    if (started.ok()) {
      s.server = std::move(*started);
    } else {
      s.status = started.status();
    }
    return s;
  }();
  return shared;
}

/// The rows `sql` returns on `url`, as text (a failure is the test's); for set-up and inspection.
inline std::vector<std::vector<std::string>> Query(const std::string& url, const std::string& sql) {
  std::vector<std::vector<std::string>> rows;
  auto conn = pg::Connection::Open(url, "test");
  if (!conn.ok()) {
    ADD_FAILURE() << conn.status().ToString();
    return rows;
  }
  auto r = (*conn)->Exec("query", sql);
  if (!r.ok()) {
    ADD_FAILURE() << sql << ": " << r.status().ToString();
    return rows;
  }
  for (int i = 0; i < r->rows(); ++i) {
    rows.emplace_back();
    for (int c = 0; c < r->columns(); ++c) rows.back().push_back(r->Text(i, c));
  }
  return rows;
}

/// A new, empty database on `server` named `prefix` and a counter: its URL.
inline std::string FreshDatabase(const PostgresServer& server, const std::string& prefix) {
  static int count = 0;
  const std::string name = prefix + std::to_string(++count);
  Query(server.url(), "CREATE DATABASE " + name);  // a name of ours: identifiers cannot be parameters
  return server.url(name);
}

/// A loopback port with a socket bound to it but not listening: connecting is refused at once,
/// and no other process can take the port while this lives.
class ClosedPort {
 public:
  ClosedPort() : fd_(::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0)) {
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t length = sizeof(address);
    EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
    EXPECT_EQ(::getsockname(fd_, reinterpret_cast<sockaddr*>(&address), &length), 0);
    port_ = ntohs(address.sin_port);
  }
  ~ClosedPort() { ::close(fd_); }
  ClosedPort(const ClosedPort&) = delete;
  ClosedPort& operator=(const ClosedPort&) = delete;
  int port() const { return port_; }

 private:
  int fd_;
  int port_ = 0;
};

}  // namespace behact::testing
