#pragma once
/// Command-line flags: every binary defines its flags with CLI11 (so `--help` is generated from
/// the same definitions) and parses them with Parse, so that errors read the same everywhere:
/// one line "<program>: <what> (see --help)" on stderr and exit code 2. Include only from a
/// binary's main file or a subcommand's file: CLI11 is a large header.

#include <optional>
#include <string>

#include <CLI/CLI.hpp>

namespace behact::cli {

/// Parses argv into `app`. nullopt: go on; otherwise the exit code to return from main (0 after
/// --help, 2 after a bad flag, reported as "<app name>: unknown flag '--x' (see --help)" or
/// with CLI11's description of what is wrong).
std::optional<int> Parse(CLI::App& app, int argc, char** argv);

/// Prints "<program>: <message> (see --help)" on stderr and returns 2, for checks made after
/// parsing (flags that exclude each other, a value out of range).
int BadFlag(const std::string& program, const std::string& message);

/// "HOST:PORT" with a port in 0..65535 (0: an ephemeral port).
const CLI::Validator& HostPort();

}  // namespace behact::cli
