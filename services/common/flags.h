#pragma once
/// Command-line flags in the two spellings the binaries accept: "--name=value" and "--name value".

#include <string>

namespace behact::flags {

/// Splits the argument at argv[*i] into its name and value. "--name=value" is split at the first
/// '='; otherwise the value is the next argument, and *i moves past it. False when that next
/// argument is missing.
inline bool NameAndValue(int argc, char** argv, int* i, std::string* name, std::string* value) {
  *name = argv[*i];
  const size_t eq = name->find('=');
  if (name->rfind("--", 0) == 0 && eq != std::string::npos) {
    *value = name->substr(eq + 1);
    name->resize(eq);
    return true;
  }
  if (*i + 1 >= argc) return false;
  *value = argv[++*i];
  return true;
}

}  // namespace behact::flags
