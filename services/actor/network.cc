// The perceiver network (PerAct-style PerceiverIO, LibTorch): construction, forward, FLOP count.
#include "services/actor/network.h"

#include <cmath>
#include <vector>

#include "services/actor/fast_ops.h"

namespace behact::actor {
namespace {

// tool_prior: the head's six outputs, times kPriorGain, are the Gaussian's mean and the log of its
// per-axis sharpness (inverse width, per normalised unit; a voxel of the 40^3 grid is 0.05) less
// kPriorInitLogSharpness. The sharpness starts at 0.1 (a width of five times the bounds: flat)
// and is capped at about 1/7 voxel. The gain lets Adam's steps of about the learning rate carry
// the mean across the bounds and the width down to a voxel within a few thousand steps. One gain
// for both: with the means at a gain of 1, the widths of "move left / right" grow flat before
// their means have moved.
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
  stem = register_module("stem", torch::nn::Linear(kVoxelFeatures + c.tool_channels(), c.stem_channels));
  if (c.tool_prior) {
    tool_prior = register_module("tool_prior", torch::nn::Linear(E, 6));
    torch::NoGradGuard no_grad;
    tool_prior->weight.zero_();
    tool_prior->bias.zero_();
  }
  if (c.object_prior) {
    object_prior = register_module("object_prior", torch::nn::Linear(E, 6));
    object_readout = register_module("object_readout", torch::nn::Linear(E, c.stem_channels));
    torch::NoGradGuard no_grad;
    for (auto* t : {&object_prior->weight, &object_prior->bias, &object_readout->weight, &object_readout->bias}) {
      t->zero_();
    }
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
    trans_skip =
        register_module("trans_skip", torch::nn::Linear(torch::nn::LinearOptions(c.stem_channels, 1).bias(false)));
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
  // derives. In inference the Gaussians over the grid (the tool-tip channel, the priors) are built
  // from per-axis terms, as no step needs each voxel's offset from the tool.
  const bool inference = !torch::GradMode::is_enabled();
  torch::Tensor in = voxels;
  torch::Tensor rel;  // tool_state in training: [B, N, 3] each voxel centre minus the tool tip
  if (c.tool_state) {
    // The tool-tip channel: a Gaussian (sigma 1.5 voxels) around the tool position.
    const double sigma = 1.5 * 2.0 / double(D), k = -0.5 / (sigma * sigma);
    const auto tool = proprio_in.narrow(1, 1, 3);  // [B, 3]
    std::vector<torch::Tensor> parts = {voxels};
    if (inference) {
      // exp(k |c - tool|^2) on the grid = the product of the axes' exp(k (c_a - tool_a)^2).
      const auto e = torch::exp((voxel_axis.view({1, 1, D}) - tool.unsqueeze(2)).square() * k);  // [B, 3, D]
      parts.push_back(
          (e.select(1, 0).view({B, D, 1, 1}) * e.select(1, 1).view({B, 1, D, 1}) * e.select(1, 2).view({B, 1, 1, D}))
              .view({B, N, 1}));
    } else {
      rel = voxel_centres.unsqueeze(0) - tool.unsqueeze(1);
      parts.push_back(torch::exp(rel.square().sum(-1, true) * k));
    }
    in = torch::cat(parts, -1);  // [B, N, 10 + tool_channels]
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
  const auto lang = Instruction(text);    // [B, L, E]
  const auto lang_pooled = lang.mean(1);  // [B, E]
  const int64_t Cs = c.stem_channels;
  torch::Tensor s0;  // [B, T, p^3, Cs]
  if (film && inference) {
    // FiLM folded into each item's stem weights: (x W' + b) (1 + g) + h = x (W' (1 + g)) + (b (1 + g) + h).
    const auto gb = film(lang_pooled).chunk(2, -1);  // [B, Cs] each
    const auto scale = 1 + gb[0];
    const auto w = stem->weight.t().unsqueeze(0) * scale.unsqueeze(1);      // [B, Cin, Cs]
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
    if (film) {
      // FiLM: the instruction scales and shifts every voxel's stem features, so that the
      // full-resolution path sees "is this the instructed object" directly.
      auto gb = film(lang_pooled).view({B, 1, 1, 2 * Cs}).chunk(2, -1);
      s0 = s0 * (1 + gb[0]) + gb[1];
    }
    s0 = torch::relu(s0);
  }
  torch::Tensor anchor_logits;  // object_prior: [B, N] grid order
  if (c.object_prior) {
    auto w = object_readout(lang_pooled) * kPriorGain;  // [B, Cs]
    anchor_logits = inference ? to_grid_order(torch::bmm(s0.view({B, T * p3, Cs}), w.unsqueeze(2)).view({B, T, p3}))
                              : to_grid_order((s0 * w.view({B, 1, 1, Cs})).sum(-1));
  }
  auto patches = s0.view({B, T, p3 * c.stem_channels});
  auto vox_tokens = torch::relu(RowsLinear(*patch, patches));       // [B, T, Pd]
  const auto prop_vec = torch::relu(proprio(proprio_in));           // [B, Pd]
  auto prop = prop_vec.unsqueeze(1).expand({B, T, c.proprio_dim});  // tiled
  auto tokens = torch::cat({vox_tokens, prop}, -1);                 // [B, T, E]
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
    if (c.tool_prior) out.translation = out.translation + ToolPrior(rel, proprio_in, lang_pooled, inference);
    if (c.object_prior) {
      const auto [mean, sharpness] = ObjectPriorGaussian(lang_pooled);
      out.anchor_logits = anchor_logits;
      const auto anchor = ObjectAnchor(anchor_logits, voxels);  // [B, 3]
      if (keep_anchor) last_anchor = anchor.detach();
      if (inference) {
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
    if (c.tool_prior) out.translation = out.translation + ToolPrior(rel, proprio_in, lang_pooled, inference);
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

torch::Tensor ActorNetImpl::ToolPrior(const torch::Tensor& rel, const torch::Tensor& proprio,
                                      const torch::Tensor& lang_pooled, bool per_axis) {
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
  mac += N * (kVoxelFeatures + c.tool_channels()) * c.stem_channels;   // stem
  mac += T * p3 * c.stem_channels * c.patch_dim;                       // patchify
  mac += L * text_dim * E + E * E;                                     // language projection, tiling
  mac += M * Dl * Dl + 2 * S * E * Dl + 2 * M * S * Dl + M * Dl * Dl;  // encoder cross-attention
  const double ff = M * Dl * 4 * Dl + M * 2 * Dl * Dl;                 // GEGLU, mult 2
  mac += ff;
  mac += c.depth * (4 * M * Dl * Dl + 2 * M * M * Dl + ff);           // self-attention stack
  mac += T * E * Dl + 2 * M * Dl * Dl + 2 * T * M * Dl + T * Dl * E;  // decoder cross-attention
  mac += T * E * p3 * c.up_channels;                                  // transposed-conv upsampling
  const double R = c.refine_channels;
  if (c.film) mac += E * 2.0 * c.stem_channels + N * c.stem_channels;  // FiLM
  if (R > 0) {
    mac += N * (c.up_channels + c.stem_channels) * R;  // per-voxel mix
    mac += N * 27 * R * R + N * 27 * R;                // two 3x3x3 convolutions
    for (int l = 0; l < c.refine_levels; ++l) {        // U-Net: down, up per level
      const double n_out = N / double(1 << (3 * (l + 1))), cin = R * (1 << l), cout = 2 * cin;
      mac += n_out * 27 * cin * cout + n_out * 8 * cout * cin;
    }
    if (c.refine_levels > 0) {
      const double cb = R * (1 << c.refine_levels), nb = N / double(1 << (3 * c.refine_levels));
      mac += nb * 27 * cb * cb + E * 2 * cb;
    }
  } else {
    mac += N * (c.up_channels + c.stem_channels);  // translation head
  }
  if (c.tool_prior) mac += N * 3 * 2 + E * 6;  // tool prior: per axis subtract, scale, square-add
  if (c.object_prior) {                        // anchor map, soft-argmax, prior
    mac += N * c.stem_channels + E * c.stem_channels + N * 3 + N * 3 * 2 + E * 6;
  }
  const double head_in = E + Dl + (R > 0 ? E + R : 0) + (c.tool_state ? c.proprio_dim : 0);
  mac += head_in * c.head_hidden + c.head_hidden * (3.0 * rotation_bins + 2);
  return 2 * mac;
}

}  // namespace behact::actor
