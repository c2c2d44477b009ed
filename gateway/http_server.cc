#include "gateway/http_server.h"

#include <boost/asio.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>
#include <type_traits>
#include <unordered_map>

#include <nlohmann/json.hpp>

#include "services/common/config.h"
#include "services/common/log.h"

namespace behact::gateway::http {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
using tcp = asio::ip::tcp;
using Clock = std::chrono::steady_clock;

// ---------------------------------------------------------------------------------------------
// Plain types.

namespace {

bool IEquals(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(a[i])) != std::tolower(static_cast<unsigned char>(b[i]))) return false;
  }
  return true;
}

/// Header values must not carry CR or LF into the response (header injection).
std::string CleanHeaderText(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    if (c != '\r' && c != '\n' && c != '\0') out.push_back(c);
  }
  return out;
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

/// Percent-decodes `s` (and '+' as a space when `plus_is_space`).
std::string Decode(std::string_view s, bool plus_is_space) {
  std::string out;
  out.reserve(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size()) {
      const int hi = HexValue(s[i + 1]), lo = HexValue(s[i + 2]);
      if (hi >= 0 && lo >= 0) {
        out.push_back(static_cast<char>(hi * 16 + lo));
        i += 2;
        continue;
      }
    }
    out.push_back(plus_is_space && s[i] == '+' ? ' ' : s[i]);
  }
  return out;
}

void ParseQuery(std::string_view query, std::multimap<std::string, std::string>* out) {
  size_t pos = 0;
  while (pos <= query.size()) {
    size_t amp = query.find('&', pos);
    if (amp == std::string_view::npos) amp = query.size();
    std::string_view pair = query.substr(pos, amp - pos);
    if (!pair.empty()) {
      const size_t eq = pair.find('=');
      if (eq == std::string_view::npos) {
        out->emplace(Decode(pair, true), "");
      } else {
        out->emplace(Decode(pair.substr(0, eq), true), Decode(pair.substr(eq + 1), true));
      }
    }
    pos = amp + 1;
  }
}

const char* ContentTypeFor(const std::filesystem::path& p) {
  const std::string ext = p.extension().string();
  if (ext == ".html" || ext == ".htm") return "text/html";
  if (ext == ".js" || ext == ".mjs") return "text/javascript";
  if (ext == ".css") return "text/css";
  if (ext == ".json") return "application/json";
  if (ext == ".png") return "image/png";
  if (ext == ".jpg" || ext == ".jpeg") return "image/jpeg";
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".txt") return "text/plain";
  if (ext == ".wasm") return "application/wasm";
  return "application/octet-stream";
}

const char* ReasonPhrase(int status) {
  const beast::string_view r = bhttp::obsolete_reason(static_cast<bhttp::status>(status));
  return r.empty() ? "Unknown" : r.data();
}

bool IsRegexPattern(const std::string& p) { return p.find_first_of("()[]*+?\\") != std::string::npos; }

}  // namespace

std::string ErrorJson(const std::string& code, const std::string& message) {
  return DumpJson(nlohmann::json{{"error", {{"code", code}, {"message", message}}}});
}

std::string Headers::Get(const std::string& name) const {
  for (const auto& [k, v] : fields_) {
    if (IEquals(k, name)) return v;
  }
  return "";
}

bool Headers::Has(const std::string& name) const {
  for (const auto& [k, v] : fields_) {
    if (IEquals(k, name)) return true;
  }
  return false;
}

void Headers::Set(const std::string& name, const std::string& value) {
  fields_.erase(std::remove_if(fields_.begin(), fields_.end(), [&](const auto& f) { return IEquals(f.first, name); }),
                fields_.end());
  fields_.emplace_back(name, value);
}

void Headers::Add(const std::string& name, const std::string& value) { fields_.emplace_back(name, value); }

std::string Request::Param(const std::string& key) const {
  auto it = params.find(key);
  return it == params.end() ? "" : it->second;
}

void Router::Add(const std::string& method, const std::string& pattern, Handler h, Lane lane) {
  Route r;
  r.method = method;
  r.pattern = pattern;
  r.is_regex = IsRegexPattern(pattern);
  if (r.is_regex) r.regex = std::regex(pattern, std::regex::ECMAScript);
  r.handler = std::move(h);
  r.lane = lane;
  routes_.push_back(std::move(r));
}

const Router::Route* Router::Find(const std::string& method, const std::string& path, std::vector<std::string>* matches,
                                  std::vector<std::string>* allowed) const {
  for (const Route& r : routes_) {
    std::smatch m;
    const bool hit = r.is_regex ? std::regex_match(path, m, r.regex) : r.pattern == path;
    if (!hit) continue;
    if (r.method == method) {
      matches->clear();
      if (r.is_regex) {
        for (const auto& g : m) matches->push_back(g.str());
      } else {
        matches->push_back(path);
      }
      return &r;
    }
    if (std::find(allowed->begin(), allowed->end(), r.method) == allowed->end()) allowed->push_back(r.method);
  }
  return nullptr;
}

// ---------------------------------------------------------------------------------------------
// Stream: the producer side. The connection side (Sink) takes what was written on its strand.

