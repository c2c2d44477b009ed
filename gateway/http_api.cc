#include "gateway/http_api.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <list>
#include <mutex>
#include <thread>

#include "gateway/command_request.h"
#include "gateway/http_server.h"
#include "gateway/knowledge_request.h"
#include "services/common/config.h"
#include "services/common/log.h"

namespace behact::gateway {
namespace {

using http::Lane;
using http::Request;
using http::Response;

void SendJson(Response& res, int http_status, const nlohmann::json& body) {
  res.status = http_status;
  res.SetContent(DumpJson(body), "application/json");
}

void SendError(Response& res, int http_status, const std::string& code, const std::string& message) {
  SendJson(res, http_status, {{"error", {{"code", code}, {"message", message}}}});
}

/// Maps a Status to its HTTP answer (the JSON error shape, Retry-After for 503).
void SendStatus(Response& res, const Status& s) {
  int http = 500;
  std::string code(StatusCodeName(s.code()));
  switch (s.code()) {
    case StatusCode::kInvalidArgument:
      http = 400;
      break;
    case StatusCode::kNotFound:
      http = 404;
      break;
    case StatusCode::kFailedPrecondition:
      http = 409;
      break;
    case StatusCode::kResourceExhausted:
      http = 503;
      res.headers.Set("Retry-After", "5");
      break;
    case StatusCode::kUnavailable:
      http = 503;
      res.headers.Set("Retry-After", "1");
      break;
    case StatusCode::kDeadlineExceeded:
      http = 504;
      break;
    case StatusCode::kUnauthenticated:
      http = 401;
      break;
    case StatusCode::kPermissionDenied:
      http = 403;
      break;
    default:
      http = 502;  // a backend service answered with an error
  }
  SendError(res, http, code, s.message());
}

/// The body as a JSON object; on failure the 400 answer is already written.
bool ParseObject(const Request& req, Response& res, nlohmann::json* out) {
  StatusOr<nlohmann::json> parsed = ParseJsonObjectBody(req.body);
  if (!parsed.ok()) {
    SendError(res, 400, "invalid_argument", parsed.status().message());
    return false;
  }
  *out = std::move(*parsed);
  return true;
}

bool GetText(const nlohmann::json& body, Response& res, std::string* text) {
  StatusOr<std::string> field = GetTextField(body);
  if (!field.ok()) {
    SendError(res, 400, "invalid_argument", field.status().message());
    return false;
  }
  *text = std::move(*field);
  return true;
}

/// A knowledge-base refusal: 400 with the offending field beside the code and message.
void SendFieldError(Response& res, const std::string& code, const KnowledgeError& e) {
  nlohmann::json err = {{"code", code}, {"message", e.message}};
  if (!e.field.empty()) err["field"] = e.field;
  SendJson(res, 400, {{"error", err}});
}

/// The brain's answer to a knowledge-base change: a taken behavior name is the caller's
/// mistake in `name_field` (400 already_exists, as the contract has it, not 409), other
/// refusals and failures as SendStatus maps them.
void SendKnowledgeStatus(Response& res, const Status& s, const std::string& name_field) {
  if (s.code() == StatusCode::kAlreadyExists) {
    SendFieldError(res, "already_exists", {name_field, "'" + name_field + "': " + s.message()});
    return;
  }
  SendStatus(res, s);
}

/// The head of `req` as the RequestPolicy reads it.
RequestHead HeadOf(const Request& req) {
  RequestHead head;
  head.method = req.method;
  head.path = req.path;
  const auto header = [&req](const char* name) -> std::optional<std::string> {
    if (!req.headers.Has(name)) return std::nullopt;
    return req.headers.Get(name);
  };
  head.host = header("Host");
  head.origin = header("Origin");
  head.authorization = header("Authorization");
  head.content_type = header("Content-Type");
  head.content_length = header("Content-Length");
  head.transfer_encoding = header("Transfer-Encoding");
  return head;
}

}  // namespace

RequestPolicyOptions PolicyOptionsFor(const HttpOptions& options, const std::string& listen_host, int port) {
  RequestPolicyOptions p;
  p.token = options.token;
  p.cors_origins = options.cors_origins;
  p.allowed_hosts = options.allowed_hosts.empty() ? LoopbackHostNames() : options.allowed_hosts;
  // A gateway bound to one address also answers to that address (http://10.0.0.5:8080/).
  if (listen_host != "0.0.0.0" && listen_host != "::" && listen_host != "[::]" && !listen_host.empty()) {
    const bool v6 = listen_host.find(':') != std::string::npos && listen_host.front() != '[';
    p.allowed_hosts.push_back(v6 ? "[" + listen_host + "]" : listen_host);
  }
  p.port = port;
  p.tls = options.tls;
  return p;
}

namespace {

using Clock = std::chrono::steady_clock;
constexpr auto kKeepaliveEvery = std::chrono::milliseconds(1000);

std::string JobEvent(const JobRecord& job) {
  return "id: " + std::to_string(job.version) + "\nevent: job\ndata: " + DumpJson(JobToJson(job)) + "\n\n";
}

std::string EndEvent(JobStatus status) {
  return "event: end\ndata: {\"status\":\"" + std::string(JobStatusName(status)) + "\"}\n\n";
}

/// The server's refusals as Prometheus counters (appended to /metrics).
void RenderServerStats(const http::HttpServerStats& s, std::string* out) {
  *out += "# HELP behact_http_connections_refused_total Connections closed at accept, by the limit they met.\n";
  *out += "# TYPE behact_http_connections_refused_total counter\n";
  *out +=
      "behact_http_connections_refused_total{limit=\"total\"} " + std::to_string(s.connections_refused_total) + "\n";
  *out += "behact_http_connections_refused_total{limit=\"per_address\"} " +
          std::to_string(s.connections_refused_address) + "\n";
  *out += "# HELP behact_http_refused_requests_total Requests refused by a server limit, by reason.\n";
  *out += "# TYPE behact_http_refused_requests_total counter\n";
  *out += "behact_http_refused_requests_total{reason=\"rate_limited\"} " + std::to_string(s.rate_limited) + "\n";
  *out += "behact_http_refused_requests_total{reason=\"overloaded\"} " + std::to_string(s.overloaded) + "\n";
  *out += "behact_http_refused_requests_total{reason=\"request_timeout\"} " + std::to_string(s.request_timeouts) + "\n";
  *out += "behact_http_refused_requests_total{reason=\"header_limit\"} " + std::to_string(s.header_limit) + "\n";
  *out +=
      "behact_http_refused_requests_total{reason=\"slow_stream_reader\"} " + std::to_string(s.streams_dropped) + "\n";
  *out += "# HELP behact_http_open_connections Client connections open now.\n";
  *out += "# TYPE behact_http_open_connections gauge\n";
  *out += "behact_http_open_connections " + std::to_string(s.open_connections) + "\n";
}

}  // namespace

namespace {

/// A cell of the registry as GET /v1/cells shows it: "busy" while a job holds its lease, else
/// "offline" when the last probe of its arm failed, else "idle".
nlohmann::json CellToJson(const CellRecord& c) {
  const char* state = c.busy ? "busy" : (c.arm_ok ? "idle" : "offline");
  nlohmann::json j = {{"name", c.name},
                      {"state", state},
                      {"bridge", c.bridge},
                      {"sim", c.sim.empty() ? nlohmann::json() : nlohmann::json(c.sim)},
                      {"job", c.busy ? nlohmann::json(c.job_id) : nlohmann::json()},
                      {"gateway", c.busy ? nlohmann::json(c.gateway) : nlohmann::json()},
                      {"probed_ms", c.probed_ms}};
  if (!c.arm_ok) j["error"] = c.arm_error;
  return j;
}

}  // namespace

/// Every open /v1/commands/{id}/events stream, followed by one thread: it waits for any job
/// change (Orchestrator::WaitForAnyUpdate) or the next keepalive, then writes each stream's
/// new snapshot, keepalive or end. A stream costs a list entry, not a thread.
class HttpApi::EventPump {
 public:
  explicit EventPump(Orchestrator* orch) : orch_(orch), thread_([this] { Loop(); }) {}
  ~EventPump() { Stop(); }

