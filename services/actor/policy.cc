// The actor's network, text encoders, checkpoints and batched prediction (LibTorch).
#include <fcntl.h>
#include <malloc.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <algorithm>
#include <atomic>
#include <set>
#include <sstream>

#include <ATen/ops/mkldnn_convolution.h>

#include "services/actor/conv_kernels.h"
#include "services/actor/model_internal.h"
#include "services/common/config.h"

extern "C" void openblas_set_num_threads(int) __attribute__((weak));

namespace behact::actor {
namespace {

using Clock = std::chrono::steady_clock;
double MsSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }
// Policy::SetThreads's count: the cores a batched Predict spreads its rows over.
std::atomic<int> g_forward_threads{1};
// Chunks of a batch per thread: more than one, so that a thread the kernel pre-empts for a while
// (gRPC's threads share the cores) leaves its next chunk to the other. 1, 2 and 4 measured alike
// in bench_actor (session 14).
constexpr int kPiecesPerThread = 2;

constexpr char kMagic[] = "BEHACT-ACTOR-CKPT/1\n";
// tool_offsets: each voxel's offset from the tool tip (x, y, z) and the vertical line through it.
constexpr int kOffsetChannels = 4;
constexpr int kOffsetQHidden = 16;  // tool_offsets_q: the second Q map's per-voxel MLP width
// tool_prior: the head's six outputs, times kPriorGain, are the Gaussian's mean and the log of its
// per-axis sharpness (inverse width, per normalised unit; a voxel of the 40^3 grid is 0.05) less
// kPriorInitLogSharpness. The sharpness starts at 0.1 (a width of five times the bounds: flat)
// and is capped at about 1/7 voxel. The gain lets Adam's steps of about the learning rate carry
// the mean across the bounds and the width down to a voxel within a few thousand steps. One gain
// for both: with the means' gain at 1 (a first run, session 8) the widths of "move left / right"
// grew flat before their means had moved.
constexpr double kPriorGain = 4.0;
constexpr double kPriorInitLogSharpness = -2.3;
constexpr double kPriorMaxLogSharpness = 5.0;
// The mean and sharpness of a prior head's outputs (tool_prior, object_prior).
std::pair<torch::Tensor, torch::Tensor> PriorGaussian(torch::nn::Linear& head, const torch::Tensor& lang_pooled) {
  const auto p = head(lang_pooled) * kPriorGain;  // [B, 6]
  auto sharpness = torch::exp((p.narrow(1, 3, 3) + kPriorInitLogSharpness).clamp_max(kPriorMaxLogSharpness));
  return {p.narrow(1, 0, 3), sharpness};
}
// Log-density up to a constant at each voxel of a Gaussian with per-axis sharpness: rel [B, N, 3],
// mean and sharpness [B, 3] -> [B, N].
torch::Tensor GaussianLogDensity(const torch::Tensor& rel, const torch::Tensor& mean, const torch::Tensor& sharpness) {
  return ((rel - mean.unsqueeze(1)) * sharpness.unsqueeze(1)).square().sum(-1) * -0.5;
}

uint64_t Fnv1a(const std::string& s, uint64_t h = 1469598103934665603ull) {
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

void PutU64(std::string* out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(char((v >> (8 * i)) & 0xff));
}
bool GetU64(const std::string& s, size_t* pos, uint64_t* v) {
  if (*pos + 8 > s.size()) return false;
  *v = 0;
  for (int i = 0; i < 8; ++i) *v |= uint64_t(static_cast<unsigned char>(s[*pos + i])) << (8 * i);
  *pos += 8;
  return true;
}

}  // namespace

// ---------------------------------------------------------------- text encoders

TokenTextEncoder::TokenTextEncoder(std::vector<std::string> vocab, int tokens, int dim, bool closed)
    : vocab_(std::move(vocab)), tokens_(tokens), dim_(dim), closed_(closed) {
  for (size_t i = 0; i < vocab_.size(); ++i) ids_[vocab_[i]] = int64_t(i) + 2;
}

std::vector<std::string> TokenTextEncoder::Words(const std::string& text) {
  std::vector<std::string> words;
  std::string cur;
  for (char ch : text) {
    if (std::isalnum(static_cast<unsigned char>(ch))) {
      cur.push_back(char(std::tolower(static_cast<unsigned char>(ch))));
    } else if (!cur.empty()) {
      words.push_back(cur), cur.clear();
    }
  }
  if (!cur.empty()) words.push_back(cur);
  return words;
}

std::vector<std::string> TokenTextEncoder::BuildVocab(const std::vector<std::string>& texts) {
  std::set<std::string> s;
  for (const auto& t : texts)
    for (auto& w : Words(t)) s.insert(w);
  return {s.begin(), s.end()};
}

StatusOr<torch::Tensor> TokenTextEncoder::Encode(const std::string& text) {
  const auto words = Words(text);
  if (words.empty()) return InvalidArgumentError("empty instruction");
  if (int(words.size()) > tokens_) {
    return InvalidArgumentError("instruction '" + text + "' has " + std::to_string(words.size()) +
                                " words; the encoder takes at most " + std::to_string(tokens_));
  }
  auto ids = torch::zeros({tokens_}, torch::kInt64);
  auto* p = ids.data_ptr<int64_t>();
  for (size_t i = 0; i < words.size(); ++i) {
    auto it = ids_.find(words[i]);
    if (it == ids_.end()) {
      if (closed_) {
        return InvalidArgumentError("unknown word '" + words[i] + "' in instruction '" + text +
                                    "' (closed vocabulary of " + std::to_string(vocab_.size()) + " words)");
      }
      p[i] = 1;
    } else {
      p[i] = it->second;
    }
  }
  return ids;
}

nlohmann::json TokenTextEncoder::ToJson() const {
  return {{"type", "token"}, {"vocab", vocab_}, {"tokens", tokens_}, {"dim", dim_}, {"closed", closed_}};
}

StatusOr<std::unique_ptr<TorchScriptTextEncoder>> TorchScriptTextEncoder::Load(const std::string& path, int tokens,
                                                                                int dim) {
  std::unique_ptr<TorchScriptTextEncoder> e(new TorchScriptTextEncoder());
  e->path_ = path;
  e->tokens_ = tokens;
  e->dim_ = dim;
  if (!std::filesystem::exists(path)) return NotFoundError("text encoder not found: " + path);
  try {
    e->module_ = torch::jit::load(path);
    e->module_.eval();
  } catch (const std::exception& ex) {
    return InvalidArgumentError("cannot load TorchScript text encoder " + path + ": " + ex.what());
  }
  // Probe once so that a module with the wrong signature or shape fails at load, not at serve time.
  auto probe = e->Encode("probe");
  if (!probe.ok()) return probe.status();
  e->cache_.clear();
  return e;
}

StatusOr<torch::Tensor> TorchScriptTextEncoder::Encode(const std::string& text) {
  if (text.empty()) return InvalidArgumentError("empty instruction");
  auto it = cache_.find(text);
  if (it != cache_.end()) return it->second;
  try {
    torch::NoGradGuard no_grad;
    c10::List<std::string> texts;
    texts.push_back(text);
    torch::Tensor out = module_.forward({texts}).toTensor();
    if (out.dim() != 3 || out.size(0) != 1 || out.size(1) != tokens_ || out.size(2) != dim_) {
      return InvalidArgumentError("TorchScript text encoder " + path_ + " returned shape " +
                                  c10::str(out.sizes()) + ", expected [1, " + std::to_string(tokens_) + ", " +
                                  std::to_string(dim_) + "]");
    }
    torch::Tensor t = out[0].to(torch::kFloat32).contiguous();
    if (cache_.size() > 4096) cache_.clear();
    cache_[text] = t;
    return t;
  } catch (const std::exception& ex) {
    return InvalidArgumentError("TorchScript text encoder failed on '" + text + "': " + ex.what());
  }
}

nlohmann::json TorchScriptTextEncoder::ToJson() const {
  return {{"type", "torchscript"}, {"path", path_}, {"tokens", tokens_}, {"dim", dim_}};
}

StatusOr<std::unique_ptr<TextEncoder>> MakeTextEncoder(const ActorConfig& c, const std::vector<std::string>& vocab) {
  if (c.text.type == "torchscript") {
    BEHACT_ASSIGN_OR_RETURN(auto e, TorchScriptTextEncoder::Load(ResolveProjectPath(c.text.path), c.text.tokens, c.text.dim));
    return std::unique_ptr<TextEncoder>(std::move(e));
  }
  return std::unique_ptr<TextEncoder>(
      std::make_unique<TokenTextEncoder>(vocab, c.text.tokens, c.text.dim, c.text.unknown_words == "error"));
}

// ---------------------------------------------------------------- network

namespace {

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
void SplitRows(int64_t rows, const std::function<void(int64_t, int64_t)>& f, int64_t min_rows = 64) {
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

// Whether every entry of a Conv3d option (kernel size, stride, ...) is v.
bool AllAre(const torch::ExpandingArray<3>& a, int64_t v) {
  for (const int64_t e : *a) {
    if (e != v) return false;
  }
  return true;
}

// The refinement head's last convolution (C -> 1 channel, 3x3x3, padding 1) in inference: the
// hand-written kernel (conv_kernels.h) where this CPU runs it, its grid slices split over
// LibTorch's intra-op threads (SplitRows); otherwise, and in training, Conv3dForward.
torch::Tensor Conv3dToOne(torch::nn::Conv3dImpl& m, const torch::Tensor& x) {
  const auto& o = m.options;
  const int64_t C = x.size(1);
  const bool fits = !torch::GradMode::is_enabled() && x.device().is_cpu() && x.scalar_type() == torch::kFloat &&
                    x.dim() == 5 && o.out_channels() == 1 && o.groups() == 1 &&
                    c10::holds_alternative<torch::ExpandingArray<3>>(o.padding()) &&
                    AllAre(o.kernel_size(), 3) && AllAre(o.stride(), 1) && AllAre(o.dilation(), 1) &&
                    AllAre(c10::get<torch::ExpandingArray<3>>(o.padding()), 1) &&
                    Conv3x3x3ToOneSupported(int(C));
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

}  // namespace

AttentionImpl::AttentionImpl(int q_dim, int kv_dim, int inner, int heads_, bool self)
    : heads(heads_), self_attention(self) {
  nq = register_module("nq", torch::nn::LayerNorm(torch::nn::LayerNormOptions({q_dim})));
  if (!self) nkv = register_module("nkv", torch::nn::LayerNorm(torch::nn::LayerNormOptions({kv_dim})));
  q = register_module("q", torch::nn::Linear(torch::nn::LinearOptions(q_dim, inner).bias(false)));
  k = register_module("k", torch::nn::Linear(torch::nn::LinearOptions(kv_dim, inner).bias(false)));
  v = register_module("v", torch::nn::Linear(torch::nn::LinearOptions(kv_dim, inner).bias(false)));
  o = register_module("o", torch::nn::Linear(inner, q_dim));
}

torch::Tensor AttentionImpl::forward(const torch::Tensor& xq, const torch::Tensor& xkv) {
  const auto qn = nq(xq);
  const auto kvn = self_attention ? qn : nkv(xkv);
  const int64_t B = xq.size(0), Lq = xq.size(1), Lk = kvn.size(1);
  auto Q = RowsLinear(*q, qn), K = RowsLinear(*k, kvn), V = RowsLinear(*v, kvn);
  const int64_t inner = Q.size(2), dh = inner / heads;
  Q = Q.view({B, Lq, heads, dh}).transpose(1, 2);
  K = K.view({B, Lk, heads, dh}).transpose(1, 2);
  V = V.view({B, Lk, heads, dh}).transpose(1, 2);
  auto att = torch::softmax(torch::matmul(Q, K.transpose(-2, -1)) * (1.0 / std::sqrt(double(dh))), -1);
  auto out = torch::matmul(att, V).transpose(1, 2).reshape({B, Lq, inner});
  return xq + RowsLinear(*o, out);
}

FeedForwardImpl::FeedForwardImpl(int dim, int mult) {
  norm = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({dim})));
  in = register_module("proj_in", torch::nn::Linear(dim, 2 * mult * dim));
  out = register_module("proj_out", torch::nn::Linear(mult * dim, dim));
}

torch::Tensor FeedForwardImpl::forward(const torch::Tensor& x) {
  auto h = RowsLinear(*in, norm(x)).chunk(2, -1);
  return x + RowsLinear(*out, h[0] * torch::gelu(h[1]));
}

ActorNetImpl::ActorNetImpl(const ActorConfig& cfg, int tt, int td, int vocab, int bins)
    : c(cfg), text_tokens(tt), text_dim(td), rotation_bins(bins) {
  const int p3 = c.patch * c.patch * c.patch;
  const int E = c.token_dim(), T = c.tokens_per_axis() * c.tokens_per_axis() * c.tokens_per_axis();
  const int gated = c.offsets_outside_stem() ? kOffsetChannels : 0;
  stem = register_module("stem", torch::nn::Linear(kVoxelFeatures + c.tool_channels() - gated, c.stem_channels));
  if (c.tool_offsets_gate) {
    stem_offsets = register_module("stem_offsets", torch::nn::Linear(kOffsetChannels, c.stem_channels));
    offsets_gate = register_module("offsets_gate", torch::nn::Linear(E, c.stem_channels));
  }
  if (c.tool_offsets_q) {
    q_rel1 = register_module("q_rel1", torch::nn::Linear(kOffsetChannels + c.refine_channels, kOffsetQHidden));
    q_rel2 = register_module("q_rel2", torch::nn::Linear(kOffsetQHidden, 1));
    q_mix = register_module("q_mix", torch::nn::Linear(E, 1));
  }
  if (c.tool_prior) {
    tool_prior = register_module("tool_prior", torch::nn::Linear(E, 6));
    torch::NoGradGuard no_grad;
    tool_prior->weight.zero_();
    tool_prior->bias.zero_();
  }
  if (c.object_prior) {
    object_prior = register_module("object_prior", torch::nn::Linear(E, 6));
    const int R = c.refine_channels;
    if (c.object_map_from_stem()) {
      object_readout = register_module("object_readout", torch::nn::Linear(E, c.stem_channels));
    } else {
      object_map = register_module("object_map", torch::nn::Linear(R, 1));
    }
    torch::nn::Linear& map = c.object_map_from_stem() ? object_readout : object_map;
    torch::NoGradGuard no_grad;
    for (auto* t : {&object_prior->weight, &object_prior->bias, &map->weight, &map->bias}) t->zero_();
  }
  patch = register_module("patch", torch::nn::Linear(p3 * c.stem_channels, c.patch_dim));
  proprio = register_module("proprio", torch::nn::Linear(c.proprio_inputs(), c.proprio_dim));
  if (c.tool_state || c.object_prior) {
    // Voxel centres in the proprio vector's normalised coordinates ([-1, 1] over the bounds),
    // flat order (x slowest), for the tool-tip channel and the object prior's anchor. Not a
    // parameter: rebuilt on load.
    const int64_t D = c.grid_dims;
    auto idx = (torch::arange(D, torch::kFloat) + 0.5) * (2.0 / double(D)) - 1.0;
    auto g = torch::meshgrid({idx, idx, idx}, "ij");
    voxel_centres = torch::stack({g[0], g[1], g[2]}, -1).reshape({D * D * D, 3});
    voxel_axis = idx;
  }
  if (vocab > 0) {
    lang_embed = register_module("lang_embed", torch::nn::Embedding(vocab, text_dim));
    lang_pos = register_parameter("lang_pos", torch::randn({text_tokens, text_dim}) * 0.02);
  }
  lang_proj = register_module("lang_proj", torch::nn::Linear(text_dim, E));
  lang_tile = register_module("lang_tile", torch::nn::Linear(E, E));
  pos = register_parameter("pos", torch::randn({text_tokens + T, E}) * 0.02);
  latents = register_parameter("latents", torch::randn({c.num_latents, c.latent_dim}) * 0.02);
  enc_cross = register_module("enc_cross", Attention(c.latent_dim, E, c.latent_dim, 1, false));
  enc_ff = register_module("enc_ff", FeedForward(c.latent_dim));
  self_attn = register_module("self_attn", torch::nn::ModuleList());
  self_ff = register_module("self_ff", torch::nn::ModuleList());
  for (int i = 0; i < c.depth; ++i) {
    self_attn->push_back(Attention(c.latent_dim, c.latent_dim, c.latent_dim, c.heads, true));
    self_ff->push_back(FeedForward(c.latent_dim));
  }
  dec_cross = register_module("dec_cross", Attention(E, c.latent_dim, c.latent_dim, 1, false));
  up = register_module("up", torch::nn::Linear(E, p3 * c.up_channels));
  if (c.film) film = register_module("film", torch::nn::Linear(E, 2 * c.stem_channels));
  const int R = c.refine_channels;
  int head_in = E + c.latent_dim + (c.tool_state ? c.proprio_dim : 0);
  if (R > 0) {
    mix = register_module("mix", torch::nn::Linear(c.up_channels + c.stem_channels, R));
    refine1 = register_module("refine1", torch::nn::Conv3d(torch::nn::Conv3dOptions(R, R, 3).padding(1)));
    refine2 = register_module("refine2", torch::nn::Conv3d(torch::nn::Conv3dOptions(R, 1, 3).padding(1)));
    if (c.refine_levels > 0) {
      down = register_module("down", torch::nn::ModuleList());
      up_convs = register_module("up_convs", torch::nn::ModuleList());
      for (int l = 0; l < c.refine_levels; ++l) {
        const int cin = R << l, cout = R << (l + 1);
        down->push_back(torch::nn::Conv3d(torch::nn::Conv3dOptions(cin, cout, 3).stride(2).padding(1)));
        up_convs->push_back(torch::nn::ConvTranspose3d(torch::nn::ConvTranspose3dOptions(cout, cin, 2).stride(2)));
      }
      const int cb = R << c.refine_levels;
      bottom = register_module("bottom", torch::nn::Conv3d(torch::nn::Conv3dOptions(cb, cb, 3).padding(1)));
      bottom_film = register_module("bottom_film", torch::nn::Linear(E, 2 * cb));
    }
    head_in += E + R;
  } else {
    trans_up = register_module("trans_up", torch::nn::Linear(c.up_channels, 1));
    trans_skip = register_module("trans_skip", torch::nn::Linear(torch::nn::LinearOptions(c.stem_channels, 1).bias(false)));
  }
  head1 = register_module("head1", torch::nn::Linear(head_in, c.head_hidden));
  head2 = register_module("head2", torch::nn::Linear(c.head_hidden, 3 * bins + 2));
}

NetOutput ActorNetImpl::forward(const torch::Tensor& voxels, const torch::Tensor& proprio_in, const torch::Tensor& text,
                                const torch::Tensor& at_voxel) {
  const int64_t B = voxels.size(0), D = c.grid_dims, p = c.patch, t = c.tokens_per_axis(), T = t * t * t;
  const int64_t N = D * D * D, p3 = p * p * p;
  // Inference computes some per-voxel steps in fewer passes over the voxels (the same network;
  // InferenceMatchesTheTrainingPath). Training keeps the plain form, whose backward LibTorch
  // derives. Without tool_offsets no step needs each voxel's offset from the tool, and the
  // Gaussians over the grid (the tool-tip channel, the priors) are built from per-axis terms.
  const bool inference = !torch::GradMode::is_enabled(), per_axis = inference && !c.tool_offsets;
  torch::Tensor in = voxels, offsets;  // offsets: [B, N, 4] when outside the stem
  torch::Tensor rel;                   // tool_state: [B, N, 3] each voxel centre minus the tool tip
  if (c.tool_state) {
    // The tool-tip channel: a Gaussian (sigma 1.5 voxels) around the tool position; with
    // tool_offsets also each voxel's offset from it and the vertical line through it.
    const double sigma = 1.5 * 2.0 / double(D), k = -0.5 / (sigma * sigma);
    const auto tool = proprio_in.narrow(1, 1, 3);  // [B, 3]
    std::vector<torch::Tensor> parts = {voxels};
    if (per_axis) {
      // exp(k |c - tool|^2) on the grid = the product of the axes' exp(k (c_a - tool_a)^2).
      const auto e = torch::exp((voxel_axis.view({1, 1, D}) - tool.unsqueeze(2)).square() * k);  // [B, 3, D]
      parts.push_back(
          (e.select(1, 0).view({B, D, 1, 1}) * e.select(1, 1).view({B, 1, D, 1}) * e.select(1, 2).view({B, 1, 1, D}))
              .view({B, N, 1}));
    } else {
      rel = voxel_centres.unsqueeze(0) - tool.unsqueeze(1);
      parts.push_back(torch::exp(rel.square().sum(-1, true) * k));
    }
    if (c.tool_offsets) {
      auto line = torch::exp(rel.narrow(2, 0, 2).square().sum(-1, true) * k);
      if (c.offsets_outside_stem()) {
        offsets = torch::cat({rel, line}, -1);
      } else {
        parts.push_back(rel);
        parts.push_back(line);
      }
    }
    in = torch::cat(parts, -1);  // [B, N, 10 + tool_channels], less the offsets when outside the stem
  }
  auto to_patch_order = [&](const torch::Tensor& v) {
    const int64_t C = v.size(2);
    return v.view({B, t, p, t, p, t, p, C}).permute({0, 1, 3, 5, 2, 4, 6, 7}).reshape({B, T, p3, C});
  };
  auto to_grid_order = [&](const torch::Tensor& q) {  // one value per voxel: [B, T, p^3] -> [B, N]
    return q.view({B, t, t, t, p, p, p}).permute({0, 1, 4, 2, 5, 3, 6}).reshape({B, N});
  };
  // Everything per voxel runs in patch order ([B, T, p^3, C]), so that patchify is a plain reshape
  // and the transposed-conv upsampling needs no copy back; only the input channels and the
  // narrow refinement features are permuted. Per-voxel tensors are the memory-bound part of this
  // network on a CPU, so each is touched as few times as possible.
  auto x = to_patch_order(in);
  const auto lang = Instruction(text);   // [B, L, E]
  const auto lang_pooled = lang.mean(1);  // [B, E]
  const int64_t Cs = c.stem_channels;
  torch::Tensor s0;  // [B, T, p^3, Cs]
  if (film && inference && !(offsets.defined() && c.tool_offsets_gate)) {
    // FiLM folded into each item's stem weights: (x W' + b) (1 + g) + h = x (W' (1 + g)) + (b (1 + g) + h).
    const auto gb = film(lang_pooled).chunk(2, -1);  // [B, Cs] each
    const auto scale = 1 + gb[0];
    const auto w = stem->weight.t().unsqueeze(0) * scale.unsqueeze(1);        // [B, Cin, Cs]
    const auto b = (stem->bias.unsqueeze(0) * scale + gb[1]).unsqueeze(1);  // [B, 1, Cs]
    if (B == 1) {
      // One item: its voxels' rows split over the intra-op threads.
      const auto rows = x.view({T * p3, x.size(3)});
      s0 = torch::empty({T * p3, Cs}, x.options());
      SplitRows(T * p3, [&](int64_t r0, int64_t r1) {
        auto part = s0.narrow(0, r0, r1 - r0);
        at::addmm_out(part, b[0], rows.narrow(0, r0, r1 - r0), w[0]).relu_();
      });
      s0 = s0.view({B, T, p3, Cs});
    } else {
      s0 = torch::baddbmm(b, x.view({B, T * p3, x.size(3)}), w).relu_().view({B, T, p3, Cs});
    }
  } else {
    s0 = stem(x);
    if (offsets.defined() && c.tool_offsets_gate) {
      auto gate = torch::sigmoid(offsets_gate(lang_pooled)).view({B, 1, 1, Cs});
      s0 = s0 + gate * stem_offsets(to_patch_order(offsets));
    }
    if (film) {
      // FiLM: the instruction scales and shifts every voxel's stem features, so that the
      // full-resolution path sees "is this the instructed object" directly.
      auto gb = film(lang_pooled).view({B, 1, 1, 2 * Cs}).chunk(2, -1);
      s0 = s0 * (1 + gb[0]) + gb[1];
    }
    s0 = torch::relu(s0);
  }
  torch::Tensor anchor_logits;  // object_prior: [B, N] grid order
  if (c.object_prior && c.object_map_from_stem()) {
    auto w = object_readout(lang_pooled) * kPriorGain;  // [B, Cs]
    anchor_logits = inference ? to_grid_order(torch::bmm(s0.view({B, T * p3, Cs}), w.unsqueeze(2)).view({B, T, p3}))
                              : to_grid_order((s0 * w.view({B, 1, 1, Cs})).sum(-1));
  }
  auto patches = s0.view({B, T, p3 * c.stem_channels});
  auto vox_tokens = torch::relu(RowsLinear(*patch, patches));                   // [B, T, Pd]
  const auto prop_vec = torch::relu(proprio(proprio_in));                       // [B, Pd]
  auto prop = prop_vec.unsqueeze(1).expand({B, T, c.proprio_dim});               // tiled
  auto tokens = torch::cat({vox_tokens, prop}, -1);                                 // [B, T, E]
  // Besides the prepended tokens, the pooled instruction is tiled over the voxel tokens like the
  // suction state: with a few dozen demonstrations, attention alone takes thousands of steps to
  // route the one word that tells "get red box" from "get blue box".
  tokens = tokens + lang_tile(lang_pooled).unsqueeze(1);
  auto seq = torch::cat({lang, tokens}, 1) + pos;  // [B, L + T, E]
  auto lat = latents.unsqueeze(0).expand({B, c.num_latents, c.latent_dim});
  lat = enc_ff(enc_cross(lat, seq));
  for (int i = 0; i < c.depth; ++i) {
    lat = self_attn[i]->as<Attention>()->forward(lat, lat);
    lat = self_ff[i]->as<FeedForward>()->forward(lat);
  }
  auto dec = dec_cross(seq.narrow(1, text_tokens, T), lat);  // [B, T, E]
  auto u = (inference ? RowsLinear(*up, dec).relu_() : torch::relu(up(dec))).view({B, T, p3, c.up_channels});
  NetOutput out;
  torch::Tensor local;  // [B, R] refined features at the chosen voxel
  torch::Tensor voxel;  // [B] flat index (x slowest) of the chosen voxel
  if (c.refine_channels > 0) {
    const int64_t R = c.refine_channels;
    torch::Tensor h;  // [B, T, p^3, R], patch order
    if (inference) {
      // mix(cat(u, s0)) as two products into one output: the concatenation is never written.
      const int64_t Cu = c.up_channels, rows = B * T * p3;
      const auto u_rows = u.reshape({rows, Cu}), s_rows = s0.reshape({rows, Cs});
      const auto wu = mix->weight.narrow(1, 0, Cu).t(), ws = mix->weight.narrow(1, Cu, Cs).t();
      h = torch::empty({rows, R}, u.options());
      SplitRows(rows, [&](int64_t r0, int64_t r1) {
        auto part = h.narrow(0, r0, r1 - r0);
        at::addmm_out(part, mix->bias, u_rows.narrow(0, r0, r1 - r0), wu);
        part.addmm_(s_rows.narrow(0, r0, r1 - r0), ws).relu_();
      });
      h = h.view({B, T, p3, R});
    } else {
      h = torch::relu(mix(torch::cat({u, s0}, -1)));
    }
    // Patch order -> [B, R, X, Y, Z] for the 3x3x3 convolutions, stored channels-last (X, Y, Z, R).
    h = h.view({B, t, t, t, p, p, p, R})
            .permute({0, 1, 4, 2, 5, 3, 6, 7})
            .reshape({B, D, D, D, R})
            .permute({0, 4, 1, 2, 3});
    h = torch::relu(Conv3dForward(*refine1, h));
    if (c.refine_levels > 0) {
      // U-Net: each level halves the grid; the instruction modulates the coarsest features.
      std::vector<torch::Tensor> skips = {h};
      auto g = h;
      for (int l = 0; l < c.refine_levels; ++l) {
        g = torch::relu(Conv3dForward(*down[size_t(l)]->as<torch::nn::Conv3d>(), g));
        skips.push_back(g);
      }
      const int64_t cb = R << c.refine_levels;
      auto gb = bottom_film(lang_pooled).view({B, 2 * cb, 1, 1, 1}).chunk(2, 1);
      g = torch::relu(Conv3dForward(*bottom, g) * (1 + gb[0]) + gb[1]) + g;
      for (int l = c.refine_levels - 1; l >= 0; --l) {
        auto& up_conv = *up_convs[size_t(l)]->as<torch::nn::ConvTranspose3d>();
        g = inference ? UpConv2(up_conv, g).relu_().add_(skips[size_t(l)])
                      : torch::relu(up_conv.forward(g)) + skips[size_t(l)];
      }
      h = g;
    }
    out.translation = Conv3dToOne(*refine2, h).reshape({B, N});
    const auto h_flat = h.permute({0, 2, 3, 4, 1}).reshape({B, N, R});  // (X, Y, Z, R): a view when h is channels-last
    if (c.tool_offsets_q) {
      // The second Q map reads each voxel's offsets from the tool and its refined features; the
      // instruction weighs the two maps (one weight per item).
      auto q_rel = q_rel2(torch::relu(q_rel1(torch::cat({offsets, h_flat}, -1)))).reshape({B, N});
      auto a = torch::sigmoid(q_mix(lang_pooled));  // [B, 1]
      out.translation = (1 - a) * out.translation + a * q_rel;
    }
    if (c.tool_prior) out.translation = out.translation + ToolPrior(rel, proprio_in, lang_pooled, per_axis);
    if (c.object_prior) {
      const auto [mean, sharpness] = ObjectPriorGaussian(lang_pooled);
      if (!anchor_logits.defined()) anchor_logits = object_map(h_flat).squeeze(2);
      out.anchor_logits = anchor_logits;
      const auto anchor = ObjectAnchor(anchor_logits, voxels);  // [B, 3]
      if (keep_anchor) last_anchor = anchor.detach();
      if (per_axis) {
        out.translation = out.translation + GridLogDensity(anchor, mean, sharpness);
      } else {
        const auto from_anchor = voxel_centres.unsqueeze(0) - anchor.unsqueeze(1);  // [B, N, 3]
        out.translation = out.translation + GaussianLogDensity(from_anchor, mean, sharpness);
      }
    }
    voxel = at_voxel.defined() ? at_voxel : out.translation.detach().argmax(1);
    local = h_flat.gather(1, voxel.view({B, 1, 1}).expand({B, 1, R})).squeeze(1);
  } else {
    out.translation = to_grid_order((trans_up(u) + trans_skip(s0)).squeeze(-1));
    if (c.tool_prior) out.translation = out.translation + ToolPrior(rel, proprio_in, lang_pooled, per_axis);
  }
  // Pooled over tokens, not voxels: a max over every voxel costs more in backward than the whole
  // transformer on this CPU.
  std::vector<torch::Tensor> feats = {dec.amax(1), lat.mean(1)};
  if (c.tool_state) feats.push_back(prop_vec);  // the rotation head reads the tool's pose directly
  if (local.defined()) {
    // The decoder token that holds the chosen voxel: x, y, z voxel -> token (x/p, y/p, z/p).
    auto vx = voxel.div(D * D, "floor"), vy = voxel.div(D, "floor").remainder(D), vz = voxel.remainder(D);
    auto tok = (vx.div(p, "floor") * t + vy.div(p, "floor")) * t + vz.div(p, "floor");
    feats.push_back(dec.gather(1, tok.view({B, 1, 1}).expand({B, 1, dec.size(2)})).squeeze(1));
    feats.push_back(local);
  }
  auto hd = head2(torch::relu(head1(torch::cat(feats, -1))));
  out.rotation = hd.narrow(1, 0, 3 * rotation_bins).view({B, 3, rotation_bins});
  out.suction = hd.narrow(1, 3 * rotation_bins, 2);
  return out;
}

torch::Tensor ActorNetImpl::Instruction(const torch::Tensor& text) {
  auto lang = lang_proj(text.scalar_type() == torch::kInt64 ? lang_embed(text) + lang_pos : text);
  return c.use_language ? lang : torch::zeros_like(lang);
}

std::pair<torch::Tensor, torch::Tensor> ActorNetImpl::ToolPriorGaussian(const torch::Tensor& lang_pooled) {
  return PriorGaussian(tool_prior, lang_pooled);
}

torch::Tensor ActorNetImpl::ToolPrior(const torch::Tensor& rel, const torch::Tensor& proprio, const torch::Tensor& lang_pooled,
                                      bool per_axis) {
  const auto [mean, sharpness] = ToolPriorGaussian(lang_pooled);
  return per_axis ? GridLogDensity(proprio.narrow(1, 1, 3), mean, sharpness) : GaussianLogDensity(rel, mean, sharpness);
}

torch::Tensor ActorNetImpl::GridLogDensity(const torch::Tensor& origin, const torch::Tensor& mean,
                                           const torch::Tensor& sharpness) {
  const int64_t B = origin.size(0), D = c.grid_dims;
  // ((c - origin) - mean) * sharpness per axis, on the grid's axis coordinates: [B, 3, D].
  const auto f = ((voxel_axis.view({1, 1, D}) - (origin + mean).unsqueeze(2)) * sharpness.unsqueeze(2)).square() * -0.5;
  return (f.select(1, 0).view({B, D, 1, 1}) + f.select(1, 1).view({B, 1, D, 1}) + f.select(1, 2).view({B, 1, 1, D}))
      .view({B, D * D * D});
}

std::pair<torch::Tensor, torch::Tensor> ActorNetImpl::ObjectPriorGaussian(const torch::Tensor& lang_pooled) {
  return PriorGaussian(object_prior, lang_pooled);
}

torch::Tensor ActorNetImpl::ObjectAnchor(const torch::Tensor& logits, const torch::Tensor& voxels) {
  const auto occupied = voxels.select(2, kVoxelFeatures - 1);  // occupancy is the last feature
  return torch::matmul(torch::softmax(MaskToSeen(logits, occupied), 1), voxel_centres);  // [B, 3]
}

double ActorNetImpl::FlopsPerSample() const {
  const double p3 = c.patch * c.patch * c.patch, t = c.tokens_per_axis(), T = t * t * t;
  const double N = double(c.grid_dims) * c.grid_dims * c.grid_dims, E = c.token_dim(), L = text_tokens;
  const double M = c.num_latents, Dl = c.latent_dim, S = L + T;
  double mac = 0;
  mac += N * (kVoxelFeatures + c.tool_channels()) * c.stem_channels;  // stem (with the gated offsets' layer)
  if (c.tool_offsets_q) mac -= N * kOffsetChannels * c.stem_channels;  // the offsets bypass it
  mac += T * p3 * c.stem_channels * c.patch_dim;                   // patchify
  mac += L * text_dim * E + E * E;                                 // language projection, tiling
  mac += M * Dl * Dl + 2 * S * E * Dl + 2 * M * S * Dl + M * Dl * Dl;  // encoder cross-attention
  const double ff = M * Dl * 4 * Dl + M * 2 * Dl * Dl;             // GEGLU, mult 2
  mac += ff;
  mac += c.depth * (4 * M * Dl * Dl + 2 * M * M * Dl + ff);        // self-attention stack
  mac += T * E * Dl + 2 * M * Dl * Dl + 2 * T * M * Dl + T * Dl * E;  // decoder cross-attention
  mac += T * E * p3 * c.up_channels;                               // transposed-conv upsampling
  const double R = c.refine_channels;
  if (c.film) mac += E * 2.0 * c.stem_channels + N * c.stem_channels;  // FiLM
  if (R > 0) {
    mac += N * (c.up_channels + c.stem_channels) * R;               // per-voxel mix
    mac += N * 27 * R * R + N * 27 * R;                              // two 3x3x3 convolutions
    for (int l = 0; l < c.refine_levels; ++l) {                      // U-Net: down, up per level
      const double n_out = N / double(1 << (3 * (l + 1))), cin = R * (1 << l), cout = 2 * cin;
      mac += n_out * 27 * cin * cout + n_out * 8 * cout * cin;
    }
    if (c.refine_levels > 0) {
      const double cb = R * (1 << c.refine_levels), nb = N / double(1 << (3 * c.refine_levels));
      mac += nb * 27 * cb * cb + E * 2 * cb;
    }
    if (c.tool_offsets_q) mac += N * ((kOffsetChannels + R) * kOffsetQHidden + kOffsetQHidden);  // offsets' Q map
  } else {
    mac += N * (c.up_channels + c.stem_channels);                    // translation head
  }
  if (c.tool_prior) mac += N * 3 * 2 + E * 6;  // tool prior: per axis subtract, scale, square-add
  if (c.object_prior) {  // anchor map, soft-argmax, prior
    mac += (c.object_map_from_stem() ? N * c.stem_channels + E * c.stem_channels : N * R) + N * 3 + N * 3 * 2 + E * 6;
  }
  const double head_in = E + Dl + (R > 0 ? E + R : 0) + (c.tool_state ? c.proprio_dim : 0);
  mac += head_in * c.head_hidden + c.head_hidden * (3.0 * rotation_bins + 2);
  return 2 * mac;
}

// ---------------------------------------------------------------- checkpoints

std::string SaveModuleBytes(const torch::nn::Module& m) {
  torch::serialize::OutputArchive ar;
  m.save(ar);
  std::ostringstream os;
  ar.save_to(os);
  return os.str();
}

Status LoadModuleBytes(torch::nn::Module& m, const std::string& bytes, const std::string& what) {
  try {
    torch::serialize::InputArchive ar;
    std::istringstream is(bytes);
    ar.load_from(is);
    m.load(ar);
  } catch (const std::exception& e) {
    std::string msg = e.what();
    if (msg.size() > 300) msg.resize(300);
    return DataLossError(what + ": cannot load weights: " + msg);
  }
  return Status::Ok();
}

Status WriteCheckpointFile(const std::string& path, const nlohmann::json& meta, const std::string& model_bytes,
                           const std::string& optimizer_bytes) {
  std::string blob(kMagic);
  const std::string m = meta.dump();
  PutU64(&blob, m.size());
  blob += m;
  PutU64(&blob, model_bytes.size());
  blob += model_bytes;
  PutU64(&blob, optimizer_bytes.size());
  blob += optimizer_bytes;
  PutU64(&blob, Fnv1a(blob));
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) return InternalError("cannot write checkpoint " + tmp + ": " + std::strerror(errno));
  size_t off = 0;
  while (off < blob.size()) {
    const ssize_t n = ::write(fd, blob.data() + off, blob.size() - off);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      return InternalError("write failed: " + tmp + ": " + std::strerror(errno));
    }
    off += size_t(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) return InternalError("fsync failed: " + tmp);
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    return InternalError("rename " + tmp + " -> " + path + " failed: " + std::strerror(errno));
  }
  // Persist the rename itself.
  const std::string dir = std::filesystem::path(path).parent_path().string();
  const int dfd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

