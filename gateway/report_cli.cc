// `behact report`: Table I (markdown, CSV, PNG) and the Fig. 3 curve from evaluation CSVs.
#include "gateway/report_cli.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace behact::gateway {
namespace {
namespace fs = std::filesystem;

constexpr const char* kUsage = R"(usage: behact report --dir DIR [options]

Reads DIR/<policy>_episodes.csv (written by `behact eval --out DIR`) and writes
DIR/table1.md, DIR/table1.csv and DIR/table1.png.

  --dir DIR              folder with the episode CSVs (required)
  --policies LIST        comma-separated, in column order (default behact,peract,c2farm; missing ones skipped)
  --curve FILE           also chart a success CSV: x first (e.g. step), then one or more success
                         columns in [0, 1] (columns named episodes or *_episodes are counts) ...
  --curve-out FILE       ... into this PNG (default DIR/fig3_put_in_curve.png)
  --curve-title TEXT     the chart's title
  --curve-xlabel TEXT    the x axis label (default "training steps")
  --help                 this text
)";

// The paper's row order.
const std::vector<std::string> kFamilies = {"Put in", "Move", "Stack", "Cover", "Uncover", "Close",
                                            "Hit",    "Rotate", "Bring", "Push", "Press"};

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
        if (in.peek() == '"') field += char(in.get());
        else quoted = false;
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
    if (seen) r->seen[fam].Add(ok), r->seen_all.Add(ok);
    else if (expr) r->unseen[fam].Add(ok), r->unseen_all.Add(ok);
    else r->inexpressible[fam].Add(ok), r->inexpressible_all.Add(ok);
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

const cv::Scalar kColours[] = {cv::Scalar(180, 110, 30), cv::Scalar(40, 130, 230), cv::Scalar(60, 160, 60),
                               cv::Scalar(120, 60, 160)};

void Text(cv::Mat& img, const std::string& s, cv::Point p, double scale = 0.45, int thick = 1) {
  cv::putText(img, s, p, cv::FONT_HERSHEY_SIMPLEX, scale, cv::Scalar(20, 20, 20), thick, cv::LINE_AA);
}

/// Two panels (seen, unseen), families plus the average on x, one bar per policy.
bool WriteChart(const fs::path& path, const std::vector<PolicyResult>& rs) {
  const int panel_h = 300, top = 40, left = 50, group_w = 80, W = left + group_w * int(kFamilies.size() + 1) + 20;
  const int H = top + 2 * (panel_h + 70) + 10;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  Text(img, "Success per task family (BehAct Table I, simulation)", {left, 22}, 0.55, 1);
  for (size_t p = 0; p < rs.size(); ++p) {
    const int x = W - 110, y = 14 + 16 * int(p);
    cv::rectangle(img, {x, y - 9}, {x + 12, y + 1}, kColours[p % 4], cv::FILLED);
    Text(img, rs[p].name, {x + 18, y});
  }
  for (int panel = 0; panel < 2; ++panel) {
    const int y0 = top + panel * (panel_h + 70) + 20, y1 = y0 + panel_h;
    Text(img, panel == 0 ? "seen commands" : "unseen commands (expressible)", {left, y0 - 6}, 0.5);
    for (int g = 0; g <= 4; ++g) {
      const int y = y1 - panel_h * g / 4;
      cv::line(img, {left, y}, {W - 20, y}, cv::Scalar(225, 225, 225), 1);
      Text(img, std::to_string(25 * g) + "%", {4, y + 4}, 0.38);
    }
    const int bar_w = std::max(6, (group_w - 16) / int(std::max<size_t>(1, rs.size())));
    for (size_t f = 0; f <= kFamilies.size(); ++f) {
      const bool avg = f == kFamilies.size();
      const std::string fam = avg ? "Average" : kFamilies[f];
      const int gx = left + int(f) * group_w + 8;
      for (size_t p = 0; p < rs.size(); ++p) {
        Cell c;
        if (avg) c = panel == 0 ? rs[p].seen_all : rs[p].unseen_all;
        else Get(panel == 0 ? rs[p].seen : rs[p].unseen, fam, &c);
        if (c.n == 0) continue;
        const int h = int(panel_h * c.rate() + 0.5);
        cv::rectangle(img, {gx + int(p) * bar_w, y1 - std::max(h, 1)}, {gx + int(p + 1) * bar_w - 2, y1},
                      kColours[p % 4], cv::FILLED);
      }
      Text(img, fam, {gx, y1 + 16}, 0.38, avg ? 2 : 1);
    }
    cv::line(img, {left, y1}, {W - 20, y1}, cv::Scalar(0, 0, 0), 1);
  }
  return cv::imwrite(path.string(), img);
}

