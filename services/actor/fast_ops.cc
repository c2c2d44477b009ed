// Inference kernels of the perceiver network (fast_ops.h).
#include "services/actor/fast_ops.h"

#include <ATen/ops/mkldnn_convolution.h>

#include "services/actor/conv_kernels.h"

namespace behact::actor {
namespace {

// Whether every entry of a Conv3d option (kernel size, stride, ...) is v.
bool AllAre(const torch::ExpandingArray<3>& a, int64_t v) {
  for (const int64_t e : *a) {
    if (e != v) return false;
  }
  return true;
}

}  // namespace

// A 3-D convolution that takes oneDNN's kernel at every batch size when no gradient is needed.
// LibTorch 1.13 sends a batch of one with few channels (N*C*D*H <= 20480, e.g. 8 channels on a
// 40^3 grid) to its native im2col kernel instead, which profile_actor measured at about twice the
// per-item cost of the batched oneDNN path; training (batch >= 2) takes oneDNN by itself.
torch::Tensor Conv3dForward(torch::nn::Conv3dImpl& m, const torch::Tensor& x) {
  if (torch::GradMode::is_enabled() || !at::hasMKLDNN() || !x.device().is_cpu() || x.scalar_type() != torch::kFloat ||
      !c10::holds_alternative<torch::ExpandingArray<3>>(m.options.padding())) {
    return m.forward(x);
  }
  const auto& pad = c10::get<torch::ExpandingArray<3>>(m.options.padding());
  const c10::optional<at::Tensor> bias = m.bias.defined() ? c10::optional<at::Tensor>(m.bias) : c10::nullopt;
  return at::mkldnn_convolution(x.contiguous(x.suggest_memory_format()), m.weight, bias, *pad, *m.options.stride(),
                                *m.options.dilation(), m.options.groups());
}

// Rows [0, rows) of an inference step split over LibTorch's intra-op threads, f(r0, r1) once per
// part of at least min_rows rows (64 by default: a matrix product's rows). One item's matrix
// products are single-threaded OpenBLAS calls (SetThreads), so without this the other cores idle
// through them. In a RowParallel helper (one intra-op thread), and for fewer than two parts' rows,
// f runs once over all of them.
void SplitRows(int64_t rows, const std::function<void(int64_t, int64_t)>& f, int64_t min_rows) {
  if (at::get_num_threads() > 1 && rows >= 2 * min_rows && !at::in_parallel_region()) {
    at::parallel_for(0, rows, min_rows, [&](int64_t r0, int64_t r1) {
      torch::NoGradGuard no_grad;  // grad mode is per thread, and the parts write into out= tensors
      f(r0, r1);
    });
  } else {
    f(0, rows);
  }
}

// m(x) in inference with x's rows split over the intra-op threads (SplitRows); training takes the
// module.
torch::Tensor RowsLinear(torch::nn::LinearImpl& m, const torch::Tensor& x) {
  if (torch::GradMode::is_enabled() || at::get_num_threads() <= 1) return m.forward(x);
  const auto rows = x.reshape({-1, x.size(-1)});
  auto out = torch::empty({rows.size(0), m.weight.size(0)}, x.options());
  const auto wt = m.weight.t();
  SplitRows(rows.size(0), [&](int64_t r0, int64_t r1) {
    auto part = out.narrow(0, r0, r1 - r0);
    if (m.bias.defined()) {
      at::addmm_out(part, m.bias, rows.narrow(0, r0, r1 - r0), wt);
    } else {
      at::mm_out(part, rows.narrow(0, r0, r1 - r0), wt);
    }
  });
  auto sizes = x.sizes().vec();
  sizes.back() = m.weight.size(0);
  return out.view(sizes);
}

// The refinement head's last convolution (C -> 1 channel, 3x3x3, padding 1) in inference: the
// hand-written kernel (conv_kernels.h) where this CPU runs it, its grid slices split over
// LibTorch's intra-op threads (SplitRows); otherwise, and in training, Conv3dForward.
torch::Tensor Conv3dToOne(torch::nn::Conv3dImpl& m, const torch::Tensor& x) {
  const auto& o = m.options;
  const int64_t C = x.size(1);
  const bool fits = !torch::GradMode::is_enabled() && x.device().is_cpu() && x.scalar_type() == torch::kFloat &&
                    x.dim() == 5 && o.out_channels() == 1 && o.groups() == 1 &&
                    c10::holds_alternative<torch::ExpandingArray<3>>(o.padding()) && AllAre(o.kernel_size(), 3) &&
                    AllAre(o.stride(), 1) && AllAre(o.dilation(), 1) &&
                    AllAre(c10::get<torch::ExpandingArray<3>>(o.padding()), 1) && Conv3x3x3ToOneSupported(int(C));
  if (!fits) return Conv3dForward(m, x);
  const int64_t B = x.size(0), X = x.size(2), Y = x.size(3), Z = x.size(4);
  const auto in = x.contiguous(at::MemoryFormat::ChannelsLast3d);
  const auto w = m.weight.contiguous();
  const float bias = m.bias.defined() ? m.bias.item<float>() : 0.f;
  auto out = torch::empty({B, 1, X, Y, Z}, x.options());
  const float* in_p = in.data_ptr<float>();
  const float* w_p = w.data_ptr<float>();
  float* out_p = out.data_ptr<float>();
  const auto slices = [&](int64_t s0, int64_t s1) {
    Conv3x3x3ToOne(in_p, B, int(X), int(Y), int(Z), int(C), w_p, bias, s0, s1, out_p);
  };
  SplitRows(B * X, slices, /*min_rows=*/1);
  return out;
}

// A transposed convolution with kernel 2 and stride 2 (the U-Net's upsampling) in inference: one
// matrix product per input voxel's 8 children, then a shuffle into a channels-last output, which
// the skip connection and the convolutions after it read without a reorder. LibTorch's own kernel
// (slow_conv_transpose3d) writes a contiguous output at about 1.4x the time. Training, and any
// other shape, take the module.
torch::Tensor UpConv2(torch::nn::ConvTranspose3dImpl& m, const torch::Tensor& x) {
  const auto& o = m.options;
  const bool fits = !torch::GradMode::is_enabled() && x.dim() == 5 && AllAre(o.kernel_size(), 2) &&
                    AllAre(o.stride(), 2) && c10::holds_alternative<torch::ExpandingArray<3>>(o.padding()) &&
                    AllAre(c10::get<torch::ExpandingArray<3>>(o.padding()), 0) && AllAre(o.output_padding(), 0) &&
                    AllAre(o.dilation(), 1) && o.groups() == 1;
  if (!fits) return m.forward(x);
  const int64_t B = x.size(0), Cin = x.size(1), D0 = x.size(2), D1 = x.size(3), D2 = x.size(4), Cout = m.weight.size(1);
  // weight [Cin, Cout, 2, 2, 2] -> [Cin, (a, b, c, Cout)]: child (a, b, c)'s Cout outputs side by side.
  const auto w = m.weight.permute({0, 2, 3, 4, 1}).reshape({Cin, 8 * Cout});
  const auto rows = x.permute({0, 2, 3, 4, 1}).reshape({B * D0 * D1 * D2, Cin});  // a view when x is channels-last
  const auto y = m.bias.defined() ? torch::addmm(m.bias.repeat({8}), rows, w) : torch::mm(rows, w);
  return y.view({B, D0, D1, D2, 2, 2, 2, Cout})
      .permute({0, 1, 4, 2, 5, 3, 6, 7})
      .reshape({B, 2 * D0, 2 * D1, 2 * D2, Cout})
      .permute({0, 4, 1, 2, 3});
}

}  // namespace behact::actor