StatusOr<CheckpointContents> ReadCheckpointFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFoundError("checkpoint not found: " + path);
  std::string blob((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t magic = std::strlen(kMagic);
  if (blob.size() < magic + 32 || blob.compare(0, magic, kMagic) != 0) {
    return DataLossError("corrupt checkpoint " + path + ": not a BehAct actor checkpoint (bad header)");
  }
  size_t pos = blob.size() - 8;
  uint64_t stored;
  GetU64(blob, &pos, &stored);
  if (Fnv1a(blob.substr(0, blob.size() - 8)) != stored) {
    return DataLossError("corrupt checkpoint " + path + ": checksum mismatch (truncated or modified file)");
  }
  CheckpointContents c;
  pos = magic;
  uint64_t n;
  std::string meta;
  if (!GetU64(blob, &pos, &n) || pos + n > blob.size()) return DataLossError("corrupt checkpoint " + path);
  meta = blob.substr(pos, n);
  pos += n;
  if (!GetU64(blob, &pos, &n) || pos + n > blob.size()) return DataLossError("corrupt checkpoint " + path);
  c.model_bytes = blob.substr(pos, n);
  pos += n;
  if (!GetU64(blob, &pos, &n) || pos + n > blob.size()) return DataLossError("corrupt checkpoint " + path);
  c.optimizer_bytes = blob.substr(pos, n);
  try {
    c.meta = nlohmann::json::parse(meta);
  } catch (const std::exception& e) {
    return DataLossError("corrupt checkpoint " + path + ": bad metadata: " + e.what());
  }
  return c;
}

// ---------------------------------------------------------------- policy

PolicyImpl::PolicyImpl(const ActorConfig& c, const CellConfig& cl)
    : config(c),
      cell(cl),
      actor_grid(cl.bounds, c.actor_grid_dims()),
      cell_grid(cl.grid()),
      binner(cl.rotation_resolution_deg),
      voxelizer(actor_grid) {
  if (c.c2farm()) {
    const Eigen::Vector3d half = 0.5 * c.c2f_crop_fraction * cl.bounds.extent_m();
    SceneBounds box;
    box.min_m = -half;
    box.max_m = half;
    box_grid = std::make_unique<VoxelGrid>(box, c.c2f_grid);
    box_voxelizer = std::make_unique<Voxelizer>(*box_grid);
  }
}

void PolicyImpl::BuildNet(int text_tokens, int text_dim, int vocab_size) {
  if (config.c2farm()) {
    c2f = C2FNet(config, text_tokens, text_dim, vocab_size, binner.bins_per_axis());
  } else {
    net = ActorNet(config, text_tokens, text_dim, vocab_size, binner.bins_per_axis());
  }
}

torch::nn::Module& PolicyImpl::module() const {
  if (c2f) return *c2f.ptr();
  return *net.ptr();
}

StatusOr<torch::Tensor> PolicyImpl::EncodeTexts(const std::vector<std::string>& texts) {
  std::vector<torch::Tensor> rows;
  rows.reserve(texts.size());
  for (const auto& t : texts) {
    BEHACT_ASSIGN_OR_RETURN(torch::Tensor r, text->Encode(t));
    rows.push_back(r);
  }
  return torch::stack(rows);
}

nlohmann::json PolicyImpl::Meta() const {
  return {{"format", "behact-actor/1"},
          {"architecture", config.architecture},
          {"config", config.ToJson()},
          {"text_encoder", text->ToJson()},
          {"training_steps", training_steps},
          {"trainer", trainer_state},
          {"cell_bounds_min_m", {cell.bounds.min_m.x(), cell.bounds.min_m.y(), cell.bounds.min_m.z()}},
          {"cell_bounds_max_m", {cell.bounds.max_m.x(), cell.bounds.max_m.y(), cell.bounds.max_m.z()}},
          {"rotation_resolution_deg", cell.rotation_resolution_deg}};
}

StatusOr<TranslationDecode> ParseTranslationDecode(const std::string& name) {
  if (name == "argmax") return TranslationDecode::kArgmax;
  if (name == "local_mean") return TranslationDecode::kLocalMean;
  return InvalidArgumentError("translation decode must be argmax or local_mean, not '" + name + "'");
}

const char* TranslationDecodeName(TranslationDecode d) {
  return d == TranslationDecode::kArgmax ? "argmax" : "local_mean";
}

Eigen::Vector3d DecodeTranslation(const VoxelGrid& grid, const float* logits, int64_t flat, TranslationDecode mode) {
  const Eigen::Vector3i best = grid.UnflattenIndex(flat);
  if (mode == TranslationDecode::kArgmax) return *grid.IndexToCenter(best);
  // Weights relative to the best logit (<= 1 each), so exp never overflows.
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double weight_sum = 0;
  for (int dx = -1; dx <= 1; ++dx) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dz = -1; dz <= 1; ++dz) {
        const Eigen::Vector3i n = best + Eigen::Vector3i(dx, dy, dz);
        if (!grid.IsValidIndex(n)) continue;
        const double w = std::exp(double(logits[grid.FlatIndex(n)]) - double(logits[flat]));
        sum += w * *grid.IndexToCenter(n);
        weight_sum += w;
      }
    }
  }
  return sum / weight_sum;  // the best voxel itself weighs 1
}

