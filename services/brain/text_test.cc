#include "services/brain/text.h"

#include <gtest/gtest.h>

namespace behact::brain {
namespace {

TEST(TextTest, Utf8Validation) {
  EXPECT_TRUE(IsValidUtf8("put the poker in the box"));
  EXPECT_TRUE(IsValidUtf8("caf\xc3\xa9"));
  EXPECT_FALSE(IsValidUtf8("\xff\xfe"));
  EXPECT_FALSE(IsValidUtf8("\xc0\xaf"));      // overlong '/'
  EXPECT_FALSE(IsValidUtf8("\xed\xa0\x80"));  // surrogate
  EXPECT_FALSE(IsValidUtf8("abc\xe2\x82"));   // truncated
}

TEST(TextTest, TokenizeLowersAndSplits) {
  EXPECT_EQ(Tokenize("Could you drop the Deck-of-cards, please?"),
            (std::vector<std::string>{"could", "you", "drop", "the", "deck", "of", "cards", "please"}));
  EXPECT_EQ(Tokenize("don't"), (std::vector<std::string>{"dont"}));
}

TEST(TextTest, StemStripsCommonSuffixes) {
  EXPECT_EQ(Stem("blocks"), "block");
  EXPECT_EQ(Stem("stacking"), "stack");
  EXPECT_EQ(Stem("dropped"), "drop");
  EXPECT_EQ(Stem("leftwards"), "leftward");
  EXPECT_EQ(Stem("forward"), "forward");
  EXPECT_EQ(Stem("boxes"), "box");
  EXPECT_EQ(Stem("nuts"), "nut");
  EXPECT_EQ(Stem("press"), "press");
  EXPECT_EQ(Stem("oil"), "oil");
}

TEST(TextTest, EditDistanceIsBounded) {
  EXPECT_EQ(EditDistance("poker", "pokr", 2), 1);
  EXPECT_EQ(EditDistance("bowl", "bwol", 2), 1);  // transposition
  EXPECT_EQ(EditDistance("poker", "bowl", 2), 3);
  EXPECT_EQ(Hash64("a"), Hash64("a"));
  EXPECT_NE(Hash64("a"), Hash64("b"));
}

}  // namespace
}  // namespace behact::brain