/// Fig. 3 (success rate against training steps) and the data-size chart: a CSV whose first
/// column is x and whose other columns are success series (a column named `episodes` or ending
/// in `_episodes` is a count, not a series). One line per series, with a legend when several.
bool WriteCurve(const fs::path& csv, const fs::path& png, const std::string& title, const std::string& x_label,
                std::string* error) {
  std::ifstream in(csv);
  if (!in) return *error = "cannot read " + csv.string(), false;
  std::vector<std::string> header, row;
  if (!ReadRecord(in, &header) || header.size() < 2) return *error = csv.string() + ": no header with two columns", false;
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
  const double xmax = std::max(1.0, *xs.rbegin());
  const int W = 640, H = 400, l = 60, r = 20, t = 40, b = 50;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  auto X = [&](double s) { return l + int((W - l - r) * s / xmax); };
  auto Y = [&](double v) { return H - b - int((H - t - b) * v); };
  for (int g = 0; g <= 4; ++g) {
    cv::line(img, {l, Y(g / 4.0)}, {W - r, Y(g / 4.0)}, cv::Scalar(225, 225, 225), 1);
    Text(img, std::to_string(25 * g) + "%", {8, Y(g / 4.0) + 4}, 0.4);
  }
  for (size_t k = 0; k < series.size(); ++k) {
    auto& pts = series[k];
    std::sort(pts.begin(), pts.end());
    const cv::Scalar colour = kColours[k % 4];
    for (size_t i = 1; i < pts.size(); ++i)
      cv::line(img, {X(pts[i - 1].first), Y(pts[i - 1].second)}, {X(pts[i].first), Y(pts[i].second)}, colour, 2,
               cv::LINE_AA);
    for (auto& p : pts) cv::circle(img, {X(p.first), Y(p.second)}, 4, colour, cv::FILLED);
    if (series.size() > 1) {
      const int ly = t + 8 + 18 * int(k);
      cv::rectangle(img, {W - r - 150, ly - 9}, {W - r - 138, ly + 1}, colour, cv::FILLED);
      Text(img, header[columns[k]], {W - r - 132, ly}, 0.4);
    }
  }
  for (double x : xs) Text(img, std::to_string(int(x)), {X(x) - 14, H - b + 18}, 0.38);
  cv::line(img, {l, H - b}, {W - r, H - b}, cv::Scalar(0, 0, 0), 1);
  Text(img, x_label, {W / 2 - 4 * int(x_label.size()), H - 12}, 0.45);
  Text(img, title, {l, 24}, 0.5);
  return cv::imwrite(png.string(), img) || (*error = "cannot write " + png.string(), false);
}

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) if (!item.empty()) out.push_back(item);
  return out;
}

}  // namespace

int ReportMain(int argc, char** argv) {
  std::string dir, curve, curve_out, curve_title = "Put in: success vs training steps (BehAct)";
  std::string curve_xlabel = "training steps";
  std::vector<std::string> policies = {"behact", "peract", "c2farm"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "behact report: %s needs a value\n", a.c_str());
        return nullptr;
      }
      return argv[++i];
    };
    const char* v = nullptr;
    if (a == "--help" || a == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--dir" || a == "--policies" || a == "--curve" || a == "--curve-out" || a == "--curve-title" ||
               a == "--curve-xlabel") {
      if (!(v = value())) return 2;
      if (a == "--dir") dir = v;
      else if (a == "--policies") policies = Split(v);
      else if (a == "--curve") curve = v;
      else if (a == "--curve-out") curve_out = v;
      else if (a == "--curve-xlabel") curve_xlabel = v;
      else curve_title = v;
    } else {
      std::fprintf(stderr, "behact report: unknown flag '%s'\n%s", a.c_str(), kUsage);
      return 2;
    }
  }
  if (dir.empty()) {
    std::fprintf(stderr, "behact report: --dir is required\n");
    return 2;
  }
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
    if (!WriteChart(fs::path(dir) / "table1.png", rs)) {
      std::fprintf(stderr, "behact report: cannot write %s/table1.png\n", dir.c_str());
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

}  // namespace behact::gateway
