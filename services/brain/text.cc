#include "services/brain/text.h"

#include <algorithm>
#include <cctype>
#include <cstdlib>

namespace behact::brain {

bool IsValidUtf8(std::string_view s) {
  size_t i = 0;
  const size_t n = s.size();
  while (i < n) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      ++i;
      continue;
    }
    int len = 0;
    uint32_t cp = 0;
    if ((c & 0xE0) == 0xC0) {
      len = 2;
      cp = c & 0x1F;
    } else if ((c & 0xF0) == 0xE0) {
      len = 3;
      cp = c & 0x0F;
    } else if ((c & 0xF8) == 0xF0) {
      len = 4;
      cp = c & 0x07;
    } else {
      return false;
    }
    if (i + len > n) return false;
    for (int k = 1; k < len; ++k) {
      const unsigned char cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3F);
    }
    if ((len == 2 && cp < 0x80) || (len == 3 && cp < 0x800) || (len == 4 && cp < 0x10000)) return false;
    if (cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += len;
  }
  return true;
}

std::vector<std::string> Tokenize(std::string_view s) {
  std::vector<std::string> out;
  std::string cur;
  for (size_t i = 0; i < s.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c == '\'' && !cur.empty() && i + 1 < s.size() && std::isalpha(static_cast<unsigned char>(s[i + 1]))) {
      continue;  // "don't" -> "dont", "what's" -> "whats"
    }
    if ((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c >= 0x80) {
      cur.push_back(static_cast<char>(c));
    } else if (c >= 'A' && c <= 'Z') {
      cur.push_back(static_cast<char>(c - 'A' + 'a'));
    } else if (!cur.empty()) {
      out.push_back(std::move(cur));
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(std::move(cur));
  return out;
}

namespace {
bool EndsWith(std::string_view w, std::string_view suffix) {
  return w.size() >= suffix.size() && w.substr(w.size() - suffix.size()) == suffix;
}
}  // namespace

std::string Stem(std::string_view word) {
  std::string w(word);
  if (w.size() <= 3) return w;
  auto strip = [&](std::string_view suffix, std::string_view repl, size_t min_left) {
    if (EndsWith(w, suffix) && w.size() - suffix.size() >= min_left) {
      w.resize(w.size() - suffix.size());
      w.append(repl);
      return true;
    }
    return false;
  };
  if (strip("ies", "y", 2) || strip("sses", "ss", 2)) return w;
  if (EndsWith(w, "ss") || EndsWith(w, "us")) return w;
  if ((EndsWith(w, "shes") || EndsWith(w, "ches") || EndsWith(w, "xes")) && strip("es", "", 3)) return w;
  if (strip("s", "", 3)) return w;
  if (strip("ing", "", 3) || strip("ed", "", 3)) {
    // "stacking" -> "stack", "dropped" -> "drop", "placing" -> "plac"
    if (w.size() >= 3 && w[w.size() - 1] == w[w.size() - 2] && w.back() != 'l' && w.back() != 's') w.pop_back();
    return w;
  }
  if (strip("ly", "", 3)) return w;
  return w;
}

int EditDistance(std::string_view a, std::string_view b, int max_distance) {
  const int n = static_cast<int>(a.size()), m = static_cast<int>(b.size());
  if (std::abs(n - m) > max_distance) return max_distance + 1;
  constexpr int kMaxLen = 63;  // longer words: compare their prefixes (typo fixing only)
  const int nn = std::min(n, kMaxLen), mm = std::min(m, kMaxLen);
  // Three rolling rows on the stack (the transposition term needs two rows back).
  int rows[3][kMaxLen + 1];
  int* prev2 = rows[0];
  int* prev = rows[1];
  int* cur = rows[2];
  for (int j = 0; j <= mm; ++j) prev[j] = j;
  for (int i = 1; i <= nn; ++i) {
    cur[0] = i;
    int row_min = cur[0];
    for (int j = 1; j <= mm; ++j) {
      const int cost = a[i - 1] == b[j - 1] ? 0 : 1;
      int v = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1]) v = std::min(v, prev2[j - 2] + 1);
      cur[j] = v;
      row_min = std::min(row_min, v);
    }
    if (row_min > max_distance) return max_distance + 1;
    int* t = prev2;
    prev2 = prev;
    prev = cur;
    cur = t;
  }
  return prev[mm] > max_distance ? max_distance + 1 : prev[mm];
}

uint64_t Hash64(std::string_view s, uint64_t seed) {
  uint64_t h = 1469598103934665603ULL ^ (seed * 0x9E3779B97F4A7C15ULL);
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  // Final avalanche so that low bits are usable as bucket indices.
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdULL;
  h ^= h >> 33;
  return h;
}

std::string Join(const std::vector<std::string>& tokens, std::string_view sep) {
  std::string out;
  for (size_t i = 0; i < tokens.size(); ++i) {
    if (i) out.append(sep);
    out.append(tokens[i]);
  }
  return out;
}

}  // namespace behact::brain
