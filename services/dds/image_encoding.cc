#include "services/dds/image_encoding.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

namespace behact::dds {
namespace {

// Bytes per pixel of a colour encoding; 0 when it is not one.
int ColorBytes(std::string_view e) {
  if (e == "rgb8" || e == "bgr8") return 3;
  if (e == "rgba8" || e == "bgra8") return 4;
  if (e == "mono8") return 1;
  return 0;
}

int DepthBytes(std::string_view e) {
  if (e == "16UC1") return 2;
  if (e == "32FC1") return 4;
  return 0;
}

std::string Quoted(std::string_view s) {
  std::string out = "'";
  for (char c : s.substr(0, 64)) out += (c >= 0x20 && c < 0x7f) ? c : '?';
  if (s.size() > 64) out += "...";
  return out + "'";
}

bool Refuse(ImageRefusal* r, const char* reason, std::string detail) {
  if (r) *r = {reason, std::move(detail)};
  return false;
}

// Checks width, height, step and data length against `bpp` bytes per pixel.
bool CheckSize(const ImageView& m, int bpp, ImageRefusal* r) {
  const std::string enc(m.encoding);
  if (m.width == 0 || m.height == 0) {
    return Refuse(r, kSizeMismatch,
                  "is " + std::to_string(m.width) + "x" + std::to_string(m.height) + " (" + enc + "), an empty image");
  }
  const uint64_t row = uint64_t(m.width) * bpp;
  if (m.step < row) {
    return Refuse(r, kSizeMismatch,
                  "has step " + std::to_string(m.step) + " for width " + std::to_string(m.width) + " in " + enc +
                      " (at least " + std::to_string(row) + " bytes per row)");
  }
  const uint64_t want = uint64_t(m.step) * m.height;
  if (m.size != want) {
    return Refuse(r, kSizeMismatch,
                  "has " + std::to_string(m.size) + " bytes of data for " + std::to_string(m.height) +
                      " rows of step " + std::to_string(m.step) + " (" + std::to_string(want) + " expected)");
  }
  return true;
}

bool HostIsBigEndian() { return std::endian::native == std::endian::big; }

}  // namespace

const char* ColorEncodings() { return "rgb8, bgr8, rgba8, bgra8, mono8"; }
const char* DepthEncodings() { return "16UC1, 32FC1"; }

bool DecodeColorImage(const ImageView& m, std::vector<uint8_t>* rgb, ImageRefusal* refusal) {
  const int bpp = ColorBytes(m.encoding);
  if (bpp == 0) {
    std::string detail = "has encoding " + Quoted(m.encoding) + ", which is not one of " + ColorEncodings();
    if (DepthBytes(m.encoding) > 0) detail += " (a depth encoding on a colour topic)";
    return Refuse(refusal, kUnsupportedEncoding, std::move(detail));
  }
  if (!CheckSize(m, bpp, refusal)) return false;
  const size_t w = m.width, h = m.height;
  rgb->resize(w * h * 3);
  uint8_t* out = rgb->data();
  const bool bgr = m.encoding[0] == 'b';
  for (size_t v = 0; v < h; ++v) {
    const uint8_t* in = m.data + v * m.step;
    if (bpp == 3 && !bgr) {
      std::memcpy(out + v * w * 3, in, w * 3);
      continue;
    }
    uint8_t* o = out + v * w * 3;
    for (size_t u = 0; u < w; ++u, o += 3, in += bpp) {
      if (bpp == 1) {
        o[0] = o[1] = o[2] = in[0];
      } else if (bgr) {
        o[0] = in[2];
        o[1] = in[1];
        o[2] = in[0];
      } else {
        o[0] = in[0];
        o[1] = in[1];
        o[2] = in[2];
      }
    }
  }
  return true;
}

bool DecodeDepthImage(const ImageView& m, std::vector<float>* depth_m, ImageRefusal* refusal) {
  const int bpp = DepthBytes(m.encoding);
  if (bpp == 0) {
    std::string detail = "has encoding " + Quoted(m.encoding) + ", which is not one of " + DepthEncodings();
    if (ColorBytes(m.encoding) > 0) detail += " (a colour encoding on a depth topic)";
    return Refuse(refusal, kUnsupportedEncoding, std::move(detail));
  }
  if (!CheckSize(m, bpp, refusal)) return false;
  const size_t w = m.width, h = m.height;
  const bool swap = m.is_bigendian != HostIsBigEndian();
  depth_m->resize(w * h);
  float* out = depth_m->data();
  for (size_t v = 0; v < h; ++v) {
    const uint8_t* in = m.data + v * m.step;
    for (size_t u = 0; u < w; ++u, in += bpp) {
      if (bpp == 2) {
        uint16_t mm;
        std::memcpy(&mm, in, 2);
        if (swap) mm = static_cast<uint16_t>((mm >> 8) | (mm << 8));
        out[v * w + u] = static_cast<float>(mm) * 0.001f;
      } else {
        uint32_t bits;
        std::memcpy(&bits, in, 4);
        if (swap) bits = __builtin_bswap32(bits);
        float z;
        std::memcpy(&z, &bits, 4);
        out[v * w + u] = std::isfinite(z) && z > 0.f ? z : 0.f;
      }
    }
  }
  return true;
}

StatusOr<EncodedImage> EncodeColorImage(const std::vector<uint8_t>& rgb, int width, int height,
                                        std::string_view encoding) {
  const int bpp = ColorBytes(encoding);
  if (bpp == 0) {
    return InvalidArgumentError("colour encoding " + Quoted(encoding) + " is not one of " + ColorEncodings());
  }
  if (width <= 0 || height <= 0 || rgb.size() != size_t(width) * height * 3) {
    return InvalidArgumentError("the rgb buffer does not match " + std::to_string(width) + "x" +
                                std::to_string(height));
  }
  EncodedImage img;
  img.step = static_cast<uint32_t>(width * bpp);
  img.data.resize(size_t(img.step) * height);
  const bool bgr = encoding[0] == 'b';
  const size_t n = size_t(width) * height;
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* p = &rgb[i * 3];
    uint8_t* o = &img.data[i * bpp];
    if (bpp == 1) {
      o[0] = static_cast<uint8_t>(std::lround(0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2]));
      continue;
    }
    o[0] = bgr ? p[2] : p[0];
    o[1] = p[1];
    o[2] = bgr ? p[0] : p[2];
    if (bpp == 4) o[3] = 255;
  }
  return img;
}

