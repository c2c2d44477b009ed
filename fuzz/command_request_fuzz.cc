// Fuzzes the gateway's POST /v1/commands body parser, ParseCommandRequest
// (gateway/command_request.h): any bytes a client sends as the request body.

#include <cstdint>
#include <string_view>

#include "gateway/command_request.h"
#include "gateway/orchestrator.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view body(reinterpret_cast<const char*>(data), size);
  auto request = behact::gateway::ParseCommandRequest(body);
  if (request.ok()) {
    const bool command = request->conditioning == behact::gateway::Conditioning::kCommand;
    if (command != (request->steps >= 1 && request->steps <= behact::gateway::kMaxCommandSteps)) __builtin_trap();
  } else if (request.status().message().empty()) {
    __builtin_trap();  // the 400 answer always says what is wrong
  }
  return 0;
}