struct Stream::Sink {
  /// Takes the pending bytes; `ended`/`closed` report the stream's state.
  static std::string Take(Stream& s, bool* ended, bool* closed) {
    std::lock_guard<std::mutex> lock(s.mu_);
    *ended = s.ended_;
    *closed = s.closed_;
    return std::move(s.pending_);
  }
  static void Attach(Stream& s, std::function<void()> wake, size_t max_buffer_bytes) {
    std::lock_guard<std::mutex> lock(s.mu_);
    s.wake_ = std::move(wake);
    s.max_buffer_bytes_ = max_buffer_bytes;
    if (!s.pending_.empty() || s.ended_ || s.closed_) s.wake_();
  }
  /// Marks the stream closed (the connection ended) and runs its close callback once.
  static void Detach(Stream& s) {
    std::function<void()> on_close;
    {
      std::lock_guard<std::mutex> lock(s.mu_);
      s.wake_ = nullptr;
      s.closed_ = true;
      s.pending_.clear();
      on_close = std::move(s.on_close_);
      s.on_close_ = nullptr;
    }
    if (on_close) on_close();
  }
};

bool Stream::Write(std::string chunk) {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_ || ended_) return false;
  if (pending_.size() + chunk.size() > max_buffer_bytes_) {
    // The client reads slower than we write: drop it rather than buffer without end.
    closed_ = true;
    pending_.clear();
    if (wake_) wake_();
    return false;
  }
  const bool was_empty = pending_.empty();
  pending_ += chunk;
  // Posting under the lock orders it before a Detach that clears wake_.
  if (was_empty && wake_) wake_();
  return true;
}

void Stream::End() {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_ || ended_) return;
  ended_ = true;
  if (wake_) wake_();
}

bool Stream::closed() const {
  std::lock_guard<std::mutex> lock(mu_);
  return closed_;
}

void Stream::SetOnClose(std::function<void()> fn) {
  bool run_now = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (closed_) {
      run_now = true;
    } else {
      on_close_ = std::move(fn);
    }
  }
  if (run_now && fn) fn();
}

// ---------------------------------------------------------------------------------------------
// Worker pools, the rate limiter, the request parser.

namespace {

/// Fixed threads over a bounded FIFO; TrySubmit refuses when the queue is full.
class WorkerPool {
 public:
  WorkerPool(int threads, size_t max_queue) : max_queue_(max_queue) {
    for (int i = 0; i < std::max(1, threads); ++i) threads_.emplace_back([this] { Loop(); });
  }
  ~WorkerPool() { Shutdown(); }
  bool TrySubmit(std::function<void()> fn) {
    std::lock_guard<std::mutex> lock(mu_);
    if (stop_ || queue_.size() >= max_queue_) return false;
    queue_.push_back(std::move(fn));
    cv_.notify_one();
    return true;
  }
  /// Drops what is queued, lets running tasks finish, joins.
  void Shutdown() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stop_ && threads_.empty()) return;
      stop_ = true;
      queue_.clear();
    }
    cv_.notify_all();
    for (auto& t : threads_) {
      if (t.joinable()) t.join();
    }
    threads_.clear();
  }

 private:
  void Loop() {
    for (;;) {
      std::function<void()> fn;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
        if (stop_) return;
        fn = std::move(queue_.front());
        queue_.pop_front();
      }
      fn();
    }
  }
  const size_t max_queue_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> queue_;
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

/// One token bucket per client address.
class RateLimiter {
 public:
  RateLimiter(double rate_per_s, double burst) : rate_(rate_per_s), burst_(std::max(1.0, burst)) {}
  bool enabled() const { return rate_ > 0; }
  /// Takes one token for `address`; false (and the seconds until one is back) when empty.
  bool Take(const std::string& address, double* retry_after_s) {
    const auto now = Clock::now();
    std::lock_guard<std::mutex> lock(mu_);
    if (buckets_.size() > kPruneAbove) Prune(now);
    auto [it, fresh] = buckets_.try_emplace(address, Bucket{burst_, now});
    Bucket& b = it->second;
    if (!fresh) {
      b.tokens = std::min(burst_, b.tokens + rate_ * std::chrono::duration<double>(now - b.last).count());
      b.last = now;
    }
    if (b.tokens >= 1.0) {
      b.tokens -= 1.0;
      return true;
    }
    *retry_after_s = (1.0 - b.tokens) / rate_;
    return false;
  }

 private:
  struct Bucket {
    double tokens;
    Clock::time_point last;
  };
  static constexpr size_t kPruneAbove = 10000;
  // Full buckets carry no state worth keeping.
  void Prune(Clock::time_point now) {
    for (auto it = buckets_.begin(); it != buckets_.end();) {
      const double t = it->second.tokens + rate_ * std::chrono::duration<double>(now - it->second.last).count();
      it = t >= burst_ ? buckets_.erase(it) : std::next(it);
    }
  }
  const double rate_, burst_;
  std::mutex mu_;
  std::unordered_map<std::string, Bucket> buckets_;
};

