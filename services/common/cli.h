#pragma once
/// Command-line flags: every binary defines its flags with CLI11 (so `--help` is generated from
/// the same definitions) and parses them with Parse, so that errors read the same everywhere:
/// one line "<program>: <what> (see --help)" on stderr and exit code 2. The flags that several
/// binaries share (--listen, --cell, --dds-domain, --log-level) are defined once, here. Include
/// only from a binary's main file or a subcommand's file: CLI11 is a large header.

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

namespace behact::cli {

/// Parses argv into `app`. nullopt: go on; otherwise the exit code to return from main (0 after
/// --help, 2 after a bad flag, reported as "<app name>: unknown flag '--x' (see --help)",
/// "unknown command 'x'" for an app with subcommands, or CLI11's description of what is
/// wrong). When `error` is given it also receives that description, for a binary that
/// reports errors in its own output format as well.
std::optional<int> Parse(CLI::App& app, int argc, char** argv, std::string* error = nullptr);

/// Prints "<program>: <message> (see --help)" on stderr and returns 2, for checks made after
/// parsing (flags that exclude each other, a value out of range).
int BadFlag(const std::string& program, const std::string& message);

/// "HOST:PORT" with a port in 0..65535 (0: an ephemeral port).
const CLI::Validator& HostPort();

/// The host and the port of an address that HostPort() accepted.
std::pair<std::string, int> SplitHostPort(const std::string& address);

/// A finite number > 0.
const CLI::Validator& Positive();

/// A finite number >= 0; for unsigned options also rejects "-1", which CLI11 would wrap.
const CLI::Validator& NonNegative();

/// A value that is not the empty string.
const CLI::Validator& NonEmpty();

/// Adds option `name` taking a finite number > 0, default *value (shown in --help).
template <typename T>
CLI::Option* AddPositive(CLI::App& app, const std::string& name, T* value, const std::string& help) {
  return app.add_option(name, *value, help)->check(Positive())->capture_default_str();
}

/// Restricts `option` to `choices`; --help shows them as "--name a|b|c". Returns `option`.
CLI::Option* OneOf(CLI::Option* option, const std::vector<std::string>& choices);

/// --listen HOST:PORT (default: *address), port 0 = ephemeral; `what` names the protocol
/// ("gRPC", "HTTP").
CLI::Option* AddListen(CLI::App& app, std::string* address, const std::string& what);

/// --cell PATH, the cell file (configs/cell.json format), default *path.
CLI::Option* AddCell(CLI::App& app, std::string* path, const std::string& help = "cell file");

/// --dds-domain N in 0..232 (Cyclone DDS's range of domain ids), default *domain.
CLI::Option* AddDdsDomain(CLI::App& app, int* domain, const std::string& help = "DDS domain");

/// --log-level debug|info|warn|error (the levels of log::Init), default *level.
CLI::Option* AddLogLevel(CLI::App& app, std::string* level, const std::string& help = "log level");

}  // namespace behact::cli
