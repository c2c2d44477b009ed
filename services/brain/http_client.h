#pragma once
/// A small JSON-over-HTTP client for OpenAI-compatible servers (chat completions and
/// embeddings): base URL, API key from an environment variable, per-attempt timeout, an
/// overall deadline, and retries with exponential backoff on HTTP 429, 5xx, connection
/// failures and timeouts (never on other 4xx), as long as the deadline leaves time.
/// Thread-safe (each call opens its own connection). https needs OpenSSL at build time.

#include <chrono>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "services/common/status.h"

namespace behact::brain {

struct EndpointConfig {
  /// e.g. "https://api.openai.com/v1", "http://127.0.0.1:8080/v1" (llama.cpp server),
  /// "http://127.0.0.1:8000/v1" (vLLM), "http://127.0.0.1:11434/v1" (Ollama).
  std::string base_url;
  std::string model;
  /// Name of the environment variable holding the API key; empty or unset: no header.
  std::string api_key_env;
  int timeout_ms = 10000;  // per attempt (connect + read)
  int max_retries = 2;     // extra attempts after a 429, 5xx, connection failure or timeout
  int backoff_ms = 200;    // first backoff; doubles each retry (Retry-After wins if shorter than 5 s)
};

/// Parses the "llm" / "embeddings" object of configs/brain.json. INVALID_ARGUMENT on bad keys.
StatusOr<EndpointConfig> EndpointFromJson(const nlohmann::json& j, const std::string& source);

/// POSTs `body` to base_url + path and returns the parsed JSON answer.
/// Errors (after the retries; the message names the attempt): DEADLINE_EXCEEDED (timeouts or
/// the deadline), RESOURCE_EXHAUSTED (429), UNAVAILABLE (5xx, connection failures),
/// INVALID_ARGUMENT / PERMISSION_DENIED / NOT_FOUND for other 4xx (not retried), DATA_LOSS
/// for a body that is not JSON.
StatusOr<nlohmann::json> PostJson(const EndpointConfig& endpoint, const std::string& path, const nlohmann::json& body,
                                  std::chrono::steady_clock::time_point deadline);

}  // namespace behact::brain