/// Builds a Request while Beast parses, counting headers (Beast limits only their bytes).
class RequestParser : public bhttp::basic_parser<true> {
 public:
  RequestParser(const HttpServerOptions& o, Request* req) : opts_(o), req_(req) {
    header_limit(static_cast<std::uint32_t>(o.max_header_bytes));
    body_limit(o.max_body_bytes);
    // Not eager: put() returns once the header is complete, so its checks run before the body is read.
    eager(false);
  }
  /// The HTTP status a parse error maps to (0: not one of the limits).
  int limit_status() const { return limit_status_; }
  bool expect_continue() const { return expect_continue_; }

 private:
  void on_request_impl(bhttp::verb, beast::string_view method, beast::string_view target, int version,
                       beast::error_code& ec) override {
    if (target.size() > opts_.max_target_bytes) {
      limit_status_ = 414;
      ec = bhttp::error::bad_target;
      return;
    }
    req_->method = std::string(method);
    req_->target = std::string(target);
    req_->version = version;
  }
  void on_response_impl(int, beast::string_view, int, beast::error_code&) override {}
  void on_field_impl(bhttp::field name, beast::string_view name_string, beast::string_view value,
                     beast::error_code& ec) override {
    if (++count_ > opts_.max_header_count) {
      limit_status_ = 431;
      ec = bhttp::error::header_limit;
      return;
    }
    if (name == bhttp::field::expect && beast::iequals(value, "100-continue")) expect_continue_ = true;
    req_->headers.Add(std::string(name_string), std::string(value));
  }
  void on_header_impl(beast::error_code&) override {}
  void on_body_init_impl(const boost::optional<std::uint64_t>& content_length, beast::error_code& ec) override {
    if (content_length && *content_length > opts_.max_body_bytes) {
      limit_status_ = 413;
      ec = bhttp::error::body_limit;
      return;
    }
    if (content_length) req_->body.reserve(static_cast<size_t>(*content_length));
  }
  size_t on_body_impl(beast::string_view body, beast::error_code& ec) override { return Append(body, ec); }
  void on_chunk_header_impl(std::uint64_t, beast::string_view, beast::error_code&) override {}
  size_t on_chunk_body_impl(std::uint64_t, beast::string_view body, beast::error_code& ec) override {
    return Append(body, ec);
  }
  void on_finish_impl(beast::error_code&) override {}

  size_t Append(beast::string_view body, beast::error_code& ec) {
    if (req_->body.size() + body.size() > opts_.max_body_bytes) {
      limit_status_ = 413;
      ec = bhttp::error::body_limit;
      return 0;
    }
    req_->body.append(body.data(), body.size());
    return body.size();
  }

  const HttpServerOptions& opts_;
  Request* req_;
  size_t count_ = 0;
  int limit_status_ = 0;
  bool expect_continue_ = false;
};

/// The status line, headers and (unless `head_only`) body of a complete response.
std::string Serialize(const Response& res, bool keep_alive, bool head_only) {
  std::string out;
  out.reserve(256 + res.body.size());
  out += "HTTP/1.1 " + std::to_string(res.status) + " " + ReasonPhrase(res.status) + "\r\n";
  for (const auto& [k, v] : res.headers.all()) {
    if (IEquals(k, "Content-Length") || IEquals(k, "Transfer-Encoding") || IEquals(k, "Connection")) continue;
    out += CleanHeaderText(k) + ": " + CleanHeaderText(v) + "\r\n";
  }
  if (!res.content_type.empty()) out += "Content-Type: " + CleanHeaderText(res.content_type) + "\r\n";
  const bool no_body = res.status == 204 || res.status == 304 || (res.status >= 100 && res.status < 200);
  if (res.stream) {
    out += "Transfer-Encoding: chunked\r\n";
  } else if (!no_body) {
    out += "Content-Length: " + std::to_string(res.body.size()) + "\r\n";
  }
  out += keep_alive ? "Connection: keep-alive\r\n\r\n" : "Connection: close\r\n\r\n";
  if (!res.stream && !no_body && !head_only) out += res.body;
  return out;
}

