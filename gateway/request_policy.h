#pragma once
/// The gateway's checks on a request's head, made before any handler runs and before the body
/// is read, as plain functions of the method, the path and a few headers so that any HTTP
/// server can call them. They close the browser as an attack path:
///  - Host: only the names the gateway serves (DNS rebinding sends a foreign name) -> 421;
///  - Origin: a cross-origin request (any page on the web) unless its origin is allowed -> 403;
///  - the bearer token on /v1 when one is configured -> 401;
///  - a POST with a body only as `Content-Type: application/json` (an HTML form or a "simple"
///    text/plain fetch cannot send it without a preflight) -> 415.
/// Thread-safe after construction (const).

#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace behact::gateway {

struct RequestPolicyOptions {
  /// Empty: no bearer token is asked for.
  std::string token = {};
  /// Host names the gateway answers to, "name" or "name:port" ("[::1]" for IPv6). A name without
  /// a port matches at the gateway's own port or with no port in Host (the default port of a
  /// proxy in front). Empty: the loopback names localhost, 127.0.0.1 and [::1].
  std::vector<std::string> allowed_hosts = {};
  /// Origins ("https://ui.example.com:8443") other than the gateway's own allowed to call the
  /// API from a browser; "*" allows every origin. Empty: same-origin only.
  std::vector<std::string> cors_origins = {};
  /// The port the gateway listens on (for Host and its own origin).
  int port = 0;
  /// The gateway serves HTTPS: its own origin is https://HOST.
  bool tls = false;
};

/// What a server needs from the request's head. Absent headers are nullopt.
struct RequestHead {
  std::string method;
  std::string path;  ///< without the query string
  std::optional<std::string> host;
  std::optional<std::string> origin;
  std::optional<std::string> authorization;
  std::optional<std::string> content_type;
  std::optional<std::string> content_length;
  std::optional<std::string> transfer_encoding;
};

/// The policy's answer. kPass: route the request, adding `headers` to its response. kRefuse:
/// answer `http_status` with the JSON error {"error": {"code", "message"}} and `headers`.
/// kPreflight: an allowed CORS preflight; answer 204 with `headers`.
struct PolicyDecision {
  enum class Kind { kPass, kRefuse, kPreflight };
  Kind kind = Kind::kPass;
  int http_status = 0;
  std::string code;
  std::string message;
  std::vector<std::pair<std::string, std::string>> headers;
};

class RequestPolicy {
 public:
  explicit RequestPolicy(RequestPolicyOptions options);
  const RequestPolicyOptions& options() const { return options_; }
  PolicyDecision Check(const RequestHead& head) const;

 private:
  bool HostAllowed(std::string_view host) const;
  bool OriginListed(std::string_view origin) const;
  RequestPolicyOptions options_;
};

/// The default allowed hosts: "localhost", "127.0.0.1", "[::1]".
const std::vector<std::string>& LoopbackHostNames();

}  // namespace behact::gateway
