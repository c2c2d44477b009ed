#include "services/common/cli.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace behact::cli {
namespace {

// A number as CLI11 will convert it; nullopt when it is none or not finite.
std::optional<double> FiniteNumber(const std::string& s) {
  char* end = nullptr;
  const double d = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || !std::isfinite(d)) return std::nullopt;
  return d;
}

std::string Join(const std::vector<std::string>& items, const char* separator) {
  std::string out;
  for (const std::string& item : items) out += (out.empty() ? "" : separator) + item;
  return out;
}

}  // namespace

std::optional<int> Parse(CLI::App& app, int argc, char** argv, std::string* error) {
  const auto bad = [&](const std::string& message) {
    if (error) *error = message;
    return BadFlag(app.get_name(), message);
  };
  // The first argument that no flag or positional took, described; "" when there is none.
  const auto unknown = [&]() -> std::string {
    const std::vector<std::string> extra = app.remaining();
    if (extra.empty()) return "";
    const std::string& first = extra.front();
    if (first.rfind("-", 0) == 0) return "unknown flag '" + first + "'";
    const bool has_commands = !app.get_subcommands([](CLI::App*) { return true; }).empty();
    return (has_commands ? "unknown command '" : "unexpected argument '") + first + "'";
  };
  app.allow_extras(true);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    std::fputs(app.help().c_str(), stdout);
    return 0;
  } catch (const CLI::CallForAllHelp&) {
    std::fputs(app.help("", CLI::AppFormatMode::All).c_str(), stdout);
    return 0;
  } catch (const CLI::ParseError& e) {
    // A misspelt flag explains a missing required one better than the other way round.
    const std::string u = unknown();
    return bad(u.empty() ? e.what() : u);
  }
  if (const std::string u = unknown(); !u.empty()) return bad(u);
  return std::nullopt;
}

int BadFlag(const std::string& program, const std::string& message) {
  std::fprintf(stderr, "%s: %s (see --help)\n", program.c_str(), message.c_str());
  return 2;
}

const CLI::Validator& HostPort() {
  static const CLI::Validator v(
      [](std::string& s) -> std::string {
        const size_t colon = s.rfind(':');
        if (colon == std::string::npos || colon == 0) return "expects HOST:PORT, got '" + s + "'";
        const std::string port = s.substr(colon + 1);
        char* end = nullptr;
        const long p = std::strtol(port.c_str(), &end, 10);
        if (port.empty() || *end != '\0' || p < 0 || p > 65535) return "expects HOST:PORT, got '" + s + "'";
        return "";
      },
      "HOST:PORT");
  return v;
}

std::pair<std::string, int> SplitHostPort(const std::string& address) {
  const size_t colon = address.rfind(':');
  return {address.substr(0, colon), std::atoi(address.c_str() + colon + 1)};
}

const CLI::Validator& Positive() {
  static const CLI::Validator v(
      [](std::string& s) -> std::string {
        const auto d = FiniteNumber(s);
        return d && *d > 0 ? "" : "expects a number > 0, got '" + s + "'";
      },
      "POSITIVE");
  return v;
}

const CLI::Validator& NonNegative() {
  static const CLI::Validator v(
      [](std::string& s) -> std::string {
        const auto d = FiniteNumber(s);
        return d && *d >= 0 && s.front() != '-' ? "" : "expects a number >= 0, got '" + s + "'";
      },
      "NONNEGATIVE");
  return v;
}

const CLI::Validator& NonEmpty() {
  static const CLI::Validator v([](std::string& s) -> std::string { return s.empty() ? "expects a value" : ""; }, "");
  return v;
}

CLI::Option* OneOf(CLI::Option* option, const std::vector<std::string>& choices) {
  option->type_name(Join(choices, "|"));
  return option->check(CLI::Validator(
      [choices](std::string& s) -> std::string {
        for (const std::string& c : choices) {
          if (s == c) return "";
        }
        return "expects " + Join(choices, ", ") + ", got '" + s + "'";
      },
      ""));
}

CLI::Option* AddListen(CLI::App& app, std::string* address, const std::string& what) {
  CLI::Validator host_port = HostPort();
  host_port.description("");
  return app.add_option("--listen", *address, what + " address; port 0 = ephemeral")
      ->type_name("HOST:PORT")
      ->check(host_port)
      ->capture_default_str();
}

CLI::Option* AddCell(CLI::App& app, std::string* path, const std::string& help) {
  return app.add_option("--cell", *path, help)->type_name("PATH")->capture_default_str();
}

CLI::Option* AddDdsDomain(CLI::App& app, int* domain, const std::string& help) {
  CLI::Option* o = app.add_option("--dds-domain", *domain, help)->check(CLI::Range(0, 232));
  return *domain >= 0 ? o->capture_default_str() : o;
}

CLI::Option* AddLogLevel(CLI::App& app, std::string* level, const std::string& help) {
  CLI::Option* o = OneOf(app.add_option("--log-level", *level, help), {"debug", "info", "warn", "error"});
  return level->empty() ? o : o->capture_default_str();
}

}  // namespace behact::cli