Response ErrorResponse(int status, const std::string& code, const std::string& message) {
  Response res;
  res.status = status;
  res.SetContent(ErrorJson(code, message), "application/json");
  return res;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The server.

class SessionBase : public std::enable_shared_from_this<SessionBase> {
 public:
  virtual ~SessionBase() = default;
  /// Writes `res` (on the connection's strand).
  virtual void Send(Response res) = 0;
  /// Closes the connection at once (on the strand).
  virtual void Close() = 0;
  virtual asio::any_io_executor executor() = 0;
};

class HttpServer::Impl {
 public:
  Impl(Router router, HttpServerOptions options, PreRoutingHook pre, ResponseHook on_response)
      : router_(std::move(router)),
        opts_(std::move(options)),
        pre_routing_(std::move(pre)),
        on_response_(std::move(on_response)),
        limiter_(opts_.rate_limit_per_s, opts_.rate_limit_burst),
        pool_(opts_.worker_threads, static_cast<size_t>(std::max(0, opts_.max_queued_requests))),
        control_pool_(opts_.control_threads, static_cast<size_t>(std::max(0, opts_.max_queued_control))),
        acceptor_(asio::make_strand(ioc_)),
        accept_retry_(acceptor_.get_executor()),
        work_(asio::make_work_guard(ioc_)) {}

  ~Impl() {
    Stop();
    pool_.Shutdown();
    control_pool_.Shutdown();
  }

  StatusOr<int> Bind(const std::string& host, int port);
  void Serve();
  void Stop();
  void Accept();
  void OnAccept(beast::error_code ec, tcp::socket socket);

  /// Checks a request whose header is complete, before its body is read (on the session's
  /// strand): the target, the rate limit, the pre-routing hook. True when `res` is the answer.
  bool CheckHead(Request& req, Response* res);
  /// Routes a complete request (on the session's strand): 404/405, static files, then the
  /// handler on its lane. `res` carries what the pre-routing hook set.
  void Dispatch(const std::shared_ptr<SessionBase>& session, Request req, Response res);
  void Responded(int status) {
    if (on_response_) on_response_(status);
  }
  void Unregister(SessionBase* s, const std::string& address) {
    std::lock_guard<std::mutex> lock(conn_mu_);
    sessions_.erase(s);
    auto it = per_address_.find(address);
    if (it != per_address_.end() && --it->second <= 0) per_address_.erase(it);
    --open_;
  }

  const HttpServerOptions& opts() const { return opts_; }
  std::atomic<uint64_t> accepted_{0}, refused_total_{0}, refused_address_{0}, rate_limited_{0}, overloaded_{0},
      timeouts_{0}, header_limit_{0}, streams_dropped_{0};
  int64_t open_connections() {
    std::lock_guard<std::mutex> lock(conn_mu_);
    return open_;
  }
  bool tls() const { return ssl_ctx_ != nullptr; }

 private:
  bool ServeStatic(const Request& req, Response* res);

  Router router_;
  HttpServerOptions opts_;
  PreRoutingHook pre_routing_;
  ResponseHook on_response_;
  RateLimiter limiter_;
  WorkerPool pool_, control_pool_;
  std::filesystem::path static_root_;  // canonical static_dir

  std::mutex conn_mu_;  // guards sessions_, per_address_, open_
  std::map<SessionBase*, std::weak_ptr<SessionBase>> sessions_;
  std::unordered_map<std::string, int> per_address_;
  int64_t open_ = 0;
  uint64_t refusals_logged_ = 0;

  std::atomic<bool> stopping_{false};
  std::unique_ptr<asio::ssl::context> ssl_ctx_;
  // Declared last: destroyed first, so the sessions its handlers hold unregister above.
  asio::io_context ioc_;
  tcp::acceptor acceptor_;  // with accept_retry_ and refusals_logged_, used on the acceptor's strand
  asio::steady_timer accept_retry_;
  asio::executor_work_guard<asio::io_context::executor_type> work_;
};

namespace {

/// One connection. `Socket` is tcp::socket or asio::ssl::stream<tcp::socket>. Every
/// member runs on the connection's strand.
template <class Socket>
class Session : public SessionBase {
 public:
  Session(HttpServer::Impl* server, Socket socket, std::string address)
      : server_(server),
        socket_(std::move(socket)),
        timer_(socket_.get_executor()),
        address_(std::move(address)),
        buffer_(server->opts().max_header_bytes + server->opts().max_body_bytes + 64 * 1024) {}

  ~Session() override {
    if (stream_) Stream::Sink::Detach(*stream_);
    server_->Unregister(this, address_);
  }

  asio::any_io_executor executor() override { return socket_.get_executor(); }

  void Start() {
    if constexpr (std::is_same_v<Socket, tcp::socket>) {
      NextRequest();
    } else {
      phase_ = Phase::kReading;
      SetDeadline(server_->opts().request_timeout);
      socket_.async_handshake(asio::ssl::stream_base::server,
                              [self = Self()](beast::error_code ec) { self->OnHandshake(ec); });
    }
  }

  void Send(Response res) override {
    if (closed_) return;
    server_->Responded(res.status);
    const bool keep_alive = keep_alive_ && !res.stream;
    if (res.stream) {
      stream_ = res.stream;
      out_ = Serialize(res, false, false);
      phase_ = Phase::kStreaming;
      Write([](Session* s) { s->AttachStream(); });
      Discard();
      return;
    }
    out_ = Serialize(res, keep_alive, head_);
    phase_ = Phase::kWriting;
    Write([keep_alive](Session* s) {
      if (keep_alive) {
        s->NextRequest();
      } else {
        s->LingerClose();
      }
    });
  }

  void Close() override {
    if (closed_) return;
    closed_ = true;
    phase_ = Phase::kClosed;
    ++timer_gen_;
    timer_.cancel();
    beast::error_code ec;
    socket_.lowest_layer().shutdown(tcp::socket::shutdown_both, ec);
    socket_.lowest_layer().close(ec);
    if (stream_) Stream::Sink::Detach(*stream_);
  }

 private:
  enum class Phase { kIdle, kReading, kHandling, kWriting, kStreaming, kLinger, kClosed };

  std::shared_ptr<Session> Self() { return std::static_pointer_cast<Session>(shared_from_this()); }

  void OnHandshake(beast::error_code ec) {
    if (ec) return Close();
    NextRequest();
  }

  /// Waits for (or finds already buffered, when pipelined) the next request.
  void NextRequest() {
    if (closed_) return;
    req_ = Request{};
    req_.remote_address = address_;
    parser_.emplace(server_->opts(), &req_);
    request_started_ = false;
    head_checked_ = false;
    pre_ = Response{};
    continue_sent_ = false;
    head_ = false;
    phase_ = Phase::kIdle;
    SetDeadline(server_->opts().idle_timeout);
    Parse();
  }

  void Parse() {
    if (buffer_.size() > 0 && !request_started_) {
      request_started_ = true;
      phase_ = Phase::kReading;
      SetDeadline(server_->opts().request_timeout);
    }
    for (;;) {
      if (!head_checked_ && parser_->is_header_done()) {
        head_checked_ = true;
        if (server_->CheckHead(req_, &pre_)) {
          head_ = req_.method == "HEAD";
          // With a body still unread the connection cannot carry another request.
          keep_alive_ = parser_->is_done() && parser_->keep_alive();
          return Send(std::move(pre_));
        }
      }
      if (parser_->is_done()) return OnRequest();
      if (buffer_.size() == 0) break;
      beast::error_code ec;
      const size_t n = parser_->put(buffer_.data(), ec);
      buffer_.consume(n);
      if (ec == bhttp::error::need_more) break;
      if (ec) return OnParseError(ec);
      if (n == 0) break;
    }
    if (parser_->is_header_done() && parser_->expect_continue() && !continue_sent_) {
      continue_sent_ = true;
      out_ = "HTTP/1.1 100 Continue\r\n\r\n";
      asio::async_write(socket_, asio::buffer(out_), [self = Self()](beast::error_code ec, size_t) {
        if (ec) return self->Close();
        self->Read();
      });
      return;
    }
    Read();
  }

  void Read() {
    if (closed_) return;
    asio::mutable_buffer buf;
    try {
      buf = buffer_.prepare(8192);
    } catch (const std::length_error&) {
      return SendError(431, "request_header_fields_too_large", "request too large", false);
    }
    socket_.async_read_some(buf, [self = Self()](beast::error_code ec, size_t n) { self->OnRead(ec, n); });
  }

  void OnRead(beast::error_code ec, size_t n) {
    if (phase_ != Phase::kIdle && phase_ != Phase::kReading) return;  // timed out meanwhile
    if (ec) return Close();
    buffer_.commit(n);
    Parse();
  }

  void OnParseError(beast::error_code ec) {
    int status = parser_->limit_status();
    if (status == 0 && ec == bhttp::error::header_limit) status = 431;
    if (status == 0 && ec == bhttp::error::body_limit) status = 413;
    if (status == 431) {
      ++server_->header_limit_;
      return SendError(431, "request_header_fields_too_large",
                       "request headers over the limit (" + std::to_string(server_->opts().max_header_count) +
                           " headers, " + std::to_string(server_->opts().max_header_bytes) + " bytes)",
                       false);
    }
    if (status == 413) return SendError(413, "payload_too_large", "request body over the limit", false);
    if (status == 414) return SendError(414, "uri_too_long", "request target over the limit", false);
    SendError(400, "invalid_argument", "malformed HTTP request: " + ec.message(), false);
  }

  void SendError(int status, const std::string& code, const std::string& message, bool keep_alive) {
    keep_alive_ = keep_alive;
    Send(ErrorResponse(status, code, message));
  }

  void OnRequest() {
    phase_ = Phase::kHandling;
    ++timer_gen_;
    timer_.cancel();
    keep_alive_ = parser_->keep_alive();
    head_ = req_.method == "HEAD";
    server_->Dispatch(shared_from_this(), std::move(req_), std::move(pre_));
  }

  template <class Then>
  void Write(Then then) {
    SetDeadline(server_->opts().write_timeout);
    asio::async_write(socket_, asio::buffer(out_), [self = Self(), then](beast::error_code ec, size_t) {
      if (self->closed_) return;
      if (ec) return self->Close();
      ++self->timer_gen_;
      self->timer_.cancel();
      then(self.get());
    });
  }

  void AttachStream() {
    ++timer_gen_;
    timer_.cancel();
    writing_ = false;
    std::weak_ptr<SessionBase> weak = shared_from_this();
    asio::any_io_executor ex = executor();
    Stream::Sink::Attach(
        *stream_,
        [weak, ex] {
          asio::post(ex, [weak] {
            if (auto s = weak.lock()) static_cast<Session*>(s.get())->FlushStream();
          });
        },
        server_->opts().max_stream_buffer_bytes);
  }

  void FlushStream() {
    if (closed_ || writing_ || !stream_) return;
    bool ended = false, overflow = false;
    std::string data = Stream::Sink::Take(*stream_, &ended, &overflow);
    if (overflow) {
      ++server_->streams_dropped_;
      log::Warn("http_stream_dropped", {{"client", address_}, {"reason", "client reads slower than the stream"}});
      return Close();
    }
    out_.clear();
    if (!data.empty()) {
      std::ostringstream hex;
      hex << std::hex << data.size();
      out_ = hex.str() + "\r\n" + data + "\r\n";
    }
    if (ended) out_ += "0\r\n\r\n";
    if (out_.empty()) return;
    writing_ = true;
    Write([ended](Session* s) {
      s->writing_ = false;
      if (ended) return s->LingerClose();
      s->FlushStream();
    });
  }

  /// Reads and drops what the client sends: while streaming, so its close is seen at once;
  /// while lingering, so it reads the final response instead of a reset.
  void Discard() {
    if (closed_ || discarding_) return;
    if (scratch_.empty()) scratch_.resize(4096);
    discarding_ = true;
    socket_.async_read_some(asio::buffer(scratch_), [self = Self()](beast::error_code ec, size_t n) {
      self->discarding_ = false;
      if (self->phase_ != Phase::kStreaming && self->phase_ != Phase::kLinger) return;
      if (self->phase_ == Phase::kLinger) self->lingered_bytes_ += n;
      if (ec || self->lingered_bytes_ > kMaxLingerBytes) return self->Close();
      self->Discard();
    });
  }

  /// Ends the connection after a final response: stop sending, then drop what the client
  /// still sends for up to two seconds.
  void LingerClose() {
    if (closed_) return;
    phase_ = Phase::kLinger;
    beast::error_code ec;
    socket_.lowest_layer().shutdown(tcp::socket::shutdown_send, ec);
    SetDeadline(std::chrono::milliseconds(2000));
    lingered_bytes_ = 0;
    Discard();
  }

  void SetDeadline(std::chrono::milliseconds d) {
    const uint64_t gen = ++timer_gen_;
    timer_.expires_after(d);
    timer_.async_wait([self = Self(), gen](beast::error_code ec) {
      if (ec || gen != self->timer_gen_ || self->closed_) return;
      self->OnDeadline();
    });
  }

  void OnDeadline() {
    switch (phase_) {
      case Phase::kReading: {
        ++server_->timeouts_;
        phase_ = Phase::kWriting;
        beast::error_code ec;
        socket_.lowest_layer().cancel(ec);
        keep_alive_ = false;
        Send(ErrorResponse(
            408, "request_timeout",
            "request not received within " + std::to_string(server_->opts().request_timeout.count()) + " ms"));
        return;
      }
      case Phase::kHandling:
        return;
      default:
        return Close();
    }
  }

  static constexpr size_t kMaxLingerBytes = 16 << 20;

  HttpServer::Impl* server_;
  Socket socket_;
  asio::steady_timer timer_;
  uint64_t timer_gen_ = 0;
  std::string address_;
  beast::flat_buffer buffer_;
  std::optional<RequestParser> parser_;
  Request req_;
  Phase phase_ = Phase::kIdle;
  bool request_started_ = false;
  bool head_checked_ = false;
  Response pre_;  // what CheckHead's hook set, for the handler's response
  bool continue_sent_ = false;
  bool keep_alive_ = true;
  bool head_ = false;
  bool closed_ = false;
  bool writing_ = false;
  bool discarding_ = false;  // a Discard read is pending
  std::string out_;
  std::vector<char> scratch_;
  size_t lingered_bytes_ = 0;
  std::shared_ptr<Stream> stream_;
};

}  // namespace

StatusOr<int> HttpServer::Impl::Bind(const std::string& host, int port) {
  if (!opts_.tls_cert_file.empty() || !opts_.tls_key_file.empty()) {
    if (opts_.tls_cert_file.empty() || opts_.tls_key_file.empty()) {
      return InvalidArgumentError("http: TLS needs both a certificate and a key file");
    }
    auto ctx = std::make_unique<asio::ssl::context>(asio::ssl::context::tls_server);
    ctx->set_options(asio::ssl::context::default_workarounds | asio::ssl::context::no_sslv2 |
                     asio::ssl::context::no_sslv3 | asio::ssl::context::no_tlsv1 | asio::ssl::context::no_tlsv1_1);
    beast::error_code ec;
    ctx->use_certificate_chain_file(opts_.tls_cert_file, ec);
    if (ec) return InvalidArgumentError("http: TLS certificate " + opts_.tls_cert_file + ": " + ec.message());
    ctx->use_private_key_file(opts_.tls_key_file, asio::ssl::context::pem, ec);
    if (ec) return InvalidArgumentError("http: TLS key " + opts_.tls_key_file + ": " + ec.message());
    ssl_ctx_ = std::move(ctx);
  }
  if (!opts_.static_dir.empty()) {
    std::error_code fec;
    static_root_ = std::filesystem::canonical(opts_.static_dir, fec);
    if (fec) {
      log::Warn("web_client_missing", {{"dir", opts_.static_dir}});
      static_root_.clear();
    }
  }
  beast::error_code ec;
  auto address = asio::ip::make_address(host == "localhost" ? "127.0.0.1" : host, ec);
  if (ec) {
    tcp::resolver resolver(ioc_);
    auto results = resolver.resolve(host, std::to_string(port), ec);
    if (ec || results.empty()) return UnavailableError("http: cannot resolve " + host + ": " + ec.message());
    address = results.begin()->endpoint().address();
  }
  const tcp::endpoint endpoint(address, static_cast<unsigned short>(port));
  const std::string where = host + ":" + std::to_string(port);
  acceptor_.open(endpoint.protocol(), ec);
  if (ec) return UnavailableError("http: cannot open a socket for " + where + ": " + ec.message());
  acceptor_.set_option(asio::socket_base::reuse_address(true), ec);
  acceptor_.bind(endpoint, ec);
  if (ec) return UnavailableError("http: cannot bind " + where + " (in use?): " + ec.message());
  acceptor_.listen(opts_.listen_backlog, ec);
  if (ec) return UnavailableError("http: cannot listen on " + where + ": " + ec.message());
  return static_cast<int>(acceptor_.local_endpoint().port());
}

void HttpServer::Impl::Serve() {
  if (stopping_) return;
  asio::post(acceptor_.get_executor(), [this] { Accept(); });
  std::vector<std::thread> extra;
  for (int i = 1; i < opts_.io_threads; ++i) extra.emplace_back([this] { ioc_.run(); });
  ioc_.run();
  for (auto& t : extra) t.join();
}

void HttpServer::Impl::Stop() {
  if (stopping_.exchange(true)) return;
  asio::post(acceptor_.get_executor(), [this] {
    beast::error_code ec;
    acceptor_.close(ec);
    accept_retry_.cancel();
    std::vector<std::shared_ptr<SessionBase>> open;
    {
      std::lock_guard<std::mutex> lock(conn_mu_);
      for (auto& [ptr, weak] : sessions_) {
        if (auto s = weak.lock()) open.push_back(std::move(s));
      }
    }
    for (auto& s : open) asio::post(s->executor(), [s] { s->Close(); });
    work_.reset();
  });
}

void HttpServer::Impl::Accept() {
  acceptor_.async_accept(asio::make_strand(ioc_),
                         [this](beast::error_code ec, tcp::socket socket) { OnAccept(ec, std::move(socket)); });
}

void HttpServer::Impl::OnAccept(beast::error_code ec, tcp::socket socket) {
  if (stopping_ || ec == asio::error::operation_aborted) return;
  if (ec) {
    // Out of descriptors and the like: wait a little instead of spinning on the error.
    log::Warn("http_accept_failed", {{"error", ec.message()}});
    accept_retry_.expires_after(std::chrono::milliseconds(50));
    accept_retry_.async_wait([this](beast::error_code wait_ec) {
      if (!wait_ec && !stopping_) Accept();
    });
    return;
  }
  beast::error_code addr_ec;
  const auto remote = socket.remote_endpoint(addr_ec);
  const std::string address = addr_ec ? std::string("unknown") : remote.address().to_string();
  std::string refused;
  {
    std::lock_guard<std::mutex> lock(conn_mu_);
    int& mine = per_address_[address];
    if (open_ >= opts_.max_connections) {
      refused = "total";
    } else if (mine >= opts_.max_connections_per_address) {
      refused = "per_address";
    } else {
      ++mine;
      ++open_;
    }
    if (mine == 0) per_address_.erase(address);
  }
  if (!refused.empty()) {
    (refused == "total" ? refused_total_ : refused_address_)++;
    // One line for the first refusal and every 1000th: a flood must not become a log flood.
    if (refusals_logged_++ % 1000 == 0) {
      log::Warn("http_connection_refused",
                {{"client", address}, {"limit", refused}, {"refused_so_far", refusals_logged_}});
    }
    beast::error_code close_ec;
    socket.close(close_ec);
    return Accept();
  }
  ++accepted_;
  beast::error_code opt_ec;
  socket.set_option(tcp::no_delay(true), opt_ec);
  std::shared_ptr<SessionBase> session;
  if (ssl_ctx_) {
    auto s = std::make_shared<Session<asio::ssl::stream<tcp::socket>>>(
        this, asio::ssl::stream<tcp::socket>(std::move(socket), *ssl_ctx_), address);
    session = s;
    {
      std::lock_guard<std::mutex> lock(conn_mu_);
      sessions_[s.get()] = s;
    }
    asio::post(s->executor(), [s] { s->Start(); });
  } else {
    auto s = std::make_shared<Session<tcp::socket>>(this, std::move(socket), address);
    {
      std::lock_guard<std::mutex> lock(conn_mu_);
      sessions_[s.get()] = s;
    }
    asio::post(s->executor(), [s] { s->Start(); });
  }
  Accept();
}

bool HttpServer::Impl::ServeStatic(const Request& req, Response* res) {
  if (static_root_.empty() || (req.method != "GET" && req.method != "HEAD")) return false;
  std::string rel = req.path;
  if (rel.find('\0') != std::string::npos || rel.find('\\') != std::string::npos) return false;
  // No segment may climb out of the folder.
  for (size_t pos = 0; pos < rel.size();) {
    size_t next = rel.find('/', pos);
    if (next == std::string::npos) next = rel.size();
    if (rel.compare(pos, next - pos, "..") == 0) return false;
    pos = next + 1;
  }
  std::filesystem::path file = static_root_ / std::filesystem::path(rel.substr(1));
  std::error_code ec;
  if (std::filesystem::is_directory(file, ec)) file /= "index.html";
  const std::filesystem::path real = std::filesystem::canonical(file, ec);
  if (ec || !std::filesystem::is_regular_file(real, ec)) return false;
  const std::string root = static_root_.string() + "/";
  if (real.string().rfind(root, 0) != 0) return false;
  std::ifstream in(real, std::ios::binary);
  if (!in) return false;
  std::ostringstream data;
  data << in.rdbuf();
  res->status = 200;
  res->SetContent(data.str(), ContentTypeFor(real));
  return true;
}

bool HttpServer::Impl::CheckHead(Request& req, Response* res) {
  // Origin-form targets ("/path?query"); an absolute-form one keeps only its path.
  std::string_view target = req.target;
  if (target.rfind("http://", 0) == 0 || target.rfind("https://", 0) == 0) {
    const size_t slash = target.find('/', target.find("//") + 2);
    target = slash == std::string_view::npos ? std::string_view("/") : target.substr(slash);
  }
  const size_t q = target.find('?');
  req.path = Decode(target.substr(0, q), false);
  if (q != std::string_view::npos) ParseQuery(target.substr(q + 1), &req.params);
  if (req.path.empty() || req.path[0] != '/' || req.path.find('\0') != std::string::npos) {
    *res = ErrorResponse(400, "invalid_argument", "bad request target");
    return true;
  }

  if (limiter_.enabled() && std::find(opts_.rate_limit_exempt.begin(), opts_.rate_limit_exempt.end(), req.path) ==
                                opts_.rate_limit_exempt.end()) {
    double retry_s = 0;
    if (!limiter_.Take(req.remote_address, &retry_s)) {
      ++rate_limited_;
      *res = ErrorResponse(429, "rate_limited",
                           "too many requests from " + req.remote_address + " (limit " +
                               std::to_string(static_cast<int>(opts_.rate_limit_per_s)) + "/s)");
      res->headers.Set("Retry-After", std::to_string(std::max(1, static_cast<int>(std::ceil(retry_s)))));
      return true;
    }
  }
  if (!pre_routing_) return false;
  try {
    return pre_routing_(req, *res);
  } catch (const std::exception& e) {
    log::Error("http_hook_failed", {{"error", e.what()}});
    *res = ErrorResponse(500, "internal", "request check failed");
    return true;
  }
}

void HttpServer::Impl::Dispatch(const std::shared_ptr<SessionBase>& session, Request req, Response pre) {
  auto res = std::make_shared<Response>(std::move(pre));
  const std::string method = req.method == "HEAD" ? "GET" : req.method;
  std::vector<std::string> allowed;
  const Router::Route* route = router_.Find(method, req.path, &req.matches, &allowed);
  if (!route) {
    if (!allowed.empty()) {
      if (std::find(allowed.begin(), allowed.end(), "GET") != allowed.end()) allowed.push_back("HEAD");
      allowed.push_back("OPTIONS");
      std::string allow;
      for (const auto& m : allowed) allow += (allow.empty() ? "" : ", ") + m;
      Response out = *res;
      if (req.method == "OPTIONS") {
        out.status = 204;
      } else {
        const Response err = ErrorResponse(405, "method_not_allowed", req.method + " is not allowed on " + req.path);
        out.status = err.status;
        out.SetContent(err.body, err.content_type);
      }
      out.headers.Set("Allow", allow);
      return session->Send(std::move(out));
    }
    if (ServeStatic(req, res.get())) return session->Send(std::move(*res));
    Response out = *res;
    const Response err = ErrorResponse(404, "not_found", "no such resource");
    out.status = err.status;
    out.SetContent(err.body, err.content_type);
    return session->Send(std::move(out));
  }

  auto shared_req = std::make_shared<Request>(std::move(req));
  auto run = [route, shared_req, res]() {
    try {
      route->handler(*shared_req, *res);
    } catch (const std::exception& e) {
      log::Error("http_handler_failed", {{"path", shared_req->path}, {"error", e.what()}});
      *res = ErrorResponse(500, "internal", "handler failed");
    }
  };
  if (route->lane == Lane::kInline) {
    run();
    return session->Send(std::move(*res));
  }
  WorkerPool& pool = route->lane == Lane::kControl ? control_pool_ : pool_;
  const bool queued = pool.TrySubmit([session, run, res]() {
    run();
    asio::post(session->executor(), [session, res] { session->Send(std::move(*res)); });
  });
  if (!queued) {
    ++overloaded_;
    Response out = ErrorResponse(503, "unavailable", "server busy: every worker is taken and the queue is full");
    out.headers.Set("Retry-After", "1");
    session->Send(std::move(out));
  }
}

HttpServer::HttpServer(Router router, HttpServerOptions options, PreRoutingHook pre_routing, ResponseHook on_response)
    : impl_(std::make_unique<Impl>(std::move(router), std::move(options), std::move(pre_routing),
                                   std::move(on_response))) {}

HttpServer::~HttpServer() = default;

StatusOr<int> HttpServer::Bind(const std::string& host, int port) { return impl_->Bind(host, port); }
void HttpServer::Serve() { impl_->Serve(); }
void HttpServer::Stop() { impl_->Stop(); }
bool HttpServer::tls() const { return impl_->tls(); }

HttpServerStats HttpServer::stats() const {
  HttpServerStats s;
  s.connections_accepted = impl_->accepted_;
  s.connections_refused_total = impl_->refused_total_;
  s.connections_refused_address = impl_->refused_address_;
  s.rate_limited = impl_->rate_limited_;
  s.overloaded = impl_->overloaded_;
  s.request_timeouts = impl_->timeouts_;
  s.header_limit = impl_->header_limit_;
  s.streams_dropped = impl_->streams_dropped_;
  s.open_connections = impl_->open_connections();
  return s;
}

}  // namespace behact::gateway::http
