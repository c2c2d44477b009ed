#pragma once
/// The gateway's REST API (see gateway/openapi.yaml) and the web client at `/`, served by
/// the event-driven HttpServer (gateway/http_server.h; HTTPS with a certificate). Errors are JSON {"error": {"code",
/// "message"}}. Every request passes the RequestPolicy (gateway/request_policy.h: Host, Origin, bearer token,
/// Content-Type) before any handler. Thread-safe; handlers that call the services run on a worker pool, /healthz on the
/// I/O thread, cancel, /readyz and /metrics on a control lane of their own; event streams are written by one thread for
/// all of them.

#include <memory>
#include <string>
#include <vector>

#include "gateway/http_server.h"
#include "gateway/metrics.h"
#include "gateway/orchestrator.h"
#include "gateway/request_policy.h"
#include "services/common/status.h"

namespace behact::gateway {

struct HttpOptions {
  /// Empty: no authentication.
  std::string token;
  /// Foreign origins allowed to call the API from a browser ("*": any); empty: same-origin only.
  std::vector<std::string> cors_origins;
  /// Host names served (RequestPolicyOptions::allowed_hosts); empty: the loopback names.
  std::vector<std::string> allowed_hosts;
  /// The gateway serves HTTPS (its own origin is https://); set when tls_cert_file is.
  bool tls = false;
  /// PEM certificate chain and private key; both set: the API is served over HTTPS only.
  std::string tls_cert_file;
  std::string tls_key_file;
  /// Folder with index.html, app.js, style.css; empty: no web client.
  std::string web_dir;
  size_t max_body_bytes = 64 * 1024;
  /// Worker threads for the handlers that call the services.
  int threads = 8;
  /// The server's other limits (connections, headers, timeouts, rate limit); its
  /// worker_threads, max_body_bytes, TLS files and static_dir come from the fields above.
  http::HttpServerOptions server;
};

/// The request policy of a gateway with `options` listening on `listen_host:port`: the
/// allowed hosts (loopback names by default) plus the listen address itself when it is one
/// address (not 0.0.0.0 or ::).
RequestPolicyOptions PolicyOptionsFor(const HttpOptions& options, const std::string& listen_host, int port);

class HttpApi {
 public:
  HttpApi(Orchestrator* orchestrator, Metrics* metrics, HttpOptions options);
  ~HttpApi();
  /// Binds `host:port` (0: ephemeral); returns the bound port.
  StatusOr<int> Bind(const std::string& host, int port);
  /// Serves until Stop(); call after Bind.
  void Serve();
  /// Stops serving (safe from any thread); open event streams end.
  void Stop();

 private:
  class EventPump;
  http::Router Routes();
  Orchestrator* orch_;
  Metrics* metrics_;
  HttpOptions options_;
  /// Built by Bind, which knows the port; read-only while serving.
  std::unique_ptr<RequestPolicy> policy_;
  std::unique_ptr<http::HttpServer> server_;
  /// Declared after server_: destroyed first, its streams end before the server goes.
  std::unique_ptr<EventPump> pump_;
};

}  // namespace behact::gateway
