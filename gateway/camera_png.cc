#include "gateway/camera_png.h"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace behact::gateway {

StatusOr<std::string> EncodeRgbPng(const std::vector<uint8_t>& rgb, int width, int height) {
  if (width <= 0 || height <= 0 || rgb.size() != static_cast<size_t>(width) * height * 3) {
    return InvalidArgumentError("camera frame: expected " + std::to_string(width) + "x" + std::to_string(height) +
                                "x3 bytes, got " + std::to_string(rgb.size()));
  }
  try {
    cv::Mat src(height, width, CV_8UC3, const_cast<uint8_t*>(rgb.data()));
    cv::Mat bgr;
    cv::cvtColor(src, bgr, cv::COLOR_RGB2BGR);
    std::vector<uchar> out;
    if (!cv::imencode(".png", bgr, out)) return InternalError("camera frame: PNG encoding failed");
    return std::string(out.begin(), out.end());
  } catch (const cv::Exception& e) {
    return InternalError(std::string("camera frame: ") + e.what());
  }
}

}  // namespace behact::gateway