Prediction PolicyImpl::Decode(const NetOutput& out, int64_t row) const {
  Prediction p;
  if (net) {  // c2farm's DecodeC2F fills the translation from its two levels
    const torch::Tensor logits = out.translation[row].contiguous();
    const int64_t flat = logits.argmax().item<int64_t>();
    p.translation_confidence = torch::softmax(logits, 0)[flat].item<float>();
    p.actor_voxel = actor_grid.UnflattenIndex(flat);
    p.position_m = DecodeTranslation(actor_grid, logits.data_ptr<float>(), flat, translation_decode);
    Eigen::Vector3i cell_idx;
    if (!cell_grid.TryPointToIndex(p.position_m, &cell_idx)) cell_idx = cell_grid.dims() / 2;
    p.action.voxel = cell_idx;
  }
  auto rot = torch::softmax(out.rotation[row], -1);
  auto rmax = rot.max(-1);
  auto rv = std::get<0>(rmax), ri = std::get<1>(rmax);
  p.rotation_confidence = 1.f;
  for (int a = 0; a < 3; ++a) {
    p.action.rotation_bins[a] = int(ri[a].item<int64_t>());
    p.rotation_confidence *= rv[a].item<float>();
  }
  auto su = torch::softmax(out.suction[row], -1);
  p.action.suction_on = su[1].item<float>() > su[0].item<float>();
  p.suction_confidence = std::max(su[0].item<float>(), su[1].item<float>());
  return p;
}