StatusOr<EncodedImage> EncodeDepthImage(const std::vector<float>& depth_m, int width, int height,
                                        std::string_view encoding, bool big_endian) {
  const int bpp = DepthBytes(encoding);
  if (bpp == 0) {
    return InvalidArgumentError("depth encoding " + Quoted(encoding) + " is not one of " + DepthEncodings());
  }
  if (width <= 0 || height <= 0 || depth_m.size() != size_t(width) * height) {
    return InvalidArgumentError("the depth buffer does not match " + std::to_string(width) + "x" +
                                std::to_string(height));
  }
  EncodedImage img;
  img.step = static_cast<uint32_t>(width * bpp);
  img.is_bigendian = big_endian;
  img.data.resize(size_t(img.step) * height);
  const bool swap = big_endian != HostIsBigEndian();
  for (size_t i = 0; i < depth_m.size(); ++i) {
    const float z = depth_m[i];
    if (bpp == 2) {
      const double mm = std::isfinite(z) && z > 0.f ? std::min(65535.0, std::round(double(z) * 1000.0)) : 0.0;
      uint16_t v = static_cast<uint16_t>(mm);
      if (swap) v = static_cast<uint16_t>((v >> 8) | (v << 8));
      std::memcpy(&img.data[i * 2], &v, 2);
    } else {
      uint32_t bits;
      std::memcpy(&bits, &z, 4);
      if (swap) bits = __builtin_bswap32(bits);
      std::memcpy(&img.data[i * 4], &bits, 4);
    }
  }
  return img;
}

}  // namespace behact::dds