  /// A stream of `job`'s events, starting with its current snapshot.
  std::shared_ptr<http::Stream> Follow(const JobRecord& job) {
    auto stream = std::make_shared<http::Stream>();
    std::string first = JobEvent(job);
    if (IsTerminal(job.status)) {
      stream->Write(first + EndEvent(job.status));
      stream->End();
      return stream;
    }
    stream->Write(std::move(first));
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stop_) {
        stream->End();
        return stream;
      }
      subs_.push_back(Sub{job.id, stream, job.version, Clock::now() + kKeepaliveEvery});
    }
    cv_.notify_all();
    return stream;
  }

  /// Ends every stream and joins the thread.
  void Stop() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stop_) return;
      stop_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }

 private:
  struct Sub {
    std::string id;
    std::shared_ptr<http::Stream> stream;
    int64_t last_version;
    Clock::time_point next_keepalive;
  };

  void Loop() {
    int64_t seq = 0;
    std::unique_lock<std::mutex> lock(mu_);
    while (!stop_) {
      if (subs_.empty()) {
        cv_.wait(lock, [&] { return stop_ || !subs_.empty(); });
        continue;
      }
      Clock::time_point next = subs_.front().next_keepalive;
      for (const Sub& sub : subs_) next = std::min(next, sub.next_keepalive);
      lock.unlock();
      const auto wait = std::clamp(std::chrono::duration_cast<std::chrono::milliseconds>(next - Clock::now()),
                                   std::chrono::milliseconds(0), kKeepaliveEvery);
      const int64_t now_seq = orch_->WaitForAnyUpdate(seq, wait);
      const bool changed = now_seq != seq;
      seq = now_seq;
      const bool stopping = orch_->stopping();
      lock.lock();
      const Clock::time_point now = Clock::now();
      for (auto it = subs_.begin(); it != subs_.end();) {
        it = Step(*it, changed || stopping, stopping, now) ? std::next(it) : subs_.erase(it);
      }
      // The orchestrator stopping ends every stream; wait for new ones rather than spin.
      if (stopping) cv_.wait_for(lock, std::chrono::milliseconds(100));
    }
    for (Sub& sub : subs_) sub.stream->End();
    subs_.clear();
  }

  /// Writes what `sub` is owed; false when it is finished.
  bool Step(Sub& sub, bool look, bool stopping, Clock::time_point now) {
    if (sub.stream->closed()) return false;
    std::string chunk;
    bool end = stopping;
    if (look) {
      auto snap = orch_->Get(sub.id);
      if (!snap.ok()) {
        sub.stream->End();
        return false;
      }
      if (snap->version != sub.last_version) {
        sub.last_version = snap->version;
        chunk = JobEvent(*snap);
        sub.next_keepalive = now + kKeepaliveEvery;
      }
      if (IsTerminal(snap->status)) {
        chunk += EndEvent(snap->status);
        end = true;
      }
    }
    if (chunk.empty() && (now >= sub.next_keepalive || stopping)) {
      chunk = ": keepalive\n\n";
      sub.next_keepalive = now + kKeepaliveEvery;
    }
    if (!chunk.empty() && !sub.stream->Write(std::move(chunk))) return false;
    if (end) {
      sub.stream->End();
      return false;
    }
    return true;
  }

  Orchestrator* orch_;
  std::mutex mu_;  // guards subs_, stop_
  std::condition_variable cv_;
  std::list<Sub> subs_;
  bool stop_ = false;
  std::thread thread_;
};

