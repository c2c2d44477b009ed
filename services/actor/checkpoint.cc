// The actor's checkpoint file container (checkpoint.h).
#include "services/actor/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>

namespace behact::actor {
namespace {

constexpr char kMagic[] = "BEHACT-ACTOR-CKPT/1\n";

uint64_t Fnv1a(const std::string& s, uint64_t h = 1469598103934665603ull) {
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

void PutU64(std::string* out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(char((v >> (8 * i)) & 0xff));
}
bool GetU64(const std::string& s, size_t* pos, uint64_t* v) {
  if (*pos + 8 > s.size()) return false;
  *v = 0;
  for (int i = 0; i < 8; ++i) *v |= uint64_t(static_cast<unsigned char>(s[*pos + i])) << (8 * i);
  *pos += 8;
  return true;
}

}  // namespace

Status WriteCheckpointFile(const std::string& path, const nlohmann::json& meta, const std::string& model_bytes,
                           const std::string& optimizer_bytes) {
  std::string blob(kMagic);
  const std::string m = meta.dump();
  PutU64(&blob, m.size());
  blob += m;
  PutU64(&blob, model_bytes.size());
  blob += model_bytes;
  PutU64(&blob, optimizer_bytes.size());
  blob += optimizer_bytes;
  PutU64(&blob, Fnv1a(blob));
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return InternalError("cannot write checkpoint " + tmp + ": " + std::strerror(errno));
  size_t off = 0;
  while (off < blob.size()) {
    const ssize_t n = ::write(fd, blob.data() + off, blob.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      return InternalError("write failed: " + tmp + ": " + std::strerror(errno));
    }
    off += size_t(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) return InternalError("fsync failed: " + tmp);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    return InternalError("rename " + tmp + " -> " + path + " failed: " + std::strerror(errno));
  }
  // Persist the rename itself.
  const std::string dir = std::filesystem::path(path).parent_path().string();
  const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

StatusOr<CheckpointContents> ReadCheckpointFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("checkpoint not found: " + path);
  std::string blob((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t magic = std::strlen(kMagic);
  if (blob.size() < magic + 32 || blob.compare(0, magic, kMagic) != 0) {
    return DataLossError("corrupt checkpoint " + path + ": not a BehAct actor checkpoint (bad header)");
  }
  size_t pos = blob.size() - 8;
  uint64_t stored;
  GetU64(blob, &pos, &stored);
  if (Fnv1a(blob.substr(0, blob.size() - 8)) != stored) {
    return DataLossError("corrupt checkpoint " + path + ": checksum mismatch (truncated or modified file)");
  }
  CheckpointContents c;
  // Section lengths are compared with what is left (`pos + n` would wrap for a huge n).
  pos = magic;
  uint64_t n;
  std::string meta;
  if (!GetU64(blob, &pos, &n) || n > blob.size() - pos) return DataLossError("corrupt checkpoint " + path);
  meta = blob.substr(pos, n);
  pos += n;
  if (!GetU64(blob, &pos, &n) || n > blob.size() - pos) return DataLossError("corrupt checkpoint " + path);
  c.model_bytes = blob.substr(pos, n);
  pos += n;
  if (!GetU64(blob, &pos, &n) || n > blob.size() - pos) return DataLossError("corrupt checkpoint " + path);
  c.optimizer_bytes = blob.substr(pos, n);
  try {
    c.meta = nlohmann::json::parse(meta);
  } catch (const std::exception& e) {
    return DataLossError("corrupt checkpoint " + path + ": bad metadata: " + e.what());
  }
  return c;
}

}  // namespace behact::actor
