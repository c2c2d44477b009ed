#include "services/actor/actor_config.h"

#include <algorithm>

#include "services/common/config.h"

namespace behact::actor {

Status ActorConfig::Validate() const {
  auto bad = [&](const std::string& m) { return InvalidArgumentError("actor preset '" + name + "': " + m); };
  if (architecture != "perceiver" && architecture != "c2farm") return bad("architecture must be perceiver or c2farm");
  if (c2farm()) {
    // Two stride-2 stages: the grid must divide by 4.
    if (c2f_grid < 8 || c2f_grid % 4 != 0) return bad("c2f_grid must be a multiple of 4, >= 8");
    if (!(c2f_crop_fraction > 0) || c2f_crop_fraction > 1) return bad("c2f_crop_fraction must be in (0, 1]");
    if (c2f_channels < 1 || head_hidden < 1) return bad("network sizes must be positive");
  }
  if (grid_dims < 2 || patch < 1 || grid_dims % patch != 0) return bad("patch must divide grid_dims");
  if (stem_channels < 1 || patch_dim < 1 || proprio_dim < 1 || num_latents < 1 || latent_dim < 1 || depth < 0 ||
      heads < 1 || up_channels < 1 || head_hidden < 1) {
    return bad("network sizes must be positive");
  }
  if (latent_dim % heads != 0) return bad("latent_dim must be a multiple of heads");
  if (text.type != "token" && text.type != "torchscript") return bad("text_encoder.type must be token or torchscript");
  if (text.type == "torchscript" && text.path.empty()) return bad("text_encoder.path is required for torchscript");
  if (text.tokens < 1 || text.dim < 1) return bad("text_encoder tokens/dim must be positive");
  if (text.unknown_words != "error" && text.unknown_words != "unk") return bad("text_encoder.unknown_words: error|unk");
  if (refine_channels < 0) return bad("refine_channels must be >= 0");
  if (tool_prior && !tool_state) return bad("tool_prior needs tool_state");
  if (object_prior && refine_channels < 1) return bad("object_prior needs refine_channels > 0");
  if (!(object_prior_get_loss >= 0)) return bad("object_prior_get_loss must be >= 0");
  if (refine_levels < 0 || refine_levels > 4 || (refine_levels > 0 && grid_dims % (1 << refine_levels) != 0)) {
    return bad("refine_levels must be 0..4 with grid_dims divisible by 2^refine_levels");
  }
  if (training.lr_schedule != "cosine" && training.lr_schedule != "constant") {
    return bad("training.lr_schedule must be cosine or constant");
  }
  if (training.warmup_steps < 0 || training.snapshot_every < 0) return bad("bad training values");
  if (training.batch_size < 1 || training.steps < 0 || !(training.learning_rate > 0)) return bad("bad training values");
  return Status::Ok();
}

nlohmann::json ActorConfig::ToJson() const {
  nlohmann::json j = {{"name", name},
                      {"architecture", architecture},
                      {"c2f_grid", c2f_grid},
                      {"c2f_crop_fraction", c2f_crop_fraction},
                      {"c2f_channels", c2f_channels},
                      {"grid_dims", grid_dims},
                      {"patch", patch},
                      {"stem_channels", stem_channels},
                      {"patch_dim", patch_dim},
                      {"proprio_dim", proprio_dim},
                      {"num_latents", num_latents},
                      {"latent_dim", latent_dim},
                      {"depth", depth},
                      {"heads", heads},
                      {"up_channels", up_channels},
                      {"head_hidden", head_hidden},
                      {"refine_channels", refine_channels},
                      {"refine_levels", refine_levels},
                      {"film", film},
                      {"tool_state", tool_state},
                      {"tool_prior", tool_prior},
                      {"object_prior", object_prior},
                      {"object_prior_get_loss", object_prior_get_loss},
                      {"use_language", use_language},
                      {"text_encoder",
                       {{"type", text.type},
                        {"path", text.path},
                        {"tokens", text.tokens},
                        {"dim", text.dim},
                        {"unknown_words", text.unknown_words}}},
                      {"training",
                       {{"steps", training.steps},
                        {"batch_size", training.batch_size},
                        {"learning_rate", training.learning_rate},
                        {"weight_decay", training.weight_decay},
                        {"validate_every", training.validate_every},
                        {"checkpoint_every", training.checkpoint_every},
                        {"augment", training.augment},
                        {"augment_translation_fraction", training.augment_translation_fraction},
                        {"augment_yaw_deg", training.augment_yaw_deg},
                        {"val_fraction", training.val_fraction},
                        {"lr_schedule", training.lr_schedule},
                        {"warmup_steps", training.warmup_steps},
                        {"snapshot_every", training.snapshot_every},
                        {"augment_no_yaw", training.augment_no_yaw}}}};
  // The one supported anchor map, named so that the checkpoint says what its network reads.
  if (object_prior) j["object_prior_map"] = "stem";
  return j;
}

namespace {

// Options of network variants that no shipped model uses: a preset or checkpoint that turns one on
// names a network this build cannot construct, so it is refused rather than silently built without it.
Status RefuseUnsupportedOptions(const ConfigReader& r, const ActorConfig& c) {
  for (const char* key : {"tool_offsets", "tool_offsets_gate", "tool_offsets_q"}) {
    Status e;
    if (r.GetBoolOr(key, false, &e)) {
      return r.Error(key,
                     "the tool-offset channels are not supported (no shipped model uses them); set it false or "
                     "remove it");
    }
    if (!e.ok()) return e;
  }
  if (c.object_prior) {
    // Absent, the key meant the anchor map over the refined features.
    Status e;
    const std::string map = r.GetStringOr("object_prior_map", "refined", &e);
    if (!e.ok()) return e;
    if (map != "stem") {
      return r.Error("object_prior_map", "'" + map +
                                             "' is not supported: the object prior's anchor map reads the "
                                             "stem features (\"stem\", what the shipped models use)");
    }
  }
  return Status::Ok();
}

}  // namespace

StatusOr<ActorConfig> ActorConfigFromJson(const nlohmann::json& j, const std::string& source) {
  ConfigReader r(j, source);
  ActorConfig c;
  Status e;
  c.name = r.GetStringOr("name", c.name, &e);
  c.architecture = r.GetStringOr("architecture", "perceiver", &e);  // absent in early checkpoints
  c.c2f_grid = r.GetIntOr("c2f_grid", c.c2f_grid, &e);
  c.c2f_crop_fraction = r.GetDoubleOr("c2f_crop_fraction", c.c2f_crop_fraction, &e);
  c.c2f_channels = r.GetIntOr("c2f_channels", c.c2f_channels, &e);
  c.grid_dims = r.GetIntOr("grid_dims", c.grid_dims, &e);
  c.patch = r.GetIntOr("patch", c.patch, &e);
  c.stem_channels = r.GetIntOr("stem_channels", c.stem_channels, &e);
  c.patch_dim = r.GetIntOr("patch_dim", c.patch_dim, &e);
  c.proprio_dim = r.GetIntOr("proprio_dim", c.proprio_dim, &e);
  c.num_latents = r.GetIntOr("num_latents", c.num_latents, &e);
  c.latent_dim = r.GetIntOr("latent_dim", c.latent_dim, &e);
  c.depth = r.GetIntOr("depth", c.depth, &e);
  c.heads = r.GetIntOr("heads", c.heads, &e);
  c.up_channels = r.GetIntOr("up_channels", c.up_channels, &e);
  c.head_hidden = r.GetIntOr("head_hidden", c.head_hidden, &e);
  c.refine_channels = r.GetIntOr("refine_channels", 0, &e);  // absent in early checkpoints
  c.refine_levels = r.GetIntOr("refine_levels", 0, &e);
  c.film = r.GetBoolOr("film", false, &e);
  c.tool_state = r.GetBoolOr("tool_state", false, &e);
  c.tool_prior = r.GetBoolOr("tool_prior", false, &e);
  c.object_prior = r.GetBoolOr("object_prior", false, &e);
  c.object_prior_get_loss = r.GetDoubleOr("object_prior_get_loss", 0.0, &e);
  c.use_language = r.GetBoolOr("use_language", c.use_language, &e);
  c.text.type = r.GetStringOr("text_encoder.type", c.text.type, &e);
  c.text.path = r.GetStringOr("text_encoder.path", c.text.path, &e);
  c.text.tokens = r.GetIntOr("text_encoder.tokens", c.text.tokens, &e);
  c.text.dim = r.GetIntOr("text_encoder.dim", c.text.dim, &e);
  c.text.unknown_words = r.GetStringOr("text_encoder.unknown_words", c.text.unknown_words, &e);
  auto& t = c.training;
  t.steps = r.GetIntOr("training.steps", t.steps, &e);
  t.batch_size = r.GetIntOr("training.batch_size", t.batch_size, &e);
  t.learning_rate = r.GetDoubleOr("training.learning_rate", t.learning_rate, &e);
  t.weight_decay = r.GetDoubleOr("training.weight_decay", t.weight_decay, &e);
  t.validate_every = r.GetIntOr("training.validate_every", t.validate_every, &e);
  t.checkpoint_every = r.GetIntOr("training.checkpoint_every", t.checkpoint_every, &e);
  t.augment = r.GetBoolOr("training.augment", t.augment, &e);
  t.augment_translation_fraction =
      r.GetDoubleOr("training.augment_translation_fraction", t.augment_translation_fraction, &e);
  t.augment_yaw_deg = r.GetDoubleOr("training.augment_yaw_deg", t.augment_yaw_deg, &e);
  t.val_fraction = r.GetDoubleOr("training.val_fraction", t.val_fraction, &e);
  t.lr_schedule = r.GetStringOr("training.lr_schedule", "constant", &e);
  t.warmup_steps = r.GetIntOr("training.warmup_steps", 0, &e);
  t.snapshot_every = r.GetIntOr("training.snapshot_every", t.snapshot_every, &e);
  if (const nlohmann::json* list = r.Find("training.augment_no_yaw")) {
    const bool texts = list->is_array() && std::all_of(list->begin(), list->end(), [](const nlohmann::json& b) {
                         return b.is_string() && !b.get_ref<const std::string&>().empty();
                       });
    if (!texts) return r.Error("training.augment_no_yaw", "must be an array of behavior texts");
    t.augment_no_yaw = list->get<std::vector<std::string>>();
  }
  if (!e.ok()) return e;
  BEHACT_RETURN_IF_ERROR(RefuseUnsupportedOptions(r, c));
  BEHACT_RETURN_IF_ERROR(c.Validate());
  return c;
}

StatusOr<ActorConfig> LoadActorConfig(const std::string& path) {
  const std::string resolved = ResolveProjectPath(path);
  BEHACT_ASSIGN_OR_RETURN(nlohmann::json j, LoadJsonFile(resolved));
  return ActorConfigFromJson(j, path);
}

}  // namespace behact::actor