HttpApi::HttpApi(Orchestrator* orchestrator, Metrics* metrics, HttpOptions options)
    : orch_(orchestrator), metrics_(metrics), options_(std::move(options)) {
  if (!options_.tls_cert_file.empty()) options_.tls = true;
  pump_ = std::make_unique<EventPump>(orch_);
  http::HttpServerOptions server = options_.server;
  server.worker_threads = options_.threads;
  server.max_body_bytes = options_.max_body_bytes;
  server.tls_cert_file = options_.tls_cert_file;
  server.tls_key_file = options_.tls_key_file;
  server.static_dir = options_.web_dir;
  auto pre_routing = [this](const Request& req, Response& res) {
    if (!policy_) {  // Bind builds the policy; never serve without it
      SendError(res, 503, "unavailable", "the gateway is not bound yet");
      return true;
    }
    const PolicyDecision d = policy_->Check(HeadOf(req));
    for (const auto& [name, value] : d.headers) res.headers.Set(name, value);
    switch (d.kind) {
      case PolicyDecision::Kind::kPass:
        return false;
      case PolicyDecision::Kind::kPreflight:
        res.status = d.http_status;
        return true;
      case PolicyDecision::Kind::kRefuse:
        SendError(res, d.http_status, d.code, d.message);
        return true;
    }
    return false;
  };
  server_ = std::make_unique<http::HttpServer>(Routes(), std::move(server), std::move(pre_routing),
                                               [this](int status) { metrics_->CountHttp(status); });
}

