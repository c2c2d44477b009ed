#include "services/dds/image_encoding.h"

#include <cmath>
#include <cstring>
#include <limits>

#include <gtest/gtest.h>

namespace behact::dds {
namespace {

constexpr int kW = 5, kH = 3;

std::vector<uint8_t> Rgb() {
  std::vector<uint8_t> rgb(kW * kH * 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<uint8_t>(i * 17 + 3);
  return rgb;
}

std::vector<float> Depth() {
  std::vector<float> d(kW * kH);
  for (size_t i = 0; i < d.size(); ++i) d[i] = 0.5f + 0.001f * static_cast<float>(i * 13);
  d[2] = 0.f;  // no return
  return d;
}

ImageView View(const EncodedImage& e, const char* encoding, int w = kW, int h = kH) {
  ImageView v;
  v.width = w;
  v.height = h;
  v.encoding = encoding;
  v.is_bigendian = e.is_bigendian;
  v.step = e.step;
  v.data = e.data.data();
  v.size = e.data.size();
  return v;
}

TEST(ImageEncodingTest, EveryColourEncodingDecodesToTheSameRgb) {
  const std::vector<uint8_t> rgb = Rgb();
  for (const char* enc : {"rgb8", "bgr8", "rgba8", "bgra8"}) {
    auto e = EncodeColorImage(rgb, kW, kH, enc);
    ASSERT_TRUE(e.ok()) << enc;
    std::vector<uint8_t> out;
    ImageRefusal why;
    ASSERT_TRUE(DecodeColorImage(View(*e, enc), &out, &why)) << enc << ": " << why.detail;
    EXPECT_EQ(out, rgb) << enc;
  }
  // bgr8 puts blue first on the wire.
  auto bgr = EncodeColorImage(rgb, kW, kH, "bgr8");
  EXPECT_EQ(bgr->data[0], rgb[2]);
  EXPECT_EQ(bgr->data[2], rgb[0]);
}

TEST(ImageEncodingTest, Mono8IsGreyInEveryChannel) {
  const std::vector<uint8_t> rgb = Rgb();
  auto e = EncodeColorImage(rgb, kW, kH, "mono8");
  ASSERT_TRUE(e.ok());
  ASSERT_EQ(e->step, uint32_t(kW));
  std::vector<uint8_t> out;
  ASSERT_TRUE(DecodeColorImage(View(*e, "mono8"), &out, nullptr));
  for (int i = 0; i < kW * kH; ++i) {
    const int grey =
        static_cast<int>(std::lround(0.299 * rgb[i * 3] + 0.587 * rgb[i * 3 + 1] + 0.114 * rgb[i * 3 + 2]));
    EXPECT_EQ(out[i * 3], grey);
    EXPECT_EQ(out[i * 3 + 1], grey);
    EXPECT_EQ(out[i * 3 + 2], grey);
  }
}

TEST(ImageEncodingTest, RowPaddingIsSkipped) {
  const std::vector<uint8_t> rgb = Rgb();
  auto e = EncodeColorImage(rgb, kW, kH, "bgr8");
  EncodedImage padded;
  padded.step = e->step + 3;
  padded.data.assign(size_t(padded.step) * kH, 0xab);
  for (int v = 0; v < kH; ++v) std::memcpy(&padded.data[v * padded.step], &e->data[v * e->step], e->step);
  std::vector<uint8_t> out;
  ASSERT_TRUE(DecodeColorImage(View(padded, "bgr8"), &out, nullptr));
  EXPECT_EQ(out, rgb);
}

TEST(ImageEncodingTest, DepthIn16UC1MillimetresAnd32FC1MetresBothByteOrders) {
  const std::vector<float> depth = Depth();
  for (const char* enc : {"16UC1", "32FC1"}) {
    for (bool big : {false, true}) {
      auto e = EncodeDepthImage(depth, kW, kH, enc, big);
      ASSERT_TRUE(e.ok());
      EXPECT_EQ(e->is_bigendian, big);
      std::vector<float> out;
      ImageRefusal why;
      ASSERT_TRUE(DecodeDepthImage(View(*e, enc), &out, &why)) << why.detail;
      ASSERT_EQ(out.size(), depth.size());
      for (size_t i = 0; i < depth.size(); ++i)
        EXPECT_NEAR(out[i], depth[i], 1e-6) << enc << " big=" << big << " " << i;
      EXPECT_EQ(out[2], 0.f);
    }
  }
  // 750 mm, little-endian on the wire: 0xee 0x02.
  auto mm = EncodeDepthImage(std::vector<float>{0.75f}, 1, 1, "16UC1");
  EXPECT_EQ(mm->data, (std::vector<uint8_t>{0xee, 0x02}));
  auto mm_be = EncodeDepthImage(std::vector<float>{0.75f}, 1, 1, "16UC1", true);
  EXPECT_EQ(mm_be->data, (std::vector<uint8_t>{0x02, 0xee}));
}

TEST(ImageEncodingTest, NonFiniteDepthIsNoReturn) {
  const std::vector<float> d = {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(), -1.f,
                                1.25f};
  auto e = EncodeDepthImage(d, 4, 1, "32FC1");
  std::vector<float> out;
  ASSERT_TRUE(DecodeDepthImage(View(*e, "32FC1", 4, 1), &out, nullptr));
  EXPECT_EQ(out, (std::vector<float>{0.f, 0.f, 0.f, 1.25f}));
}

TEST(ImageEncodingTest, UnknownAndMisplacedEncodingsAreRefusedByName) {
  EncodedImage raw;
  raw.step = kW * 2;
  raw.data.assign(raw.step * kH, 0);
  std::vector<uint8_t> rgb;
  std::vector<float> depth;
  ImageRefusal why;
  EXPECT_FALSE(DecodeColorImage(View(raw, "yuv422"), &rgb, &why));
  EXPECT_EQ(why.reason, kUnsupportedEncoding);
  EXPECT_EQ(why.detail, "has encoding 'yuv422', which is not one of rgb8, bgr8, rgba8, bgra8, mono8");
  EXPECT_FALSE(DecodeDepthImage(View(raw, "rgb8"), &depth, &why));
  EXPECT_EQ(why.reason, kUnsupportedEncoding);
  EXPECT_EQ(why.detail, "has encoding 'rgb8', which is not one of 16UC1, 32FC1 (a colour encoding on a depth topic)");
  EXPECT_FALSE(DecodeColorImage(View(raw, "16UC1"), &rgb, &why));
  EXPECT_EQ(why.detail,
            "has encoding '16UC1', which is not one of rgb8, bgr8, rgba8, bgra8, mono8 (a depth encoding on a colour "
            "topic)");
  EXPECT_FALSE(EncodeColorImage(Rgb(), kW, kH, "yuv422").ok());
  EXPECT_FALSE(EncodeDepthImage(Depth(), kW, kH, "8UC1").ok());
}

TEST(ImageEncodingTest, SizesThatDisagreeAreRefused) {
  auto e = EncodeColorImage(Rgb(), kW, kH, "rgb8");
  std::vector<uint8_t> out;
  ImageRefusal why;

  EncodedImage short_data = *e;
  short_data.data.pop_back();
  EXPECT_FALSE(DecodeColorImage(View(short_data, "rgb8"), &out, &why));
  EXPECT_EQ(why.reason, kSizeMismatch);
  EXPECT_EQ(why.detail, "has 44 bytes of data for 3 rows of step 15 (45 expected)");

  EncodedImage narrow = *e;
  narrow.step = kW * 3 - 1;
  EXPECT_FALSE(DecodeColorImage(View(narrow, "rgb8"), &out, &why));
  EXPECT_EQ(why.reason, kSizeMismatch);
  EXPECT_EQ(why.detail, "has step 14 for width 5 in rgb8 (at least 15 bytes per row)");

  EXPECT_FALSE(DecodeColorImage(View(*e, "rgb8", 0, kH), &out, &why));
  EXPECT_EQ(why.reason, kSizeMismatch);

  // A huge claimed size with little data is refused without reading past the buffer.
  ImageView huge = View(*e, "rgba8", 1 << 30, 1 << 30);
  huge.step = 0xffffffffu;
  EXPECT_FALSE(DecodeColorImage(huge, &out, &why));
  EXPECT_EQ(why.reason, kSizeMismatch);
}

}  // namespace
}  // namespace behact::dds
