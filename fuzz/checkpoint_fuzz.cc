// Fuzzes the actor's checkpoint container reader, ReadCheckpointFile
// (services/actor/checkpoint.h): magic line, section lengths, metadata JSON and checksum. The
// LibTorch archives inside are opaque bytes to it (torch::load is LibTorch's own parser).
//
// Input: byte 0 bit 0 set: the rest is a container body (the three length-prefixed sections);
// the target adds the magic line and a correct checksum, as anyone crafting a file can, so
// that the section parsing is reached. Clear: the rest is the whole file as given.

#include <cstdint>
#include <cstring>
#include <string>

#include "fuzz/fuzz_util.h"
#include "services/actor/checkpoint.h"

namespace {

constexpr char kMagic[] = "BEHACT-ACTOR-CKPT/1\n";

// FNV-1a 64, the container's checksum.
uint64_t Fnv1a(const std::string& s) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  std::string file(reinterpret_cast<const char*>(data + 1), size - 1);
  if (data[0] & 1) {
    file = kMagic + file;
    const uint64_t sum = Fnv1a(file);
    for (int i = 0; i < 8; ++i) file.push_back(static_cast<char>((sum >> (8 * i)) & 0xff));
  }
  const std::string path =
      behact::fuzz::WriteScratchFile("model.pt", reinterpret_cast<const uint8_t*>(file.data()), file.size());
  auto contents = behact::actor::ReadCheckpointFile(path);
  if (contents.ok()) {
    // The sections are disjoint parts of the file: with the magic line, three lengths and the
    // checksum, they cannot add up to more than the file.
    const size_t framing = std::strlen(kMagic) + 4 * sizeof(uint64_t);
    if (file.size() - framing < contents->model_bytes.size() + contents->optimizer_bytes.size()) __builtin_trap();
  }
  return 0;
}
