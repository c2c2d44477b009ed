#pragma once
/// Internal to services/actor: inference kernels of the perceiver network (LibTorch). Each computes
/// what its LibTorch module computes, in fewer passes or on more threads; with gradients enabled
/// (training) each takes the module itself, so that the backward pass is LibTorch's own
/// (PolicyTest.InferenceMatchesTheTrainingPath).

#include <cstdint>
#include <functional>

#include <torch/torch.h>

namespace behact::actor {

/// A 3-D convolution on oneDNN's kernel at every batch size when no gradient is needed.
torch::Tensor Conv3dForward(torch::nn::Conv3dImpl& m, const torch::Tensor& x);

/// Rows [0, rows) of an inference step split over LibTorch's intra-op threads: f(r0, r1) once per
/// part of at least `min_rows` rows; once over all rows on one thread, inside a RowParallel helper,
/// or for fewer than two parts' rows. f runs with gradients off.
void SplitRows(int64_t rows, const std::function<void(int64_t, int64_t)>& f, int64_t min_rows = 64);

/// m(x) in inference with x's rows split over the intra-op threads (SplitRows).
torch::Tensor RowsLinear(torch::nn::LinearImpl& m, const torch::Tensor& x);

/// A C -> 1 channel 3x3x3 convolution with padding 1 (the refinement head's last layer): the
/// hand-written kernel of conv_kernels.h where this CPU runs it, else Conv3dForward.
torch::Tensor Conv3dToOne(torch::nn::Conv3dImpl& m, const torch::Tensor& x);

/// A transposed convolution with kernel 2 and stride 2 (the refinement U-Net's upsampling) as one
/// matrix product, with a channels-last output; any other shape takes the module.
torch::Tensor UpConv2(torch::nn::ConvTranspose3dImpl& m, const torch::Tensor& x);

}  // namespace behact::actor
