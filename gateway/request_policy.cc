#include "gateway/request_policy.h"

#include <algorithm>
#include <cctype>

#include "services/common/secrets.h"

namespace behact::gateway {
namespace {

std::string Lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return std::tolower(c); });
  return out;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

/// "name", "name:port", "[v6]" or "[v6]:port" -> lower-case name (brackets kept) and port
/// ("" when absent). A bare IPv6 address ("::1") is taken as a name.
std::pair<std::string, std::string> SplitHost(std::string_view host) {
  host = Trim(host);
  if (!host.empty() && host.front() == '[') {
    const size_t close = host.find(']');
    if (close == std::string_view::npos) return {Lower(host), ""};
    std::string_view rest = host.substr(close + 1);
    return {Lower(host.substr(0, close + 1)),
            rest.size() > 1 && rest.front() == ':' ? std::string(rest.substr(1)) : ""};
  }
  const size_t colon = host.find(':');
  if (colon != std::string_view::npos && host.find(':', colon + 1) != std::string_view::npos) {
    return {"[" + Lower(host) + "]", ""};
  }
  if (colon == std::string_view::npos) return {Lower(host), ""};
  return {Lower(host.substr(0, colon)), std::string(host.substr(colon + 1))};
}

std::string NormalizeOrigin(std::string_view origin) {
  origin = Trim(origin);
  while (!origin.empty() && origin.back() == '/') origin.remove_suffix(1);
  return Lower(origin);
}

PolicyDecision Refuse(int http_status, std::string code, std::string message) {
  PolicyDecision d;
  d.kind = PolicyDecision::Kind::kRefuse;
  d.http_status = http_status;
  d.code = std::move(code);
  d.message = std::move(message);
  return d;
}

std::string JoinNames(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

/// Read-only probes that orchestrators reach by the pod's or container's address (kubelet,
/// Prometheus, docker health checks): they move nothing, so any Host may read them.
bool IsProbePath(const RequestHead& head) {
  return (head.method == "GET" || head.method == "HEAD") &&
         (head.path == "/healthz" || head.path == "/readyz" || head.path == "/metrics");
}

bool HasBody(const RequestHead& head) {
  if (head.transfer_encoding && !Trim(*head.transfer_encoding).empty()) return true;
  if (!head.content_length) return false;
  const std::string_view n = Trim(*head.content_length);
  return !(n.empty() || std::all_of(n.begin(), n.end(), [](char c) { return c == '0'; }));
}

}  // namespace

const std::vector<std::string>& LoopbackHostNames() {
  static const std::vector<std::string> k = {"localhost", "127.0.0.1", "[::1]"};
  return k;
}

RequestPolicy::RequestPolicy(RequestPolicyOptions options) : options_(std::move(options)) {
  if (options_.allowed_hosts.empty()) options_.allowed_hosts = LoopbackHostNames();
  for (std::string& o : options_.cors_origins) o = NormalizeOrigin(o);
}

bool RequestPolicy::HostAllowed(std::string_view host) const {
  const auto [name, port] = SplitHost(host);
  if (name.empty()) return false;
  for (const std::string& entry : options_.allowed_hosts) {
    const auto [allowed_name, allowed_port] = SplitHost(entry);
    if (allowed_name != name) continue;
    // The port is checked only where the entry names one: port mappings and proxies in front
    // change it, and a rebinding attack is told apart by its name.
    if (allowed_port.empty() || allowed_port == port) return true;
  }
  return false;
}

bool RequestPolicy::OriginListed(std::string_view origin) const {
  const std::string o = NormalizeOrigin(origin);
  for (const std::string& allowed : options_.cors_origins) {
    if (allowed == "*" || allowed == o) return true;
  }
  return false;
}

PolicyDecision RequestPolicy::Check(const RequestHead& head) const {
  const std::string host = head.host ? std::string(Trim(*head.host)) : "";
  if (!IsProbePath(head) && !HostAllowed(host)) {
    return Refuse(421, "misdirected_request",
                  (host.empty() ? std::string("no Host header") : "Host '" + host + "' is not served here") +
                      ": the gateway answers to " + JoinNames(options_.allowed_hosts) +
                      " (add names with --allowed-host)");
  }
  PolicyDecision pass;
  if (head.origin) {
    // The page's own origin is the scheme and the Host it was loaded from, a served name (a
    // probe path skipped the Host check: a rebinding page reading /metrics is not "own").
    const bool own =
        HostAllowed(host) &&
        NormalizeOrigin(*head.origin) == NormalizeOrigin(std::string(options_.tls ? "https://" : "http://") + host);
    if (!own && !OriginListed(*head.origin)) {
      return Refuse(403, "cross_origin_refused",
                    "Origin '" + *head.origin +
                        "' may not call this gateway: only its own origin and the --cors-origin list may");
    }
    if (!own) {
      // A listed foreign origin: the browser needs these to hand the answer to the page.
      const bool any =
          std::find(options_.cors_origins.begin(), options_.cors_origins.end(), "*") != options_.cors_origins.end();
      pass.headers.emplace_back("Access-Control-Allow-Origin", any ? "*" : *head.origin);
      pass.headers.emplace_back("Vary", "Origin");
      if (head.method == "OPTIONS") {
        pass.kind = PolicyDecision::Kind::kPreflight;
        pass.http_status = 204;
        pass.headers.emplace_back("Access-Control-Allow-Headers", "Authorization, Content-Type");
        pass.headers.emplace_back("Access-Control-Allow-Methods", "GET, POST, DELETE, OPTIONS");
        pass.headers.emplace_back("Access-Control-Max-Age", "600");
        return pass;
      }
    }
  }
  if (!options_.token.empty() && (head.path == "/v1" || head.path.rfind("/v1/", 0) == 0)) {
    const std::string auth = head.authorization ? std::string(Trim(*head.authorization)) : "";
    constexpr std::string_view kBearer = "bearer ";
    const bool bearer = auth.size() > kBearer.size() && Lower(auth.substr(0, kBearer.size())) == kBearer;
    if (!bearer || !ConstantTimeEquals(Trim(std::string_view(auth).substr(kBearer.size())), options_.token)) {
      PolicyDecision d =
          Refuse(401, "unauthenticated",
                 auth.empty() ? "missing 'Authorization: Bearer <token>' header"
                              : (bearer ? "wrong bearer token" : "the Authorization header is not 'Bearer <token>'"));
      d.headers = pass.headers;
      d.headers.emplace_back("WWW-Authenticate", "Bearer");
      return d;
    }
  }
  if (head.method != "GET" && head.method != "HEAD" && head.method != "OPTIONS" && HasBody(head)) {
    const std::string type = head.content_type ? std::string(Trim(*head.content_type)) : "";
    const std::string media = Lower(Trim(std::string_view(type).substr(0, type.find(';'))));
    if (media != "application/json") {
      PolicyDecision d = Refuse(415, "unsupported_media_type",
                                "a request body must be sent as 'Content-Type: application/json' (got " +
                                    (type.empty() ? std::string("none") : "'" + type + "'") + ")");
      d.headers = pass.headers;
      return d;
    }
  }
  return pass;
}

}  // namespace behact::gateway
