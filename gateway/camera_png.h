#pragma once
/// PNG encoding of camera frames for the web client (OpenCV stays inside the .cc).

#include <cstdint>
#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::gateway {

/// Encodes row-major 8-bit RGB (width*height*3 bytes) as PNG bytes. INVALID_ARGUMENT on a
/// size mismatch.
StatusOr<std::string> EncodeRgbPng(const std::vector<uint8_t>& rgb, int width, int height);

}  // namespace behact::gateway
