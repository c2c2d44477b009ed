// The C2FARM-BC-style baseline network (two-level coarse-to-fine 3-D conv Q-attention) and the
// policy's level-2 box voxelization (LibTorch).
#include <algorithm>
#include <cmath>

#include "services/actor/c2farm.h"

#include "services/actor/policy_impl.h"

namespace behact::actor {

// ---------------------------------------------------------------- one level

C2FLevelImpl::C2FLevelImpl(int g, int channels, int cd) : grid(g), C(channels), cond_dim(cd) {
  using torch::nn::Conv3dOptions;
  using torch::nn::ConvTranspose3dOptions;
  stem = register_module("stem", torch::nn::Conv3d(Conv3dOptions(kVoxelFeatures, C, 1)));
  down1 = register_module("down1", torch::nn::Conv3d(Conv3dOptions(C, 2 * C, 3).stride(2).padding(1)));
  down2 = register_module("down2", torch::nn::Conv3d(Conv3dOptions(2 * C, 4 * C, 3).stride(2).padding(1)));
  bottleneck = register_module("bottleneck", torch::nn::Conv3d(Conv3dOptions(4 * C, 4 * C, 3).padding(1)));
  up1 = register_module("up1", torch::nn::ConvTranspose3d(ConvTranspose3dOptions(4 * C, 2 * C, 2).stride(2)));
  dec1 = register_module("dec1", torch::nn::Conv3d(Conv3dOptions(2 * C, 2 * C, 3).padding(1)));
  up0 = register_module("up0", torch::nn::ConvTranspose3d(ConvTranspose3dOptions(2 * C, C, 2).stride(2)));
  mix0 = register_module("mix0", torch::nn::Conv3d(Conv3dOptions(2 * C, C, 1)));
  q = register_module("q", torch::nn::Conv3d(Conv3dOptions(C, 1, 3).padding(1)));
  // Scale and shift for the stem (C), both downsamplings (2C, 4C) and the bottleneck (4C).
  film = register_module("film", torch::nn::Linear(cond_dim, 2 * 11 * C));
}

C2FLevelImpl::Out C2FLevelImpl::forward(const torch::Tensor& voxels, const torch::Tensor& cond) {
  const int64_t B = voxels.size(0), D = grid, N = D * D * D;
  // Channels last (x slowest, z fastest) -> [B, 10, X, Y, Z].
  auto x = voxels.view({B, D, D, D, kVoxelFeatures}).permute({0, 4, 1, 2, 3}).contiguous();
  auto gb = film(cond);  // [B, 22C]
  int64_t off = 0;
  auto modulate = [&](const torch::Tensor& t) {
    const int64_t ch = t.size(1);
    auto g = gb.narrow(1, off, ch).view({B, ch, 1, 1, 1});
    auto b = gb.narrow(1, off + ch, ch).view({B, ch, 1, 1, 1});
    off += 2 * ch;
    return t * (1 + g) + b;
  };
  auto e0 = torch::relu(modulate(stem(x)));    // [B, C, D^3]
  auto e1 = torch::relu(modulate(down1(e0)));  // [B, 2C, (D/2)^3]
  auto e2 = torch::relu(modulate(down2(e1)));  // [B, 4C, (D/4)^3]
  auto bt = torch::relu(modulate(bottleneck(e2))) + e2;
  auto u1 = torch::relu(dec1(torch::relu(up1(bt)) + e1));  // [B, 2C, (D/2)^3]
  auto u0 = torch::relu(up0(u1));                          // [B, C, D^3]
  auto h = torch::relu(mix0(torch::cat({u0, e0}, 1)));     // [B, C, D^3]
  Out o;
  o.q = q(h).view({B, N});
  o.feats = h.view({B, C, N});
  o.pooled = bt.amax({2, 3, 4});
  return o;
}

double C2FLevelImpl::Macs() const {
  const double N = double(grid) * grid * grid, N1 = N / 8, N2 = N / 64, c = C;
  double mac = 0;
  mac += N * kVoxelFeatures * c;     // stem 1x1x1
  mac += N1 * 27 * c * 2 * c;        // down1
  mac += N2 * 27 * 2 * c * 4 * c;    // down2
  mac += N2 * 27 * 4 * c * 4 * c;    // bottleneck
  mac += N1 * 4 * c * 2 * c;         // up1 (2x2x2 stride 2: one tap per output voxel)
  mac += N1 * 27 * 2 * c * 2 * c;    // dec1
  mac += N * 2 * c * c;              // up0
  mac += N * 2 * c * c;              // mix0
  mac += N * 27 * c;                 // q
  mac += double(cond_dim) * 22 * c;  // FiLM
  return mac;
}

// ---------------------------------------------------------------- the two-level network

C2FNetImpl::C2FNetImpl(const ActorConfig& cfg, int tt, int td, int vocab, int bins)
    : c(cfg), text_tokens(tt), text_dim(td), rotation_bins(bins) {
  if (vocab > 0) lang_embed = register_module("lang_embed", torch::nn::Embedding(vocab, text_dim));
  const int C = c.c2f_channels;
  const int cond1 = text_dim + c.proprio_inputs(), cond2 = cond1 + 3 + C;  // proprio: tool_state.h
  level1 = register_module("level1", C2FLevel(c.c2f_grid, C, cond1));
  level2 = register_module("level2", C2FLevel(c.c2f_grid, C, cond2));
  head1 = register_module("head1", torch::nn::Linear(4 * C + C + cond2, c.head_hidden));
  head2 = register_module("head2", torch::nn::Linear(c.head_hidden, 3 * bins + 2));
}

C2FNetImpl::Level1Out C2FNetImpl::Level1(const torch::Tensor& voxels, const torch::Tensor& suction,
                                         const torch::Tensor& text, const torch::Tensor& at_voxel) {
  const int64_t B = voxels.size(0), D = c.c2f_grid, C = c.c2f_channels;
  torch::Tensor lang;
  if (text.scalar_type() == torch::kInt64) {
    // Mean of the instruction's token embeddings, padding excluded.
    auto mask = text.ne(0).to(torch::kFloat32).unsqueeze(-1);  // [B, L, 1]
    lang = (lang_embed(text) * mask).sum(1) / mask.sum(1).clamp_min(1.0);
  } else {
    lang = text.mean(1);
  }
  if (!c.use_language) lang = torch::zeros_like(lang);
  Level1Out out;
  out.lang_suction = torch::cat({lang, suction}, 1);
  auto o = level1(voxels, out.lang_suction);
  out.q = o.q;
  out.voxel = at_voxel.defined() ? at_voxel : o.q.detach().argmax(1);
  auto local = o.feats.gather(2, out.voxel.view({B, 1, 1}).expand({B, C, 1})).squeeze(2);  // [B, C]
  auto vx = out.voxel.div(D * D, "floor"), vy = out.voxel.div(D, "floor").remainder(D), vz = out.voxel.remainder(D);
  auto pos = (torch::stack({vx, vy, vz}, 1).to(torch::kFloat32) + 0.5) / double(D);  // [B, 3] in (0, 1)
  out.cond2 = torch::cat({out.lang_suction, pos, local}, 1);
  return out;
}

NetOutput C2FNetImpl::Level2(const torch::Tensor& voxels2, const Level1Out& l1, const torch::Tensor& at_voxel) {
  const int64_t B = voxels2.size(0), C = c.c2f_channels;
  auto o = level2(voxels2, l1.cond2);
  NetOutput out;
  out.translation = o.q;
  auto voxel = at_voxel.defined() ? at_voxel : o.q.detach().argmax(1);
  auto local = o.feats.gather(2, voxel.view({B, 1, 1}).expand({B, C, 1})).squeeze(2);
  auto hd = head2(torch::relu(head1(torch::cat({o.pooled, local, l1.cond2}, 1))));
  out.rotation = hd.narrow(1, 0, 3 * rotation_bins).view({B, 3, rotation_bins});
  out.suction = hd.narrow(1, 3 * rotation_bins, 2);
  return out;
}

double C2FNetImpl::FlopsPerSample() const {
  const double C = c.c2f_channels, cond2 = text_dim + 4 + C;
  double mac = level1->Macs() + level2->Macs();
  mac += (5 * C + cond2) * c.head_hidden + c.head_hidden * (3.0 * rotation_bins + 2);
  return 2 * mac;
}

// ---------------------------------------------------------------- policy helpers

Eigen::Vector3d PolicyImpl::C2FBoxCentre(int64_t level1_flat) const {
  return *actor_grid.IndexToCenter(actor_grid.UnflattenIndex(level1_flat));
}

void PolicyImpl::C2FBoxVoxelize(const PointCloud& cloud, const Eigen::Vector3d& centre, float* dense) {
  const Eigen::Vector3f c = centre.cast<float>();
  const Eigen::Vector3f lo = box_grid->bounds().min_m.cast<float>(), hi = box_grid->bounds().max_m.cast<float>();
  box_scratch.clear();
  const size_t n = cloud.size();
  const float* p = cloud.xyz.data();
  const uint8_t* rgb = cloud.rgb.data();
  for (size_t i = 0; i < n; ++i) {
    const float x = p[3 * i] - c.x(), y = p[3 * i + 1] - c.y(), z = p[3 * i + 2] - c.z();
    if (x < lo.x() || x > hi.x() || y < lo.y() || y > hi.y() || z < lo.z() || z > hi.z()) continue;
    box_scratch.xyz.insert(box_scratch.xyz.end(), {x, y, z});
    box_scratch.rgb.insert(box_scratch.rgb.end(), {rgb[3 * i], rgb[3 * i + 1], rgb[3 * i + 2]});
  }
  box_voxelizer->Voxelize(ViewOf(box_scratch), &box_sparse);
  box_voxelizer->ToDense(box_sparse, dense);
}

NetOutput PolicyImpl::C2FInfer(const torch::Tensor& voxels, const std::vector<const PointCloud*>& clouds,
                               const torch::Tensor& suction, const torch::Tensor& text,
                               std::vector<Eigen::Vector3d>* centres, torch::Tensor* level1_q) {
  auto l1 = c2f->Level1(voxels, suction, text);
  const int64_t B = voxels.size(0);
  auto voxels2 = torch::empty({B, box_grid->num_voxels(), kVoxelFeatures});
  auto chosen = l1.voxel.contiguous();
  const int64_t* idx = chosen.data_ptr<int64_t>();
  centres->clear();
  for (int64_t r = 0; r < B; ++r) {
    centres->push_back(C2FBoxCentre(idx[r]));
    C2FBoxVoxelize(*clouds[size_t(r)], centres->back(), voxels2[r].data_ptr<float>());
  }
  if (level1_q) *level1_q = l1.q;
  return c2f->Level2(voxels2, l1);
}

Prediction PolicyImpl::DecodeC2F(const NetOutput& out, const torch::Tensor& level1_q, const Eigen::Vector3d& centre,
                                 int64_t row) const {
  // Rotation and suction decode as for the perceiver; the translation fields are replaced.
  Prediction p = Decode(out, row);
  auto p1 = torch::softmax(level1_q[row], 0);
  const int64_t f1 = p1.argmax().item<int64_t>();
  auto p2 = torch::softmax(out.translation[row], 0);
  const int64_t f2 = p2.argmax().item<int64_t>();
  p.translation_confidence = p1[f1].item<float>() * p2[f2].item<float>();
  p.actor_voxel = actor_grid.UnflattenIndex(f1);
  const torch::Tensor logits2 = out.translation[row].contiguous();
  Eigen::Vector3d pos = centre + DecodeTranslation(*box_grid, logits2.data_ptr<float>(), f2, translation_decode);
  // A box at the edge of the bounds reaches outside them; the tool target stays inside.
  pos = pos.cwiseMax(cell.bounds.min_m).cwiseMin(cell.bounds.max_m);
  p.position_m = pos;
  Eigen::Vector3i cell_idx;
  if (!cell_grid.TryPointToIndex(p.position_m, &cell_idx)) cell_idx = cell_grid.dims() / 2;
  p.action.voxel = cell_idx;
  return p;
}

}  // namespace behact::actor
