#include "services/common/secrets.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <fstream>
#include <sstream>

namespace behact {

Status CheckSecret(const std::string& secret, const std::string& what) {
  if (secret.empty()) return InvalidArgumentError(what + " is empty");
  for (unsigned char c : secret) {
    if (c <= 0x20 || c == 0x7f) return InvalidArgumentError(what + " contains whitespace or control characters");
  }
  return Status::Ok();
}

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

bool IsLoopbackAddress(std::string_view host) {
  while (!host.empty() && host.front() == ' ') host.remove_prefix(1);
  while (!host.empty() && host.back() == ' ') host.remove_suffix(1);
  std::string h(host);
  for (char& c : h) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (h == "localhost" || h == "::1" || h == "[::1]") return true;
  return h.rfind("127.", 0) == 0 && h.find_first_not_of("0123456789.") == std::string::npos;
}

StatusOr<std::string> WriteRandomSecretFile(const std::string& path) {
  unsigned char bytes[32];
  std::ifstream random("/dev/urandom", std::ios::binary);
  if (!random.read(reinterpret_cast<char*>(bytes), sizeof(bytes))) return InternalError("cannot read /dev/urandom");
  static constexpr char kHex[] = "0123456789abcdef";
  std::string secret;
  for (unsigned char b : bytes) {
    secret += kHex[b >> 4];
    secret += kHex[b & 15];
  }
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0600);
  if (fd < 0) return UnavailableError("cannot create secret file " + path + " (it may exist already)");
  const std::string text = secret + "\n";
  const bool written = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
  ::close(fd);
  if (!written) return UnavailableError("cannot write secret file " + path);
  return secret;
}

StatusOr<std::string> ReadSecretFile(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return NotFoundError("cannot read secret file " + path);
  if (!S_ISREG(st.st_mode)) return InvalidArgumentError("secret file " + path + " is not a regular file");
  if ((st.st_mode & 0007) != 0) {
    return Status(StatusCode::kPermissionDenied,
                  "secret file " + path + " may be read or written by other users (chmod 600 " + path + ")");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("cannot read secret file " + path);
  std::ostringstream text;
  text << in.rdbuf();
  std::string s = text.str();
  const size_t begin = s.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return InvalidArgumentError("secret file " + path + " is empty");
  s = s.substr(begin, s.find_last_not_of(" \t\r\n") - begin + 1);
  BEHACT_RETURN_IF_ERROR(CheckSecret(s, "the secret in " + path));
  return s;
}

}  // namespace behact
