// The gateway's HTTP server (gateway/http_server.cc on Boost.Beast: request line and header
// parsing, its limits, chunked and sized bodies, pipelining, routing with path groups, query
// decoding and static files) on raw bytes from a client. One server, with the gateway's limits
// and routes shaped like the REST API's, runs in this process on a loopback port; each input is
// written to a fresh connection, the write side is shut, and the answer is read to the close.
//
// Input: raw bytes, one or more HTTP/1.1 requests or anything else.
//
// Properties (a violation traps):
//  - a handler never sees a request beyond the limits (header count, target length, body size);
//  - the server answers with a status line or closes, and closes once the client has shut its
//    side and every request it sent is answered (no hang until a timeout);
//  - a static file is never served from outside the static folder (the file beside it, whose
//    marker would show in the answer when the request did not carry it, stays unread);
//  - the server stays up: every input connects.

#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <string_view>
#include <thread>

#include "fuzz/fuzz_util.h"
#include "gateway/http_server.h"
#include "gateway/raw_http_client.h"

namespace behact::fuzz {
namespace {

using gateway::http::HttpServer;
using gateway::http::HttpServerOptions;
using gateway::http::Lane;
using gateway::http::Request;
using gateway::http::Response;
using gateway::http::Router;
using gateway::http::Stream;

constexpr char kOutsideMarker[] = "behact-fuzz-outside-static-dir";

HttpServerOptions Limits() {
  HttpServerOptions o;  // the gateway's defaults: 100 headers, 16 KiB of head, 64 KiB of body
  o.io_threads = 1;
  o.worker_threads = 2;
  o.control_threads = 1;
  o.rate_limit_per_s = 0;  // every input comes from 127.0.0.1: a rate limit would answer 429 only
  return o;
}

void CheckLimits(const Request& req) {
  static const HttpServerOptions limits = Limits();
  if (req.headers.size() > limits.max_header_count) __builtin_trap();
  if (req.target.size() > limits.max_target_bytes) __builtin_trap();
  if (req.body.size() > limits.max_body_bytes) __builtin_trap();
}

void Echo(const Request& req, Response& res) {
  CheckLimits(req);
  std::string out = req.method + " " + req.path + "\n";
  for (size_t i = 1; i < req.matches.size(); ++i) out += "match " + req.matches[i] + "\n";
  for (const auto& [k, v] : req.params) out += "param " + k + "=" + v + "\n";
  out += "body " + std::to_string(req.body.size()) + "\n";
  res.SetContent(std::move(out), "text/plain");
}

class Server {
 public:
  Server() {
    // static/ holds the web client stand-in; the marker file sits beside it, outside.
    const std::filesystem::path root = ScratchDir() / "http";
    std::filesystem::create_directories(root / "static" / "sub");
    std::ofstream(root / "static" / "index.html") << "<!doctype html><title>index</title>";
    std::ofstream(root / "static" / "sub" / "app.js") << "console.log(1);";
    std::ofstream(root / "secret.txt") << kOutsideMarker;
    HttpServerOptions options = Limits();
    options.static_dir = (root / "static").string();

    Router r;
    r.Get(
        "/healthz", [](const Request& req, Response& res) { CheckLimits(req), res.SetContent("ok", "text/plain"); },
        Lane::kInline);
    r.Get("/readyz", Echo, Lane::kControl);
    r.Get("/v1/commands", Echo);
    r.Post("/v1/commands", Echo);
    r.Post("/v1/plan", Echo);
    r.Get("/v1/behaviors", Echo);
    r.Get(R"(/v1/commands/([^/]+))", Echo);
    r.Post(R"(/v1/commands/([^/]+)/cancel)", Echo, Lane::kControl);
    r.Get(R"(/v1/commands/([^/]+)/events)", [](const Request& req, Response& res) {
      CheckLimits(req);
      auto s = std::make_shared<Stream>();
      s->Write("event: status\ndata: {}\n\n");
      s->End();
      res.content_type = "text/event-stream";
      res.stream = s;
    });
    server_ = std::make_unique<HttpServer>(std::move(r), std::move(options));
    auto bound = server_->Bind("127.0.0.1", 0);
    if (!bound.ok()) __builtin_trap();
    port_ = *bound;
    thread_ = std::thread([this] { server_->Serve(); });
  }
  ~Server() {
    server_->Stop();
    thread_.join();
  }
  int port() const { return port_; }

 private:
  std::unique_ptr<HttpServer> server_;
  int port_ = 0;
  std::thread thread_;
};

}  // namespace

/// Names the property that failed (and errno when there is one) and traps.
[[noreturn]] void Violated(const char* what, int err) {
  std::fprintf(stderr, "http_request_fuzz: %s%s%s\n", what, err ? ": " : "", err ? std::strerror(err) : "");
  __builtin_trap();
}

/// Reads `fd` into `*out` until the peer closes (true) or 10 s pass (false).
bool ReadToClose(int fd, std::string* out) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  char buf[8192];
  for (;;) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now()).count();
    if (left <= 0) return false;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left)) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n < 0 && errno == EINTR) continue;  // libFuzzer's timer signal
    if (n <= 0) return true;                // closed, or reset by a server that closed with input unread
    out->append(buf, static_cast<size_t>(n));
  }
}

}  // namespace behact::fuzz

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using behact::fuzz::ReadToClose;
  static behact::fuzz::Server server;
  // Each input is a new connection, and the server's side of each closed one waits in TIME_WAIT
  // for a minute: from one source address the ephemeral ports run out after about 28,000
  // inputs. Spreading the clients over 127.0.0.2-127.0.0.254 keeps connects from failing on that.
  static int source = 1;
  source = source % 253 + 2;
  const int fd = behact::gateway::testing::Connect(server.port(), source);
  if (fd < 0) behact::fuzz::Violated("cannot connect to the server", errno);
  // The server may refuse and close before reading everything: a failed send is an answer too.
  behact::gateway::testing::SendAll(fd, std::string(reinterpret_cast<const char*>(data), size));
  ::shutdown(fd, SHUT_WR);
  std::string answer;
  const bool closed = ReadToClose(fd, &answer);
  ::close(fd);
  if (!closed) behact::fuzz::Violated("the client shut its side, yet the server kept the connection 10 s", 0);
  if (answer.size() >= 5 && answer.compare(0, 5, "HTTP/") != 0) {
    behact::fuzz::Violated("an answer without a status line", 0);
  }
  // The marker file is outside the static folder: its text in an answer means it was served,
  // unless the request carried the text itself (an error answer may quote the request).
  const std::string_view input(reinterpret_cast<const char*>(data), size);
  if (answer.find(behact::fuzz::kOutsideMarker) != std::string::npos &&
      input.find(behact::fuzz::kOutsideMarker) == std::string_view::npos) {
    behact::fuzz::Violated("a file outside the static folder was served", 0);
  }
  return 0;
}
