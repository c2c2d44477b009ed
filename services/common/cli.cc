#include "services/common/cli.h"

#include <cstdio>
#include <cstdlib>

namespace behact::cli {

std::optional<int> Parse(CLI::App& app, int argc, char** argv) {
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
    return BadFlag(app.get_name(), e.what());
  }
  const std::vector<std::string> extra = app.remaining();
  if (!extra.empty()) {
    const std::string& first = extra.front();
    return BadFlag(app.get_name(), first.rfind("-", 0) == 0 ? "unknown flag '" + first + "'"
                                                             : "unexpected argument '" + first + "'");
  }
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

}  // namespace behact::cli
