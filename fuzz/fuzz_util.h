#pragma once
// Helpers shared by the fuzz targets: a per-process scratch folder for loaders that take a
// path, and a small reader that turns fuzz bytes into typed fields.

#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace behact::fuzz {

/// A folder unique to this process, created once and removed at exit: under /dev/shm where
/// there is one (a file written per input costs less in memory), else the system temp dir.
inline const std::filesystem::path& ScratchDir() {
  struct Dir {
    std::filesystem::path path;
    Dir() {
      std::error_code ec;
      const std::filesystem::path base =
          std::filesystem::is_directory("/dev/shm", ec) ? "/dev/shm" : std::filesystem::temp_directory_path();
      // A process that crashed (the point of fuzzing) left its folder behind: remove those of
      // processes that are gone.
      for (const auto& e : std::filesystem::directory_iterator(base, ec)) {
        const std::string name = e.path().filename().string();
        if (name.rfind("behact-fuzz-", 0) == 0 &&
            !std::filesystem::exists("/proc/" + name.substr(std::strlen("behact-fuzz-")), ec)) {
          std::filesystem::remove_all(e.path(), ec);
        }
      }
      path = base / ("behact-fuzz-" + std::to_string(::getpid()));
      std::filesystem::create_directories(path);
    }
    ~Dir() {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  };
  static const Dir dir;
  return dir.path;
}

/// Writes `size` bytes to ScratchDir()/name and returns the path.
inline std::string WriteScratchFile(const std::string& name, const uint8_t* data, size_t size) {
  const std::filesystem::path p = ScratchDir() / name;
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  return p.string();
}

/// Consumes fixed-size little-endian fields from the front of the input; past the end every
/// field reads as zero.
class ByteReader {
 public:
  ByteReader(const uint8_t* data, size_t size) : data_(data), size_(size) {}
  template <typename T>
  T Take() {
    T v{};
    const size_t n = std::min(sizeof(T), size_ - pos_);
    std::memcpy(&v, data_ + pos_, n);
    pos_ += n;
    return v;
  }
  /// A string of up to `max` bytes, its length in the first byte.
  std::string_view TakeString(size_t max) {
    const size_t n = std::min<size_t>({Take<uint8_t>(), max, size_ - pos_});
    std::string_view s(reinterpret_cast<const char*>(data_ + pos_), n);
    pos_ += n;
    return s;
  }
  const uint8_t* rest() const { return data_ + pos_; }
  size_t rest_size() const { return size_ - pos_; }

 private:
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
};

}  // namespace behact::fuzz