HttpApi::~HttpApi() { Stop(); }

StatusOr<int> HttpApi::Bind(const std::string& host, int port) {
  StatusOr<int> bound = server_->Bind(host, port);
  if (!bound.ok()) return bound.status();
  policy_ = std::make_unique<RequestPolicy>(PolicyOptionsFor(options_, host, *bound));
  return *bound;
}

void HttpApi::Serve() { server_->Serve(); }

void HttpApi::Stop() {
  if (pump_) pump_->Stop();
  if (server_) server_->Stop();
}

http::Router HttpApi::Routes() {
  http::Router svr;

  // Never blocks: answered on the I/O thread, so it stays fast while every worker is busy.
  svr.Get(
      "/healthz",
      [](const Request&, Response& res) {
        SendJson(res, 200, {{"status", "ok"}});
      },
      Lane::kInline);
  svr.Get(
      "/readyz",
      [this](const Request&, Response& res) {
        auto health = orch_->ServiceHealth();
        bool ready = !orch_->stopping();
        nlohmann::json services = nlohmann::json::object();
        for (const auto& [name, ok] : health) services[name] = ok ? "serving" : "not_serving";
        for (const std::string& name : orch_->RequiredServices()) {
          auto it = health.find(name);
          if (it == health.end() || !it->second) ready = false;
        }
        if (!ready) res.headers.Set("Retry-After", "1");
        SendJson(res, ready ? 200 : 503, {{"ready", ready}, {"services", services}});
      },
      Lane::kControl);
  svr.Get(
      "/metrics",
      [this](const Request&, Response& res) {
        std::string text = metrics_->Render(orch_->queued(), orch_->running());
        StatusOr<std::vector<BridgeDrop>> drops = orch_->BridgeSampleDrops();
        Metrics::RenderBridgeDrops(drops.ok() ? *drops : std::vector<BridgeDrop>{}, &text);
        RenderServerStats(server_->stats(), &text);
        res.SetContent(text, "text/plain; version=0.0.4; charset=utf-8");
      },
      Lane::kControl);

  svr.Post("/v1/commands", [this](const Request& req, Response& res) {
    StatusOr<CommandRequest> request = ParseCommandRequest(req.body);
    if (!request.ok()) {
      SendError(res, 400, "invalid_argument", request.status().message());
      return;
    }
    auto id = orch_->Submit(request->text, request->dry_run, request->action_source, request->conditioning,
                            request->steps, request->cell, request->supervised);
    if (!id.ok()) {
      SendStatus(res, id.status());
      return;
    }
    res.headers.Set("Location", "/v1/commands/" + *id);
    SendJson(res, 202, {{"id", *id}, {"status", JobStatusName(JobStatus::kQueued)}});
  });
  svr.Get("/v1/commands", [this](const Request& req, Response& res) {
    int limit = 20;
    if (req.HasParam("limit")) {
      try {
        limit = std::stoi(req.Param("limit"));
      } catch (const std::exception&) {
        limit = -1;
      }
      if (limit < 1 || limit > 500) {
        SendError(res, 400, "invalid_argument", "'limit' must be an integer in [1, 500]");
        return;
      }
    }
    auto jobs = orch_->List(limit);
    if (!jobs.ok()) {
      SendStatus(res, jobs.status());
      return;
    }
    nlohmann::json out = nlohmann::json::array();
    for (const JobRecord& j : *jobs) out.push_back(JobToJson(j));
    SendJson(res, 200, {{"commands", out}});
  });
  svr.Get(R"(/v1/commands/([^/]+))", [this](const Request& req, Response& res) {
    auto job = orch_->Get(req.matches[1]);
    if (!job.ok()) {
      SendStatus(res, job.status());
      return;
    }
    SendJson(res, 200, JobToJson(*job));
  });
  svr.Post(R"(/v1/commands/([^/]+)/cancel)",
           [this](const Request& req, Response& res) {
             const std::string id = req.matches[1];
             Status s = orch_->Cancel(id);
             if (!s.ok()) {
               SendStatus(res, s);
               return;
             }
             auto job = orch_->Get(id);
             SendJson(res, 202, job.ok() ? JobToJson(*job) : nlohmann::json{{"id", id}});
           },
           Lane::kControl);
  svr.Post(R"(/v1/commands/([^/]+)/interrupt)",
           [this](const Request& req, Response& res) {
             const std::string id = req.matches[1];
             if (Status s = orch_->Interrupt(id); !s.ok()) {
               SendStatus(res, s);
               return;
             }
             auto job = orch_->Get(id);
             SendJson(res, 202, job.ok() ? JobToJson(*job) : nlohmann::json{{"id", id}});
           },
           Lane::kControl);
  svr.Post(R"(/v1/commands/([^/]+)/steps/([0-9]{1,6})/decision)", [this](const Request& req, Response& res) {
    const std::string id = req.matches[1];
    auto outcome = orch_->Decide(id, std::stoi(req.matches[2]), req.body);
    if (!outcome.ok()) {
      SendStatus(res, outcome.status());
      return;
    }
    if (outcome->verdict == "refused") {
      SendError(res, 422, "decision_refused", outcome->reason);
      return;
    }
    auto job = orch_->Get(id);
    nlohmann::json out = {{"decision", {{"id", outcome->decision_id}, {"verdict", outcome->verdict}}}};
    if (job.ok()) out["command"] = JobToJson(*job);
    SendJson(res, outcome->verdict == "accepted" ? 200 : 202, out);
  });
  svr.Get(R"(/v1/commands/([^/]+)/steps/([0-9]{1,6})/observation\.png)", [this](const Request& req, Response& res) {
    auto png = orch_->PendingObservationPng(req.matches[1], std::stoi(req.matches[2]));
    if (!png.ok()) {
      SendStatus(res, png.status());
      return;
    }
    res.headers.Set("Cache-Control", "no-store");
    res.SetContent(*png, "image/png");
  });
  svr.Get(R"(/v1/commands/([^/]+)/events)", [this](const Request& req, Response& res) {
    const std::string id = req.matches[1];
    auto job = orch_->Get(id);
    if (!job.ok()) {
      SendStatus(res, job.status());
      return;
    }
    res.headers.Set("Cache-Control", "no-cache");
    res.headers.Set("X-Accel-Buffering", "no");
    res.content_type = "text/event-stream";
    res.stream = pump_->Follow(*job);
  });
  svr.Post("/v1/plan", [this](const Request& req, Response& res) {
    nlohmann::json body;
    std::string text;
    if (!ParseObject(req, res, &body) || !GetText(body, res, &text)) return;
    auto plan = orch_->Plan(text);
    if (!plan.ok()) {
      SendStatus(res, plan.status());
      return;
    }
    if (!plan->feasible) {
      const ErrorInfo e = ErrorInfo::Infeasible(plan->infeasible_reason);
      nlohmann::json err = {{"code", e.code}, {"message", e.message}};
      err.update(PlanDetailJson(*plan));  // the "did you mean" candidates
      SendJson(res, 422, {{"error", err}});
      return;
    }
    nlohmann::json out = {{"behaviors", plan->behaviors},
                          {"planner", plan->planner},
                          {"context", plan->context},
                          {"latency_ms", plan->latency_ms}};
    out.update(PlanDetailJson(*plan));
    SendJson(res, 200, out);
  });
  svr.Get("/v1/behaviors", [this](const Request&, Response& res) {
    auto list = orch_->ListBehaviors();
    if (!list.ok()) {
      SendStatus(res, list.status());
      return;
    }
    SendJson(res, 200, {{"behaviors", *list}});
  });
  // The knowledge base: the brain's documents (behaviors, objects, scene, examples), taught at
  // run time; the brain persists them and plans with them at once.
  const auto add_document = [this](Response& res, const KnowledgeDocument& d, const std::string& name_field) {
    auto id = orch_->AddDocument(d);
    if (!id.ok()) {
      SendKnowledgeStatus(res, id.status(), name_field);
      return;
    }
    res.headers.Set("Location", "/v1/knowledge/" + *id);
    nlohmann::json out = {{"id", *id}, {"kind", d.kind}};
    if (d.kind == "behavior") out["name"] = d.command;
    SendJson(res, 201, out);
  };
  svr.Post("/v1/behaviors", [add_document](const Request& req, Response& res) {
    KnowledgeParse<KnowledgeDocument> parsed = ParseBehaviorRequest(req.body);
    if (!parsed.ok()) {
      SendFieldError(res, "invalid_argument", parsed.error);
      return;
    }
    add_document(res, *parsed.value, "name");
  });
  svr.Post("/v1/knowledge", [add_document](const Request& req, Response& res) {
    KnowledgeParse<KnowledgeDocument> parsed = ParseKnowledgeDocument(req.body);
    if (!parsed.ok()) {
      SendFieldError(res, "invalid_argument", parsed.error);
      return;
    }
    add_document(res, *parsed.value, "command");
  });
  svr.Get("/v1/knowledge", [this](const Request& req, Response& res) {
    const std::string kind = req.HasParam("kind") ? req.Param("kind") : std::string();
    if (auto e = CheckKnowledgeKind(kind)) {
      SendFieldError(res, "invalid_argument", *e);
      return;
    }
    auto docs = orch_->ListDocuments(kind);
    if (!docs.ok()) {
      SendStatus(res, docs.status());
      return;
    }
    nlohmann::json out = nlohmann::json::array();
    for (const KnowledgeDocument& d : *docs) out.push_back(KnowledgeDocumentToJson(d));
    SendJson(res, 200, {{"documents", out}});
  });
  // Ids have slashes ("behavior/41/get_pink_block"), sent as they are or percent-encoded.
  svr.Get(R"(/v1/knowledge/(.+))", [this](const Request& req, Response& res) {
    const std::string id = req.matches[1];
    auto docs = orch_->ListDocuments("");
    if (!docs.ok()) {
      SendStatus(res, docs.status());
      return;
    }
    for (const KnowledgeDocument& d : *docs) {
      if (d.id == id) {
        SendJson(res, 200, KnowledgeDocumentToJson(d));
        return;
      }
    }
    SendError(res, 404, "not_found", "no document '" + id + "' in the knowledge base");
  });
  svr.Delete(R"(/v1/knowledge/(.+))", [this](const Request& req, Response& res) {
    if (Status s = orch_->RemoveDocument(req.matches[1]); !s.ok()) {
      SendStatus(res, s);
      return;
    }
    res.status = 204;
  });
  svr.Get("/v1/cells", [this](const Request&, Response& res) {
    auto cells = orch_->ListCells();
    if (!cells.ok()) {
      SendStatus(res, cells.status());
      return;
    }
    nlohmann::json out = nlohmann::json::array();
    for (const CellRecord& c : *cells) out.push_back(CellToJson(c));
    SendJson(res, 200, {{"cells", out}, {"gateway", orch_->gateway_id()}});
  });
  svr.Get("/v1/camera/latest.png", [this](const Request& req, Response& res) {
    auto img = orch_->LatestCamera(req.HasParam("cell") ? req.Param("cell") : std::string());
    if (!img.ok()) {
      SendStatus(res, img.status());
      return;
    }
    res.headers.Set("Cache-Control", "no-store");
    res.headers.Set("X-Camera-Name", img->camera_name);
    res.headers.Set("X-Camera-Stamp-Ns", std::to_string(img->stamp_ns));
    res.SetContent(img->png, "image/png");
  });
  return svr;
}

}  // namespace behact::gateway
