// `behact report`: Table I (markdown, CSV, PNG) and the Fig. 3 curve from evaluation CSVs.
#include "tools/report_cli.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "services/charts/charts.h"
#include "services/common/cli.h"

namespace behact::tools {
namespace {
namespace fs = std::filesystem;

// The paper's row order.
const std::vector<std::string> kFamilies = {"Put in", "Move",   "Stack", "Cover", "Uncover", "Close",
                                            "Hit",    "Rotate", "Bring", "Push",  "Press"};

/// One CSV record; quoted fields may hold commas, doubled quotes and newlines.
bool ReadRecord(std::istream& in, std::vector<std::string>* out) {
  out->clear();
  std::string field;
  bool quoted = false, any = false;
  char ch;
  while (in.get(ch)) {
    any = true;
    if (quoted) {
      if (ch == '"') {
        if (in.peek() == '"')
          field += char(in.get());
        else
          quoted = false;
      } else {
        field += ch;
      }
    } else if (ch == '"') {
      quoted = true;
    } else if (ch == ',') {
      out->push_back(std::move(field));
      field.clear();
    } else if (ch == '\n') {
      break;
    } else if (ch != '\r') {
      field += ch;
    }
  }
  if (!any) return false;
  out->push_back(std::move(field));
  return true;
}

bool Truthy(const std::string& s) { return s == "1" || s == "true" || s == "True" || s == "yes"; }

struct Cell {
  int ok = 0, n = 0;
  void Add(bool s) { ok += s, ++n; }
  double rate() const { return n ? double(ok) / n : 0.0; }
};

struct PolicyResult {
  std::string name;
  std::map<std::string, Cell> seen, unseen, inexpressible;  // by task family
  Cell seen_all, unseen_all, inexpressible_all;
};

bool LoadPolicy(const fs::path& csv, PolicyResult* r, std::string* error) {
  std::ifstream in(csv);
  if (!in) return *error = "cannot read " + csv.string(), false;
  std::vector<std::string> row;
  if (!ReadRecord(in, &row)) return *error = csv.string() + ": empty", false;
  std::map<std::string, size_t> col;
  for (size_t i = 0; i < row.size(); ++i) col[row[i]] = i;
  for (const char* need : {"task_family", "seen", "expressible", "success"}) {
    if (!col.count(need)) return *error = csv.string() + ": no column '" + need + "'", false;
  }
  int line = 1;
  while (ReadRecord(in, &row)) {
    ++line;
    if (row.size() == 1 && row[0].empty()) continue;
    if (row.size() < col.size()) {
      *error = csv.string() + ":" + std::to_string(line) + ": " + std::to_string(row.size()) + " fields, header has " +
               std::to_string(col.size());
      return false;
    }
    const std::string fam = row[col["task_family"]];
    const bool seen = Truthy(row[col["seen"]]), expr = Truthy(row[col["expressible"]]);
    const bool ok = Truthy(row[col["success"]]);
    if (seen)
      r->seen[fam].Add(ok), r->seen_all.Add(ok);
    else if (expr)
      r->unseen[fam].Add(ok), r->unseen_all.Add(ok);
    else
      r->inexpressible[fam].Add(ok), r->inexpressible_all.Add(ok);
  }
  return true;
}

std::string Pct(const Cell& c) {
  if (c.n == 0) return "-";
  char b[32];
  std::snprintf(b, sizeof(b), "%.0f%% (%d/%d)", 100.0 * c.rate(), c.ok, c.n);
  return b;
}

std::string Get(const std::map<std::string, Cell>& m, const std::string& k, Cell* out) {
  auto it = m.find(k);
  *out = it == m.end() ? Cell{} : it->second;
  return Pct(*out);
}

void WriteMarkdown(const fs::path& path, const std::vector<PolicyResult>& rs) {
  std::ofstream md(path);
  md << "| Task |";
  for (auto& r : rs) md << ' ' << r.name << " seen | " << r.name << " unseen |";
  md << "\n|---|";
  for (size_t i = 0; i < rs.size(); ++i) md << "---|---|";
  md << '\n';
  for (const auto& fam : kFamilies) {
    md << "| " << fam << " |";
    for (auto& r : rs) {
      Cell c;
      md << ' ' << Get(r.seen, fam, &c) << " | " << Get(r.unseen, fam, &c) << " |";
    }
    md << '\n';
  }
  md << "| **Average** |";
  for (auto& r : rs) md << " **" << Pct(r.seen_all) << "** | **" << Pct(r.unseen_all) << "** |";
  md << "\n\nUnseen variations the behavior library cannot express (outside the unseen average):\n\n| Task |";
  for (auto& r : rs) md << ' ' << r.name << " |";
  md << "\n|---|";
  for (size_t i = 0; i < rs.size(); ++i) md << "---|";
  md << '\n';
  for (const auto& fam : kFamilies) {
    bool any = false;
    for (auto& r : rs) any = any || r.inexpressible.count(fam);
    if (!any) continue;
    md << "| " << fam << " |";
    for (auto& r : rs) {
      Cell c;
      md << ' ' << Get(r.inexpressible, fam, &c) << " |";
    }
    md << '\n';
  }
  md << "| **All** |";
  for (auto& r : rs) md << ' ' << Pct(r.inexpressible_all) << " |";
  md << '\n';
}

void WriteCsv(const fs::path& path, const std::vector<PolicyResult>& rs) {
  std::ofstream csv(path);
  csv << "task_family,policy,seen_success,seen_episodes,unseen_success,unseen_episodes,"
         "inexpressible_success,inexpressible_episodes\n";
  auto row = [&](const std::string& fam, const std::string& pol, const Cell& s, const Cell& u, const Cell& x) {
    csv << '"' << fam << "\"," << pol << ',' << s.rate() << ',' << s.n << ',' << u.rate() << ',' << u.n << ','
        << x.rate() << ',' << x.n << '\n';
  };
  for (const auto& fam : kFamilies) {
    for (auto& r : rs) {
      Cell s, u, x;
      Get(r.seen, fam, &s), Get(r.unseen, fam, &u), Get(r.inexpressible, fam, &x);
      row(fam, r.name, s, u, x);
    }
  }
  for (auto& r : rs) row("Average", r.name, r.seen_all, r.unseen_all, r.inexpressible_all);
}

/// Two panels (seen, unseen), families plus the average on x, one bar per policy.
bool WriteChart(const fs::path& path, const std::vector<PolicyResult>& rs, std::string* error) {
  charts::BarChart chart;
  chart.title = "Success per task family (BehAct Table I, simulation)";
  for (const PolicyResult& r : rs) chart.series_labels.push_back(r.name);
  for (int panel = 0; panel < 2; ++panel) {
    charts::BarPanel p;
    p.title = panel == 0 ? "seen commands" : "unseen commands (expressible)";
    for (size_t f = 0; f <= kFamilies.size(); ++f) {
      p.groups.push_back(f == kFamilies.size() ? "Average" : kFamilies[f]);
      p.emphasised.push_back(f == kFamilies.size());
    }
    for (const PolicyResult& r : rs) {
      std::vector<double> values;
      for (size_t f = 0; f <= kFamilies.size(); ++f) {
        Cell c;
        if (f == kFamilies.size())
          c = panel == 0 ? r.seen_all : r.unseen_all;
        else
          Get(panel == 0 ? r.seen : r.unseen, kFamilies[f], &c);
        values.push_back(c.n == 0 ? NAN : c.rate());
      }
      p.values.push_back(std::move(values));
    }
    chart.panels.push_back(std::move(p));
  }
  const Status s = charts::WriteBarChart(path.string(), chart);
  if (!s.ok()) *error = s.message();
  return s.ok();
}

/// Fig. 3 (success rate against training steps) and the data-size chart: a CSV whose first
/// column is x and whose other columns are success series (a column named `episodes` or ending
/// in `_episodes` is a count, not a series). One line per series, with a legend when several.
bool WriteCurve(const fs::path& csv, const fs::path& png, const std::string& title, const std::string& x_label,
                std::string* error) {
  std::ifstream in(csv);
  if (!in) return *error = "cannot read " + csv.string(), false;
  std::vector<std::string> header, row;
  if (!ReadRecord(in, &header) || header.size() < 2)
    return *error = csv.string() + ": no header with two columns", false;
  const auto is_count = [](const std::string& name) {
    return name == "episodes" || (name.size() > 9 && name.compare(name.size() - 9, 9, "_episodes") == 0);
  };
  std::vector<size_t> columns;
  for (size_t c = 1; c < header.size(); ++c)
    if (!is_count(header[c])) columns.push_back(c);
  if (columns.empty()) return *error = csv.string() + ": no success column", false;
  std::vector<std::vector<std::pair<double, double>>> series(columns.size());
  std::set<double> xs;  // the x values that carry at least one point, labelled once each
  const auto number = [&](const std::string& text, double* out) {
    try {
      size_t used = 0;
      *out = std::stod(text, &used);
      return used == text.size();
    } catch (const std::exception&) {
      return false;
    }
  };
  while (ReadRecord(in, &row)) {
    if (row.empty() || row[0].empty()) continue;
    double x;
    if (!number(row[0], &x)) return *error = csv.string() + ": bad number '" + row[0] + "'", false;
    for (size_t k = 0; k < columns.size(); ++k) {
      const size_t c = columns[k];
      if (c >= row.size() || row[c].empty()) continue;  // this series has no value at this x
      double y;
      if (!number(row[c], &y)) return *error = csv.string() + ": bad number '" + row[c] + "'", false;
      if (!(y >= 0.0 && y <= 1.0)) return *error = csv.string() + ": success '" + row[c] + "' is outside [0, 1]", false;
      series[k].emplace_back(x, y);
      xs.insert(x);
    }
  }
  if (xs.empty()) return *error = csv.string() + ": no points", false;
  charts::LineChart chart;
  chart.title = title;
  chart.x_label = x_label;
  for (size_t k = 0; k < series.size(); ++k) chart.series.push_back({header[columns[k]], std::move(series[k])});
  const Status s = charts::WriteLineChart(png.string(), chart);
  if (!s.ok()) *error = s.message();
  return s.ok();
}

}  // namespace

int ReportMain(int argc, char** argv) {
  std::string dir, curve, curve_out, curve_title = "Put in: success vs training steps (BehAct)";
  std::string curve_xlabel = "training steps";
  std::vector<std::string> policies = {"behact", "peract", "c2farm"};
  CLI::App app(
      "Reads DIR/<policy>_episodes.csv (written by `behact eval --out DIR`) and writes DIR/table1.md, "
      "DIR/table1.csv and DIR/table1.png.",
      "behact report");
  app.add_option("--dir", dir, "folder with the episode CSVs")->type_name("DIR")->required()->check(cli::NonEmpty());
  app.add_option("--policies", policies, "comma-separated, in column order (missing ones skipped)")
      ->type_name("LIST")
      ->delimiter(',')
      ->allow_extra_args(false)
      ->capture_default_str();
  app.add_option("--curve", curve,
                 "also chart a success CSV: x first (e.g. step), then one or more success columns in [0, 1] (columns "
                 "named episodes or *_episodes are counts) ...")
      ->type_name("FILE");
  app.add_option("--curve-out", curve_out, "... into this PNG (default DIR/fig3_put_in_curve.png)")->type_name("FILE");
  app.add_option("--curve-title", curve_title, "the chart's title")->type_name("TEXT")->capture_default_str();
  app.add_option("--curve-xlabel", curve_xlabel, "the x axis label")->type_name("TEXT")->capture_default_str();
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  std::vector<PolicyResult> rs;
  for (const auto& p : policies) {
    const fs::path csv = fs::path(dir) / (p + "_episodes.csv");
    if (!fs::exists(csv)) continue;
    PolicyResult r;
    r.name = p;
    std::string err;
    if (!LoadPolicy(csv, &r, &err)) {
      std::fprintf(stderr, "behact report: %s\n", err.c_str());
      return 1;
    }
    rs.push_back(std::move(r));
  }
  if (rs.empty() && curve.empty()) {
    std::fprintf(stderr, "behact report: no <policy>_episodes.csv in %s\n", dir.c_str());
    return 1;
  }
  if (!rs.empty()) {
    WriteMarkdown(fs::path(dir) / "table1.md", rs);
    WriteCsv(fs::path(dir) / "table1.csv", rs);
    std::string err;
    if (!WriteChart(fs::path(dir) / "table1.png", rs, &err)) {
      std::fprintf(stderr, "behact report: %s\n", err.c_str());
      return 1;
    }
    std::ifstream md(fs::path(dir) / "table1.md");
    std::printf("%s", std::string(std::istreambuf_iterator<char>(md), {}).c_str());
  }
  if (!curve.empty()) {
    if (curve_out.empty()) curve_out = (fs::path(dir) / "fig3_put_in_curve.png").string();
    std::string err;
    if (!WriteCurve(curve, curve_out, curve_title, curve_xlabel, &err)) {
      std::fprintf(stderr, "behact report: %s\n", err.c_str());
      return 1;
    }
    std::printf("wrote %s\n", curve_out.c_str());
  }
  return 0;
}

}  // namespace behact::tools
