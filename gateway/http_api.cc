#include "gateway/http_api.h"

#include <httplib.h>

#include <chrono>

#include "gateway/command_request.h"
#include "services/common/log.h"

namespace behact::gateway {
namespace {

using httplib::Request;
using httplib::Response;

void SendJson(Response& res, int http_status, const nlohmann::json& body) {
  res.status = http_status;
  res.set_content(body.dump(), "application/json");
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
      res.set_header("Retry-After", "5");
      break;
    case StatusCode::kUnavailable:
      http = 503;
      res.set_header("Retry-After", "1");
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

bool ConstantTimeEquals(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

const char* ReasonFor(int status) {
  switch (status) {
    case 400:
      return "bad request";
    case 401:
      return "missing or wrong bearer token";
    case 404:
      return "no such resource";
    case 405:
      return "method not allowed";
    case 413:
      return "request body too large";
    case 414:
      return "request URI too long";
    default:
      return "request failed";
  }
}

std::string CodeFor(int status) {
  switch (status) {
    case 400:
      return "invalid_argument";
    case 401:
      return "unauthenticated";
    case 404:
      return "not_found";
    case 413:
      return "payload_too_large";
    default:
      return "http_" + std::to_string(status);
  }
}

}  // namespace

HttpApi::HttpApi(Orchestrator* orchestrator, Metrics* metrics, HttpOptions options)
    : orch_(orchestrator),
      metrics_(metrics),
      options_(std::move(options)),
      server_(std::make_unique<httplib::Server>()) {
  const int threads = options_.threads;
  server_->new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  server_->set_payload_max_length(options_.max_body_bytes);
  // Headers and body go out in separate writes; without TCP_NODELAY, Nagle plus the
  // peer's delayed ACK add ~40 ms to every keep-alive request.
  server_->set_tcp_nodelay(true);
  server_->set_keep_alive_max_count(100000);
  server_->set_keep_alive_timeout(30);
  server_->set_read_timeout(10, 0);
  Routes();
}

HttpApi::~HttpApi() { Stop(); }

StatusOr<int> HttpApi::Bind(const std::string& host, int port) {
  if (port == 0) {
    int bound = server_->bind_to_any_port(host.c_str());
    if (bound <= 0) return UnavailableError("http: cannot bind " + host + ":0");
    return bound;
  }
  if (!server_->bind_to_port(host.c_str(), port)) {
    return UnavailableError("http: cannot bind " + host + ":" + std::to_string(port) + " (in use?)");
  }
  return port;
}

void HttpApi::Serve() { server_->listen_after_bind(); }

void HttpApi::Stop() {
  if (server_) server_->stop();
}

void HttpApi::Routes() {
  httplib::Server& svr = *server_;

  svr.set_pre_routing_handler([this](const Request& req, Response& res) {
    if (!options_.cors_origin.empty()) {
      res.set_header("Access-Control-Allow-Origin", options_.cors_origin);
      res.set_header("Access-Control-Allow-Headers", "Authorization, Content-Type");
      res.set_header("Access-Control-Allow-Methods", "GET, POST, OPTIONS");
      res.set_header("Access-Control-Max-Age", "600");
      if (req.method == "OPTIONS") {
        res.status = 204;
        return httplib::Server::HandlerResponse::Handled;
      }
    }
    if (!options_.token.empty() && req.path.rfind("/v1/", 0) == 0) {
      const std::string auth = req.get_header_value("Authorization");
      const std::string prefix = "Bearer ";
      if (auth.rfind(prefix, 0) != 0 || !ConstantTimeEquals(auth.substr(prefix.size()), options_.token)) {
        res.set_header("WWW-Authenticate", "Bearer");
        SendError(res, 401, "unauthenticated",
                  auth.empty() ? "missing 'Authorization: Bearer <token>' header" : "wrong bearer token");
        return httplib::Server::HandlerResponse::Handled;
      }
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  svr.set_error_handler(httplib::Server::HandlerWithResponse([](const Request&, Response& res) {
    if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
    std::string message = ReasonFor(res.status);
    if (res.status == 413) message = "request body over the limit";
    SendError(res, res.status, CodeFor(res.status), message);
    return httplib::Server::HandlerResponse::Handled;
  }));
  svr.set_post_routing_handler([this](const Request&, Response& res) { metrics_->CountHttp(res.status); });

  if (!options_.web_dir.empty() && !svr.set_mount_point("/", options_.web_dir)) {
    log::Warn("web_client_missing", {{"dir", options_.web_dir}});
  }

  svr.Get("/healthz", [](const Request&, Response& res) { SendJson(res, 200, {{"status", "ok"}}); });
  svr.Get("/readyz", [this](const Request&, Response& res) {
    auto health = orch_->ServiceHealth();
    bool ready = !orch_->stopping();
    nlohmann::json services = nlohmann::json::object();
    for (const auto& [name, ok] : health) services[name] = ok ? "serving" : "not_serving";
    for (const std::string& name : orch_->RequiredServices()) {
      auto it = health.find(name);
      if (it == health.end() || !it->second) ready = false;
    }
    if (!ready) res.set_header("Retry-After", "1");
    SendJson(res, ready ? 200 : 503, {{"ready", ready}, {"services", services}});
  });
  svr.Get("/metrics", [this](const Request&, Response& res) {
    std::string text = metrics_->Render(orch_->queued(), orch_->running());
    StatusOr<std::vector<BridgeDrop>> drops = orch_->BridgeSampleDrops();
    Metrics::RenderBridgeDrops(drops.ok() ? *drops : std::vector<BridgeDrop>{}, &text);
    res.set_content(text, "text/plain; version=0.0.4; charset=utf-8");
  });

  svr.Post("/v1/commands", [this](const Request& req, Response& res) {
    StatusOr<CommandRequest> request = ParseCommandRequest(req.body);
    if (!request.ok()) {
      SendError(res, 400, "invalid_argument", request.status().message());
      return;
    }
    auto id = orch_->Submit(request->text, request->dry_run, request->action_source, request->conditioning,
                            request->steps);
    if (!id.ok()) {
      SendStatus(res, id.status());
      return;
    }
    res.set_header("Location", "/v1/commands/" + *id);
    SendJson(res, 202, {{"id", *id}, {"status", JobStatusName(JobStatus::kQueued)}});
  });
  svr.Get("/v1/commands", [this](const Request& req, Response& res) {
    int limit = 20;
    if (req.has_param("limit")) {
      try {
        limit = std::stoi(req.get_param_value("limit"));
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
  svr.Post(R"(/v1/commands/([^/]+)/cancel)", [this](const Request& req, Response& res) {
    const std::string id = req.matches[1];
    Status s = orch_->Cancel(id);
    if (!s.ok()) {
      SendStatus(res, s);
      return;
    }
    auto job = orch_->Get(id);
    SendJson(res, 202, job.ok() ? JobToJson(*job) : nlohmann::json{{"id", id}});
  });
  svr.Get(R"(/v1/commands/([^/]+)/events)", [this](const Request& req, Response& res) {
    const std::string id = req.matches[1];
    auto job = orch_->Get(id);
    if (!job.ok()) {
      SendStatus(res, job.status());
      return;
    }
    res.set_header("Cache-Control", "no-cache");
    res.set_header("X-Accel-Buffering", "no");
    struct StreamState {
      int64_t last_version = -1;
      bool done = false;
    };
    auto state = std::make_shared<StreamState>();
    res.set_chunked_content_provider("text/event-stream", [this, id, state](size_t, httplib::DataSink& sink) {
      if (state->done) {
        sink.done();
        return true;
      }
      auto snap = orch_->WaitForUpdate(id, state->last_version, std::chrono::milliseconds(1000));
      if (!sink.is_writable()) return false;
      if (!snap.ok()) {
        sink.done();
        return true;
      }
      std::string chunk;
      if (snap->version != state->last_version || state->last_version < 0) {
        state->last_version = snap->version;
        chunk = "id: " + std::to_string(snap->version) + "\nevent: job\ndata: " + JobToJson(*snap).dump() + "\n\n";
      } else {
        chunk = ": keepalive\n\n";
      }
      if (IsTerminal(snap->status)) {
        chunk += "event: end\ndata: {\"status\":\"" + std::string(JobStatusName(snap->status)) + "\"}\n\n";
        state->done = true;
      }
      if (!sink.write(chunk.data(), chunk.size())) return false;
      if (state->done || orch_->stopping()) sink.done();
      return true;
    });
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
  svr.Get("/v1/camera/latest.png", [this](const Request&, Response& res) {
    auto img = orch_->LatestCamera();
    if (!img.ok()) {
      SendStatus(res, img.status());
      return;
    }
    res.set_header("Cache-Control", "no-store");
    res.set_header("X-Camera-Name", img->camera_name);
    res.set_header("X-Camera-Stamp-Ns", std::to_string(img->stamp_ns));
    res.set_content(img->png, "image/png");
  });
}

}  // namespace behact::gateway
