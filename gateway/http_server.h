#pragma once
/// An event-driven HTTP/1.1 server (Boost.Beast on Asio; Beast stays inside http_server.cc).
/// A fixed number of I/O threads run every connection: an idle, slow or streaming
/// connection holds a socket and a few KiB, never a thread. Handlers that may block run
/// on a bounded worker pool; routes marked Lane::kInline run on the I/O thread and must
/// never block. Limits (header count and bytes, body bytes, time to receive a request,
/// keep-alive idle time, connections per client address and in total, a per-address
/// token bucket) are enforced while parsing, before any handler or hook runs.
/// Pipelined requests are answered in order. With a certificate and key it serves HTTPS.
///
/// Thread safety: Router is built before Serve and read-only after. HttpServer's Bind,
/// Serve and Stop may be called from any thread; Stream may be written from any thread.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <regex>
#include <string>
#include <utility>
#include <vector>

#include "services/common/status.h"

namespace behact::gateway::http {

/// Case-insensitive header names, in arrival order; several values per name allowed.
class Headers {
 public:
  /// The first value of `name`, or "" when absent.
  std::string Get(const std::string& name) const;
  bool Has(const std::string& name) const;
  /// Replaces every value of `name` with `value`.
  void Set(const std::string& name, const std::string& value);
  void Add(const std::string& name, const std::string& value);
  const std::vector<std::pair<std::string, std::string>>& all() const { return fields_; }
  size_t size() const { return fields_.size(); }

 private:
  std::vector<std::pair<std::string, std::string>> fields_;
};

struct Request {
  std::string method;                              ///< as sent, e.g. "GET"
  std::string target;                              ///< the request target as sent ("/v1/commands?limit=5")
  std::string path;                                ///< percent-decoded path, without the query
  std::multimap<std::string, std::string> params;  ///< decoded query parameters
  std::vector<std::string> matches;                ///< a regex route's groups; [0] is the whole path
  Headers headers;
  std::string body;
  std::string remote_address;  ///< the client's IP address, without the port
  int version = 11;            ///< 10 for HTTP/1.0, 11 for HTTP/1.1

  bool HasParam(const std::string& key) const { return params.count(key) > 0; }
  /// The first value of `key`, or "".
  std::string Param(const std::string& key) const;
  std::string Header(const std::string& name) const { return headers.Get(name); }
};

/// A streamed response body (chunked transfer encoding), written from any thread.
/// Writes are buffered up to a bound (HttpOptions::max_stream_buffer_bytes); a client
/// that reads slower than the producer writes is disconnected rather than buffered
/// without end. `closed()` turns true when the client goes away, the bound is exceeded
/// or the server stops: the producer should then drop the stream.
class Stream {
 public:
  Stream() = default;
  Stream(const Stream&) = delete;
  Stream& operator=(const Stream&) = delete;
  /// Queues `chunk`; false when the stream is closed (the chunk is dropped).
  bool Write(std::string chunk);
  /// Ends the body (the final empty chunk); later writes are dropped.
  void End();
  bool closed() const;
  /// Called once (from an I/O thread) when the stream closes for any reason.
  void SetOnClose(std::function<void()> fn);

  struct Sink;  // the connection side (http_server.cc)

 private:
  friend struct Sink;
  mutable std::mutex mu_;
  std::string pending_;  // written, not yet handed to the connection
  bool ended_ = false;
  bool closed_ = false;
  size_t max_buffer_bytes_ = 1 << 20;
  std::function<void()> wake_;  // posts a flush to the connection's strand
  std::function<void()> on_close_;
};

struct Response {
  int status = 200;
  Headers headers;
  std::string body;
  std::string content_type;  ///< empty: no Content-Type (an empty body)
  /// When set, the body is this stream (status and headers go first); `body` is ignored.
  std::shared_ptr<Stream> stream;

  void SetContent(std::string data, std::string type) {
    body = std::move(data);
    content_type = std::move(type);
  }
};

/// Where a route's handler runs.
enum class Lane {
  kInline,  ///< on the I/O thread: only for handlers that never block (/healthz)
  kPool,    ///< on the worker pool (the default: anything that may call another service)
  /// On a small pool of its own, so control calls (cancel, readiness) are not queued
  /// behind slow requests that fill the main pool.
  kControl,
};

using Handler = std::function<void(const Request&, Response&)>;

class Router {
 public:
  void Get(const std::string& pattern, Handler h, Lane lane = Lane::kPool) { Add("GET", pattern, std::move(h), lane); }
  void Post(const std::string& pattern, Handler h, Lane lane = Lane::kPool) {
    Add("POST", pattern, std::move(h), lane);
  }
  void Put(const std::string& pattern, Handler h, Lane lane = Lane::kPool) { Add("PUT", pattern, std::move(h), lane); }
  void Delete(const std::string& pattern, Handler h, Lane lane = Lane::kPool) {
    Add("DELETE", pattern, std::move(h), lane);
  }
  /// `pattern` is an exact path, or a regular expression (matched against the whole
  /// path) when it contains one of `()[]*+?\`; its groups become Request::matches.
  void Add(const std::string& method, const std::string& pattern, Handler h, Lane lane);

