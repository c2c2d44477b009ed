#pragma once
/// Hand-written CPU kernels for inference steps that oneDNN runs far below the core's rate.
///
/// The refinement head's last convolution maps C channels (8 in the cpu preset) to one at every
/// voxel of the full-resolution grid. oneDNN 2.6 takes as long for it as for the C -> C
/// convolution before it, which has C times its FLOPs (2.4 ms against 2.5 ms on a 40^3 grid,
/// development VM, one thread). The kernel here keeps eight output voxels' sums in registers and
/// reads each input voxel's C channels as vectors: 0.6-0.8 ms for the same convolution.
///
/// No LibTorch here: the caller passes raw channels-last buffers (policy.cc).

#include <cstdint>

namespace behact::actor {

/// Whether Conv3x3x3ToOne can run here: a CPU with AVX2 and FMA, and C a multiple of 8.
bool Conv3x3x3ToOneSupported(int channels);

/// A 3x3x3 convolution with stride 1 and zero padding 1, from `channels` channels to one.
/// in: [B, X, Y, Z, channels] (channels last, contiguous); weight: [channels, 3, 3, 3] (a
/// PyTorch Conv3d weight [1, channels, 3, 3, 3]); out: [B, X, Y, Z]. Writes the output slices
/// s = b * X + x for s in [slice_begin, slice_end), so that threads can share a call.
/// Requires Conv3x3x3ToOneSupported(channels).
void Conv3x3x3ToOne(const float* in, int64_t batch, int X, int Y, int Z, int channels, const float* weight, float bias,
                    int64_t slice_begin, int64_t slice_end, float* out);

}  // namespace behact::actor
