// Fuzzes the brain's configuration loader, BrainConfig::LoadFile (services/brain/brain.h), on
// the bytes of a configs/brain.json file (planner, retrieval, llm and embeddings endpoints).

#include <cstdint>

#include "fuzz/fuzz_util.h"
#include "services/brain/brain.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = behact::fuzz::WriteScratchFile("brain.json", data, size);
  (void)behact::brain::BrainConfig::LoadFile(path);
  return 0;
}