  struct Route {
    std::string method;
    std::string pattern;
    bool is_regex = false;
    std::regex regex;
    Handler handler;
    Lane lane = Lane::kPool;
  };
  /// The route for `method` and `path` (filling `matches`), or nullptr; `allowed` gets
  /// the methods the path has when it has some but not `method`.
  const Route* Find(const std::string& method, const std::string& path, std::vector<std::string>* matches,
                    std::vector<std::string>* allowed) const;

 private:
  std::vector<Route> routes_;
};

struct HttpServerOptions {
  /// I/O threads running every connection (Serve's thread is one of them).
  int io_threads = 2;
  /// Worker threads for Lane::kPool handlers, and requests that may wait for one;
  /// beyond it a request gets 503 with Retry-After.
  int worker_threads = 8;
  int max_queued_requests = 256;
  /// Threads and queue for Lane::kControl handlers.
  int control_threads = 2;
  int max_queued_control = 64;

  size_t max_header_count = 100;                     ///< beyond: 431
  size_t max_header_bytes = 16 * 1024;               ///< request line + headers; beyond: 431
  size_t max_body_bytes = 64 * 1024;                 ///< beyond: 413
  size_t max_target_bytes = 8 * 1024;                ///< beyond: 414
  std::chrono::milliseconds request_timeout{10000};  ///< first byte to full request; beyond: 408 and close
  std::chrono::milliseconds idle_timeout{30000};     ///< keep-alive wait for the next request
  std::chrono::milliseconds write_timeout{10000};    ///< one response write (or stream chunk) to drain
  size_t max_stream_buffer_bytes = 1 << 20;          ///< per Stream, see Stream

  int max_connections = 4096;             ///< in total; beyond: closed at accept
  int max_connections_per_address = 256;  ///< per client IP; beyond: closed at accept
  int listen_backlog = 4096;              ///< the kernel caps it at net.core.somaxconn

  /// Token bucket per client address: `rate_limit_per_s` requests a second, bursts of
  /// `rate_limit_burst`; beyond: 429 with Retry-After. 0: no rate limit.
  double rate_limit_per_s = 50;
  double rate_limit_burst = 100;
  /// Paths never rate limited (liveness and readiness probes).
  std::vector<std::string> rate_limit_exempt = {"/healthz", "/readyz"};

  /// PEM files; both set: serve HTTPS only.
  std::string tls_cert_file;
  std::string tls_key_file;

  /// Static files at `/` (index.html for a folder), for GET and HEAD paths no route has;
  /// empty: none.
  std::string static_dir;
};

/// Counters of what the server refused, for /metrics.
struct HttpServerStats {
  uint64_t connections_accepted = 0;
  uint64_t connections_refused_total = 0;    ///< over max_connections
  uint64_t connections_refused_address = 0;  ///< over max_connections_per_address
  uint64_t rate_limited = 0;                 ///< 429s
  uint64_t overloaded = 0;                   ///< 503s for a full worker queue
  uint64_t request_timeouts = 0;             ///< 408s
  uint64_t header_limit = 0;                 ///< 431s
  uint64_t streams_dropped = 0;              ///< streams closed over their buffer bound
  int64_t open_connections = 0;
};

/// Runs on the I/O thread once a request's header is complete, before its body is read
/// (Request::body is empty) and after the limits and the rate limit: returns true when it
/// answered `res` itself (a 401, a CORS preflight). Headers it sets on `res` when it returns
/// false stay on the handler's response. Must not block.
using PreRoutingHook = std::function<bool(const Request&, Response&)>;
/// Called once per response with its status (server-made errors included).
using ResponseHook = std::function<void(int status)>;

/// The JSON error body {"error": {"code", "message"}} every error answer uses.
std::string ErrorJson(const std::string& code, const std::string& message);

class HttpServer {
 public:
  HttpServer(Router router, HttpServerOptions options, PreRoutingHook pre_routing = nullptr,
             ResponseHook on_response = nullptr);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  /// Binds `host:port` (0: ephemeral) and loads the TLS files; returns the bound port.
  StatusOr<int> Bind(const std::string& host, int port);
  /// Serves until Stop(); call after Bind. Runs io_threads threads (this one included).
  void Serve();
  /// Stops accepting, closes every connection (open streams end) and makes Serve return.
  void Stop();

  HttpServerStats stats() const;
  bool tls() const;

  class Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace behact::gateway::http