Policy::Policy(std::unique_ptr<PolicyImpl> impl) : impl_(std::move(impl)) {}
Policy::~Policy() = default;

StatusOr<std::unique_ptr<Policy>> Policy::Create(const ActorConfig& config, const CellConfig& cell,
                                                 const std::vector<std::string>& instructions, uint64_t seed) {
  BEHACT_RETURN_IF_ERROR(config.Validate());
  BEHACT_RETURN_IF_ERROR(cell.bounds.Validate());
  try {
    auto impl = std::make_unique<PolicyImpl>(config, cell);
    BEHACT_ASSIGN_OR_RETURN(impl->tool, ToolStateEncoder::Create(cell, config.tool_state));
    BEHACT_ASSIGN_OR_RETURN(impl->text, MakeTextEncoder(config, TokenTextEncoder::BuildVocab(instructions)));
    torch::manual_seed(seed);
    impl->BuildNet(impl->text->tokens(), impl->text->dim(), impl->text->vocab_size());
    return std::unique_ptr<Policy>(new Policy(std::move(impl)));
  } catch (const std::exception& e) {
    return InternalError(std::string("cannot build the actor network: ") + e.what());
  }
}

StatusOr<std::unique_ptr<Policy>> Policy::Load(const std::string& path_in, const CellConfig& cell) {
  std::string path = path_in;
  if (std::filesystem::is_directory(path)) path = (std::filesystem::path(path) / "model.pt").string();
  BEHACT_ASSIGN_OR_RETURN(CheckpointContents ck, ReadCheckpointFile(path));
  try {
    if (ck.meta.value("format", "") != "behact-actor/1") return DataLossError(path + ": unknown checkpoint format");
    BEHACT_ASSIGN_OR_RETURN(ActorConfig config, ActorConfigFromJson(ck.meta.at("config"), path + ": config"));
    auto impl = std::make_unique<PolicyImpl>(config, cell);
    BEHACT_ASSIGN_OR_RETURN(impl->tool, ToolStateEncoder::Create(cell, config.tool_state));
    const auto& te = ck.meta.at("text_encoder");
    std::vector<std::string> vocab;
    if (te.value("type", "token") == "token") vocab = te.at("vocab").get<std::vector<std::string>>();
    BEHACT_ASSIGN_OR_RETURN(impl->text, MakeTextEncoder(config, vocab));
    impl->BuildNet(impl->text->tokens(), impl->text->dim(), impl->text->vocab_size());
    BEHACT_RETURN_IF_ERROR(LoadModuleBytes(impl->module(), ck.model_bytes, path));
    impl->training_steps = ck.meta.value("training_steps", int64_t{0});
    impl->trainer_state = ck.meta.value("trainer", nlohmann::json::object());
    impl->optimizer_bytes = std::move(ck.optimizer_bytes);
    return std::unique_ptr<Policy>(new Policy(std::move(impl)));
  } catch (const std::exception& e) {
    return DataLossError(path + ": bad checkpoint: " + e.what());
  }
}

