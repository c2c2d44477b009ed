#pragma once
/// Text utilities of the brain: UTF-8 validation, tokenisation, a light English stemmer,
/// bounded edit distance and a stable string hash. Pure functions, thread-safe.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace behact::brain {

/// True when `s` is well-formed UTF-8 (no overlongs, no surrogates, <= U+10FFFF).
bool IsValidUtf8(std::string_view s);

/// Lower-cases ASCII letters and splits on anything that is not a letter, a digit or a
/// non-ASCII byte. Apostrophes are dropped inside words ("don't" -> "dont").
std::vector<std::string> Tokenize(std::string_view s);

/// A light suffix-stripping stemmer (plural, -ing, -ed, -ly); idempotent enough
/// for matching, not linguistics. Words of 3 letters or fewer are returned unchanged.
std::string Stem(std::string_view word);

/// Damerau-Levenshtein (optimal string alignment) distance, or max_distance + 1 when it
/// exceeds max_distance.
int EditDistance(std::string_view a, std::string_view b, int max_distance);

/// 64-bit FNV-1a hash with a seed, stable across runs and platforms.
uint64_t Hash64(std::string_view s, uint64_t seed = 0);

/// Joins tokens with single spaces.
std::string Join(const std::vector<std::string>& tokens, std::string_view sep = " ");

}  // namespace behact::brain
