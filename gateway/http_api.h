#pragma once
/// The gateway's REST API over cpp-httplib (see gateway/openapi.yaml) and the web client
/// at `/`. Errors are JSON {"error": {"code", "message"}}; with a token configured every
/// /v1 call needs `Authorization: Bearer <token>`. Thread-safe; handlers run on a pool.

#include <memory>
#include <string>

#include "gateway/metrics.h"
#include "gateway/orchestrator.h"
#include "services/common/status.h"

namespace httplib {
class Server;
}

namespace behact::gateway {

struct HttpOptions {
  /// Empty: no authentication.
  std::string token;
  /// Value of Access-Control-Allow-Origin ("*" or an origin); empty: no CORS headers.
  std::string cors_origin;
  /// Folder with index.html, app.js, style.css; empty: no web client.
  std::string web_dir;
  size_t max_body_bytes = 64 * 1024;
  int threads = 32;
};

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
  void Routes();
  Orchestrator* orch_;
  Metrics* metrics_;
  HttpOptions options_;
  std::unique_ptr<httplib::Server> server_;
};

}  // namespace behact::gateway