StatusOr<std::unique_ptr<Policy>> Policy::LoadEnsemble(const std::vector<std::string>& paths, const CellConfig& cell) {
  if (paths.empty()) return InvalidArgumentError("an ensemble needs at least one checkpoint");
  BEHACT_ASSIGN_OR_RETURN(std::unique_ptr<Policy> first, Load(paths[0], cell));
  PolicyImpl& m = *first->impl_;
  if (paths.size() > 1 && m.config.c2farm()) {
    return InvalidArgumentError(paths[0] + ": an ensemble needs the perceiver architecture, not c2farm");
  }
  // The members must be the same network reading the same inputs: the config apart from its
  // training section, and the text encoder (its vocabulary fixes the token ids).
  auto network_of = [](const PolicyImpl& p) {
    nlohmann::json c = p.config.ToJson();
    c.erase("training");
    return c;
  };
  const nlohmann::json want_config = network_of(m), want_text = m.text->ToJson();
  for (size_t i = 1; i < paths.size(); ++i) {
    BEHACT_ASSIGN_OR_RETURN(std::unique_ptr<Policy> member, Load(paths[i], cell));
    PolicyImpl& o = *member->impl_;
    if (network_of(o) != want_config) {
      return InvalidArgumentError(paths[i] + ": its network config differs from " + paths[0] +
                                  "'s; an ensemble's checkpoints must share it (apart from training)");
    }
    if (o.text->ToJson() != want_text) {
      return InvalidArgumentError(paths[i] + ": its text encoder (vocabulary) differs from " + paths[0] + "'s");
    }
    o.net->eval();
    m.ensemble.push_back(o.net);
  }
  return first;
}

