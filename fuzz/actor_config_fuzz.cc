// Fuzzes the actor's preset loader, LoadActorConfig (services/actor/actor_config.h), on the
// bytes of a configs/actor_*.json file.

#include <cstdint>

#include "fuzz/fuzz_util.h"
#include "services/actor/actor_config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = behact::fuzz::WriteScratchFile("actor.json", data, size);
  (void)behact::actor::LoadActorConfig(path);
  return 0;
}
