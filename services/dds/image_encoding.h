#pragma once
/// sensor_msgs/Image encodings as ROS 2 drivers publish them, to and from the pipeline's
/// buffers: packed rgb8 colour (width * 3 bytes per row) and depth in metres (0 = no return).
///   colour: rgb8, bgr8, rgba8, bgra8 (alpha dropped), mono8 (grey copied to r, g and b);
///   depth:  16UC1 (millimetres, 0 = no return), 32FC1 (metres; NaN and +-Inf, REP 117's
///           "no valid reading", become 0).
/// Multi-byte depth honours `is_bigendian`; every image honours `step` (row padding). The one
/// home of these conversions: the bridge decodes, the simulator and the test arm encode.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "services/common/status.h"

namespace behact::dds {

/// Why an image was refused: the label of the drop counter (SampleDrops).
inline constexpr char kUnsupportedEncoding[] = "unsupported_encoding";
inline constexpr char kSizeMismatch[] = "size_mismatch";

/// The fields of a sensor_msgs/Image that decoding reads; `data` is borrowed.
struct ImageView {
  uint32_t width = 0, height = 0;
  std::string_view encoding;
  bool is_bigendian = false;
  uint32_t step = 0;
  const uint8_t* data = nullptr;
  size_t size = 0;  ///< bytes in `data`
};

/// A refused image: `reason` is kUnsupportedEncoding or kSizeMismatch, `detail` a sentence
/// naming the encoding or the sizes ("has encoding 'yuv422', which is not one of rgb8, ...").
struct ImageRefusal {
  std::string reason;
  std::string detail;
};

/// "rgb8, bgr8, rgba8, bgra8, mono8" and "16UC1, 32FC1".
const char* ColorEncodings();
const char* DepthEncodings();

/// Decodes a colour image into packed rgb8 (`*rgb` resized to width * height * 3). False with
/// `*refusal` filled for an encoding that is not a colour one or sizes that do not agree
/// (zero width or height, step below width * bytes per pixel, data length != step * height).
bool DecodeColorImage(const ImageView& image, std::vector<uint8_t>* rgb, ImageRefusal* refusal);
/// Decodes a depth image into metres (`*depth_m` resized to width * height). Refusals as above.
bool DecodeDepthImage(const ImageView& image, std::vector<float>* depth_m, ImageRefusal* refusal);

/// An encoded image: data rows of `step` bytes.
struct EncodedImage {
  uint32_t step = 0;
  bool is_bigendian = false;
  std::vector<uint8_t> data;
};

/// Encodes packed rgb8 (`width * height * 3` bytes) as `encoding` (mono8: rounded
/// 0.299 r + 0.587 g + 0.114 b). INVALID_ARGUMENT for another encoding or a buffer of the
/// wrong size.
StatusOr<EncodedImage> EncodeColorImage(const std::vector<uint8_t>& rgb, int width, int height,
                                        std::string_view encoding);
/// Encodes depth in metres as 16UC1 (rounded millimetres, clamped to 65535; 0, negative and
/// non-finite -> 0) or 32FC1, little- or big-endian.
StatusOr<EncodedImage> EncodeDepthImage(const std::vector<float>& depth_m, int width, int height,
                                        std::string_view encoding, bool big_endian = false);

}  // namespace behact::dds