int Policy::ensemble_extra_members() const { return int(impl_->ensemble.size()); }

std::vector<StatusOr<Prediction>> Policy::Predict(const std::vector<PredictInput>& inputs, PredictTiming* timing) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  PolicyImpl& m = *impl_;
  std::vector<StatusOr<Prediction>> results(inputs.size(), Status(StatusCode::kInternal, "not computed"));
  const auto t0 = Clock::now();
  const int64_t N = m.actor_grid.num_voxels();
  try {
    torch::NoGradGuard no_grad;
    auto voxels = torch::empty({int64_t(inputs.size()), N, kVoxelFeatures});
    const int P = m.tool->inputs();
    std::vector<float> proprio;  // [rows, P]
    std::vector<torch::Tensor> texts;
    std::vector<size_t> ok_items;
    // c2farm: each item's point cloud (the level-2 box is voxelized from it after level 1),
    // cropped to the bounds grown by half a box.
    const bool c2farm = m.config.c2farm();
    std::vector<PointCloud> clouds(c2farm ? inputs.size() : 0);
    SceneBounds crop = m.cell.bounds;
    if (c2farm) crop.min_m += m.box_grid->bounds().min_m, crop.max_m += m.box_grid->bounds().max_m;
    SparseVoxels sparse;
    for (size_t i = 0; i < inputs.size(); ++i) {
      if (!inputs[i].observation) {
        results[i] = InvalidArgumentError("missing observation");
        continue;
      }
      const int64_t row = int64_t(ok_items.size());
      auto tool_pose = m.tool->ToolPose(*inputs[i].observation);
      if (!tool_pose.ok()) {
        results[i] = tool_pose.status();
        continue;
      }
      Status s;
      if (c2farm) {
        PointCloud& cloud = clouds[size_t(row)];
        cloud.clear();
        if (inputs[i].observation->frames.empty()) s = InvalidArgumentError("observation has no camera frames");
        for (const RgbdFrame& f : inputs[i].observation->frames) {
          if (!s.ok()) break;
          auto n = BackProject(f, &crop, &cloud);
          if (!n.ok()) s = n.status();
        }
        if (s.ok() && m.voxelizer.Voxelize(ViewOf(cloud), &sparse) == 0) {
          s = InvalidArgumentError("no valid depth inside the workspace bounds (empty or all-invalid depth)");
        }
        if (s.ok()) m.voxelizer.ToDense(sparse, voxels[row].data_ptr<float>());
      } else {
        s = m.voxelizer.VoxelizeFrames(inputs[i].observation->frames, voxels[row].data_ptr<float>());
      }
      if (!s.ok()) {
        results[i] = s;
        continue;
      }
      auto text = m.text->Encode(inputs[i].instruction);
      if (!text.ok()) {
        results[i] = text.status();
        continue;
      }
      texts.push_back(*text);
      proprio.resize(proprio.size() + size_t(P));
      m.tool->Features(inputs[i].observation->suction_on, *tool_pose, proprio.data() + proprio.size() - size_t(P));
      ok_items.push_back(i);
    }
    if (timing) timing->preprocess_ms = MsSince(t0), timing->batch = int(ok_items.size());
    if (ok_items.empty()) return results;
    const int64_t B = int64_t(ok_items.size());
    const auto t1 = Clock::now();
    m.module().eval();
    if (c2farm) {
      std::vector<const PointCloud*> cl;
      for (int64_t r = 0; r < B; ++r) cl.push_back(&clouds[size_t(r)]);
      std::vector<Eigen::Vector3d> centres;
      torch::Tensor q1;
      auto out = m.C2FInfer(voxels.narrow(0, 0, B), cl, torch::from_blob(proprio.data(), {B, P}).clone(), torch::stack(texts),
                            &centres, &q1);
      const double model_ms = MsSince(t1);  // includes the level-2 voxelization (about 1%)
      if (timing) timing->model_ms = model_ms;
      m.stats.items += B, m.stats.batches += 1, m.stats.model_ms += model_ms;
      for (int64_t r = 0; r < B; ++r) results[ok_items[size_t(r)]] = m.DecodeC2F(out, q1, centres[size_t(r)], r);
      return results;
    }
    const torch::Tensor in_voxels = voxels.narrow(0, 0, B), in_proprio = torch::from_blob(proprio.data(), {B, P}).clone(),
                        in_text = torch::stack(texts);
    // Rows [r0, r0 + n): the forward (each member's, for an ensemble) and the decode.
    auto run_rows = [&](int64_t r0, int64_t n) {
      const torch::Tensor v = in_voxels.narrow(0, r0, n), pr = in_proprio.narrow(0, r0, n), tx = in_text.narrow(0, r0, n);
      auto out = m.net->forward(v, pr, tx);
      if (!m.ensemble.empty()) {
        // The members' mean log-probabilities (a normalised geometric mean of their distributions).
        torch::Tensor t = torch::log_softmax(out.translation, 1), r = torch::log_softmax(out.rotation, -1),
                      su = torch::log_softmax(out.suction, -1);
        for (ActorNet& e : m.ensemble) {
          const NetOutput o = e->forward(v, pr, tx);
          t += torch::log_softmax(o.translation, 1);
          r += torch::log_softmax(o.rotation, -1);
          su += torch::log_softmax(o.suction, -1);
        }
        const double k = double(m.ensemble.size() + 1);
        out.translation = t / k, out.rotation = r / k, out.suction = su / k;
      }
      for (int64_t r = 0; r < n; ++r) results[ok_items[size_t(r0 + r)]] = m.Decode(out, r);
    };
    // A batch's rows are split over the cores (RowParallel), in up to kPiecesPerThread chunks per
    // thread, claimed by whichever thread is free; one item keeps LibTorch's intra-op threads.
    // keep_anchor (inspection) writes the network's state, so it stays on one thread.
    const int threads = m.net->keep_anchor ? 1 : g_forward_threads.load();
    if (threads <= 1 || B == 1) {
      run_rows(0, B);
    } else {
      if (!m.rows || m.rows->threads() != threads) m.rows = std::make_unique<RowParallel>(threads);
      const int pieces = int(std::min<int64_t>(int64_t(kPiecesPerThread) * threads, B));
      m.rows->Run(pieces, [&](int i) {
        torch::NoGradGuard no_grad_here;  // grad mode is per thread
        const int64_t r0 = B * i / pieces, r1 = B * (i + 1) / pieces;
        run_rows(r0, r1 - r0);
      });
    }
    const double model_ms = MsSince(t1);
    if (timing) timing->model_ms = model_ms;
    m.stats.items += B, m.stats.batches += 1, m.stats.model_ms += model_ms;
  } catch (const std::exception& e) {
    std::string msg = e.what();
    if (msg.size() > 300) msg.resize(300);
    for (auto& r : results)
      if (!r.ok() && r.status().code() == StatusCode::kInternal) r = InternalError("actor forward failed: " + msg);
  }
  return results;
}

