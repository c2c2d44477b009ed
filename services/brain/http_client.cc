#include "services/brain/http_client.h"

// Before httplib.h: glibc's <resolv.h> (pulled in by httplib) defines `_res`, which Eigen uses.
#include "services/common/config.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <thread>

#include <httplib.h>
#include <nlohmann/json.hpp>

namespace behact::brain {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

StatusOr<EndpointConfig> EndpointFromJson(const json& j, const std::string& source) {
  EndpointConfig c;
  if (!j.is_object()) return InvalidArgumentError(source + ": expected an object");
  try {
    if (j.contains("base_url")) c.base_url = j.at("base_url").get<std::string>();
    if (j.contains("model")) c.model = j.at("model").get<std::string>();
    if (j.contains("api_key_env")) c.api_key_env = j.at("api_key_env").get<std::string>();
    if (j.contains("timeout_ms") && !JsonToInt(j.at("timeout_ms"), &c.timeout_ms)) {
      return InvalidArgumentError(source + ": key 'timeout_ms': expected an integer in int's range");
    }
    if (j.contains("max_retries") && !JsonToInt(j.at("max_retries"), &c.max_retries)) {
      return InvalidArgumentError(source + ": key 'max_retries': expected an integer in int's range");
    }
    if (j.contains("backoff_ms") && !JsonToInt(j.at("backoff_ms"), &c.backoff_ms)) {
      return InvalidArgumentError(source + ": key 'backoff_ms': expected an integer in int's range");
    }
  } catch (const json::exception& e) {
    return InvalidArgumentError(source + ": " + e.what());
  }
  if (c.timeout_ms <= 0 || c.max_retries < 0 || c.max_retries > 10 || c.backoff_ms < 0) {
    return InvalidArgumentError(source + ": timeout_ms > 0, 0 <= max_retries <= 10, backoff_ms >= 0 expected");
  }
  return c;
}

namespace {

// Splits "http://host:port/v1" into the origin and the path prefix.
Status SplitUrl(const std::string& url, std::string* origin, std::string* prefix) {
  const size_t scheme = url.find("://");
  if (scheme == std::string::npos)
    return InvalidArgumentError("base_url '" + url + "' needs a scheme (http:// or https://)");
  const size_t slash = url.find('/', scheme + 3);
  *origin = slash == std::string::npos ? url : url.substr(0, slash);
  *prefix = slash == std::string::npos ? "" : url.substr(slash);
  while (!prefix->empty() && prefix->back() == '/') prefix->pop_back();
  return Status::Ok();
}

std::string ErrorMessage(const std::string& body) {
  json j = json::parse(body, nullptr, false);
  if (j.is_object() && j.contains("error")) {
    const json& e = j["error"];
    if (e.is_object() && e.contains("message") && e["message"].is_string()) return e["message"].get<std::string>();
    if (e.is_string()) return e.get<std::string>();
  }
  return body.substr(0, 200);
}

}  // namespace

StatusOr<json> PostJson(const EndpointConfig& endpoint, const std::string& path, const json& body,
                        Clock::time_point deadline) {
  std::string origin, prefix;
  BEHACT_RETURN_IF_ERROR(SplitUrl(endpoint.base_url, &origin, &prefix));
#ifndef CPPHTTPLIB_OPENSSL_SUPPORT
  if (origin.rfind("https://", 0) == 0) return UnimplementedError("https needs a build with OpenSSL");
#endif
  httplib::Headers headers;
  if (!endpoint.api_key_env.empty()) {
    const char* key = std::getenv(endpoint.api_key_env.c_str());
    if (key && *key) headers.emplace("Authorization", std::string("Bearer ") + key);
  }
  const std::string payload = DumpJson(body);
  int backoff_ms = endpoint.backoff_ms;
  Status last = UnavailableError("no attempt made");
  for (int attempt = 0; attempt <= endpoint.max_retries; ++attempt) {
    const auto now = Clock::now();
    if (now >= deadline)
      return DeadlineExceededError("deadline passed before the request to " + endpoint.base_url + path);
    const auto left_ms = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - now).count();
    const int timeout_ms = static_cast<int>(std::min<int64_t>(endpoint.timeout_ms, std::max<int64_t>(1, left_ms)));
    httplib::Client client(origin);
    client.set_connection_timeout(std::chrono::milliseconds(timeout_ms));
    client.set_read_timeout(std::chrono::milliseconds(timeout_ms));
    client.set_write_timeout(std::chrono::milliseconds(timeout_ms));
    auto res = client.Post(prefix + path, headers, payload, "application/json");
    const std::string tries =
        " (attempt " + std::to_string(attempt + 1) + " of " + std::to_string(endpoint.max_retries + 1) + ")";
    if (!res) {
      // A refused connection or a read timeout is often transient (a server still loading
      // its model, a dropped keep-alive): retried like a 503, within the deadline.
      const httplib::Error err = res.error();
      if (err == httplib::Error::Read || err == httplib::Error::ConnectionTimeout || err == httplib::Error::Write) {
        last = DeadlineExceededError("no answer from " + endpoint.base_url + path + " within " +
                                     std::to_string(timeout_ms) + " ms (" + httplib::to_string(err) + ")" + tries);
      } else {
        last = UnavailableError("cannot reach " + endpoint.base_url + path + ": " + httplib::to_string(err) + tries);
      }
      if (attempt == endpoint.max_retries) break;
      if (Clock::now() + std::chrono::milliseconds(backoff_ms) >= deadline) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(backoff_ms));  // backoff, not synchronisation
      backoff_ms *= 2;
      continue;
    }
    const int code = res->status;
    if (code >= 200 && code < 300) {
      json j = json::parse(res->body, nullptr, false);
      if (j.is_discarded()) return DataLossError("the server's answer is not JSON");
      return j;
    }
    const std::string msg =
        "HTTP " + std::to_string(code) + " from " + endpoint.base_url + path + ": " + ErrorMessage(res->body);
    if (code != 429 && code < 500) {
      if (code == 401 || code == 403) return Status(StatusCode::kPermissionDenied, msg);
      if (code == 404) return NotFoundError(msg);
      return InvalidArgumentError(msg);
    }
    last = code == 429 ? ResourceExhaustedError(msg + tries) : UnavailableError(msg + tries);
    if (attempt == endpoint.max_retries) break;
    int wait_ms = backoff_ms;
    if (res->has_header("Retry-After")) {
      const int ra = std::atoi(res->get_header_value("Retry-After").c_str()) * 1000;
      if (ra >= 0 && ra < 5000) wait_ms = std::max(wait_ms, ra);
    }
    if (Clock::now() + std::chrono::milliseconds(wait_ms) >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(wait_ms));  // backoff, not synchronisation
    backoff_ms *= 2;
  }
  return last;
}

}  // namespace behact::brain
