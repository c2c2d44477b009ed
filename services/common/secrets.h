#pragma once
/// Secrets (bearer tokens): read from files, so they stay out of command lines and `ps`,
/// compared in constant time, and sent in clear only where no network is crossed.

#include <string>
#include <string_view>

#include "services/common/status.h"

namespace behact {

/// The contents of `path` with surrounding whitespace (a trailing newline) trimmed. Refused
/// with a reason naming the path: a file that cannot be read, an empty secret, a secret with
/// whitespace or control characters inside, or a file that other users may read or write
/// (mode & 0007: `chmod 600 PATH`; group access is allowed, for secrets mounted with a group).
StatusOr<std::string> ReadSecretFile(const std::string& path);

/// Writes a new random secret (32 bytes from /dev/urandom, as 64 hex digits) to `path`, created
/// with mode 0600; refuses to overwrite an existing file. Returns the secret.
StatusOr<std::string> WriteRandomSecretFile(const std::string& path);

/// Checks a secret given on the command line or in the environment the same way (not empty,
/// no whitespace or control characters); `what` names its source in the message.
Status CheckSecret(const std::string& secret, const std::string& what);

/// Compares in time independent of where the strings differ.
bool ConstantTimeEquals(std::string_view a, std::string_view b);

/// True for a listen host only local clients can reach: "localhost", 127.0.0.0/8, "::1",
/// "[::1]". "0.0.0.0", "::" and every other address are not.
bool IsLoopbackAddress(std::string_view host);

}  // namespace behact