Status Policy::Save(const std::string& path) const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  if (!impl_->ensemble.empty()) {
    return FailedPreconditionError("an ensemble of " + std::to_string(impl_->ensemble.size() + 1) +
                                   " checkpoints cannot be saved as one; its members are the checkpoints");
  }
  try {
    return WriteCheckpointFile(path, impl_->Meta(), SaveModuleBytes(impl_->module()), impl_->optimizer_bytes);
  } catch (const std::exception& e) {
    return InternalError(std::string("cannot serialise the actor: ") + e.what());
  }
}

const ActorConfig& Policy::config() const { return impl_->config; }
const CellConfig& Policy::cell() const { return impl_->cell; }
std::string Policy::text_encoder_name() const { return impl_->text->name(); }
int64_t Policy::parameter_count() const {
  int64_t n = 0;
  for (const auto& p : impl_->module().parameters()) n += p.numel();
  return n * int64_t(impl_->ensemble.size() + 1);
}
int64_t Policy::training_steps() const { return impl_->training_steps; }
double Policy::forward_flops_per_sample() const {
  return impl_->c2f ? impl_->c2f->FlopsPerSample() : impl_->net->FlopsPerSample() * double(impl_->ensemble.size() + 1);
}
Policy::ForwardStats Policy::forward_stats() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->stats;
}

