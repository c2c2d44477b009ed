// Fuzzes the DDS image decoders (services/dds/image_encoding.h) with the fields of a
// sensor_msgs/Image as a remote publisher controls them: width, height, step, encoding,
// is_bigendian and the data bytes.
//
// Input: byte 0 = flags (bit 0: depth, else colour; bit 1: is_bigendian; bit 2: the sizes are
// derived from the data length so that most inputs reach the pixel loops, else taken as given;
// bits 3-7: an encoding index, 0-6 the known ones, larger: a string read from the input), then
// little-endian uint32 width, height, step, then the data.

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "services/dds/image_encoding.h"

namespace {

constexpr const char* kEncodings[] = {"rgb8", "bgr8", "rgba8", "bgra8", "mono8", "16UC1", "32FC1"};
constexpr int kBytesPerPixel[] = {3, 3, 4, 4, 1, 2, 4};
constexpr int kKnown = 7;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using behact::dds::ImageView;
  behact::fuzz::ByteReader in(data, size);
  const uint8_t flags = in.Take<uint8_t>();
  const bool depth = flags & 1;
  const int index = flags >> 3;
  std::string encoding = index < kKnown ? kEncodings[index] : std::string(in.TakeString(32));
  ImageView image;
  image.encoding = encoding;
  image.is_bigendian = flags & 2;
  image.width = in.Take<uint32_t>();
  image.height = in.Take<uint32_t>();
  image.step = in.Take<uint32_t>();
  image.data = in.rest();
  image.size = in.rest_size();
  if ((flags & 4) && index < kKnown) {
    // A consistent header for the data given: small width, padding below 8 bytes per row.
    const uint32_t bpp = kBytesPerPixel[index];
    image.width = image.width % 64 + 1;
    image.step = image.width * bpp + image.step % 8;
    image.height = static_cast<uint32_t>(image.size / image.step);
    image.size = size_t(image.step) * image.height;
  }
  behact::dds::ImageRefusal refusal;
  if (depth) {
    std::vector<float> depth_m;
    if (behact::dds::DecodeDepthImage(image, &depth_m, &refusal)) {
      if (depth_m.size() != size_t(image.width) * image.height) __builtin_trap();
      for (float z : depth_m) {
        if (!(z >= 0.f) || std::isinf(z)) __builtin_trap();  // 0 = no return; never NaN, inf or negative
      }
    } else if (refusal.reason.empty() || refusal.detail.empty()) {
      __builtin_trap();
    }
  } else {
    std::vector<uint8_t> rgb;
    if (behact::dds::DecodeColorImage(image, &rgb, &refusal)) {
      if (rgb.size() != size_t(image.width) * image.height * 3) __builtin_trap();
    } else if (refusal.reason.empty() || refusal.detail.empty()) {
      __builtin_trap();
    }
  }
  return 0;
}