void Policy::set_translation_decode(TranslationDecode d) {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->translation_decode = d;
}

TranslationDecode Policy::translation_decode() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->translation_decode;
}

void Policy::ResetForwardStats() {
  std::lock_guard<std::mutex> lock(impl_->mu);
  impl_->stats = ForwardStats{};
}

double Policy::MeasureMatmulFlops(int n, int reps, int threads) {
  // One product per thread at a time, as a batched Predict runs one row chunk per thread: OpenBLAS
  // runs each torch::mm on one thread (SetThreads), so this is what the cores give together.
  if (threads <= 0) threads = std::max(1, g_forward_threads.load());
  RowParallel pool(threads);
  std::vector<torch::Tensor> a(static_cast<size_t>(threads)), b(static_cast<size_t>(threads));
  pool.Run(threads, [&](int i) { a[size_t(i)] = torch::randn({n, n}), b[size_t(i)] = torch::randn({n, n}); });
  // Warm up for a while first: on the development VM the first few hundred milliseconds of
  // products ran at 65-90 GFLOP/s and then settled at 105 (one thread).
  const auto warm_until = Clock::now() + std::chrono::milliseconds(400);
  while (Clock::now() < warm_until) pool.Run(threads, [&](int i) { torch::mm(a[size_t(i)], b[size_t(i)]); });
  std::vector<double> ms;
  for (int r = 0; r < std::max(1, reps); ++r) {
    const auto t0 = Clock::now();
    pool.Run(threads, [&](int i) { torch::mm(a[size_t(i)], b[size_t(i)]); });
    ms.push_back(MsSince(t0));
  }
  std::sort(ms.begin(), ms.end());
  return threads * 2.0 * n * double(n) * n / (ms[ms.size() / 2] / 1000.0);
}

void Policy::SetThreads(int threads, int blas_threads) {
  // glibc serves allocations above 32 MB with fresh mmaps, so every batched per-voxel tensor
  // would page-fault its way in (measured: 5x slower per item at batch 8 than at batch 1). Keep
  // large blocks on the heap and reuse them instead.
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_ARENA_MAX, 1);  // the batch worker's tensors come from the same (grown, reused) heap
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  if (threads > 0) torch::set_num_threads(threads), g_forward_threads = threads;
  // 1 by default: LibTorch's and RowParallel's threads call into BLAS, and OpenBLAS's own pool
  // beside them would oversubscribe the cores.
  if (openblas_set_num_threads) openblas_set_num_threads(std::max(1, blas_threads));
}

}  // namespace behact::actor
