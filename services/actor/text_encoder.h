#pragma once
/// Internal to services/actor: the instruction encoders of the actor's networks (LibTorch). A
/// TextEncoder is not thread-safe; its policy serialises calls (Policy::Predict holds its lock).

#include <map>
#include <memory>
#include <string>
#include <vector>

#include <torch/script.h>
#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include "services/actor/actor_config.h"
#include "services/common/status.h"

namespace behact::actor {

/// Turns an instruction into either token ids (int64 [L], embedded inside the network and
/// trained with it) or frozen token features (float [L, dim]).
class TextEncoder {
 public:
  virtual ~TextEncoder() = default;
  virtual std::string name() const = 0;
  virtual int tokens() const = 0;
  virtual int dim() const = 0;
  /// True when Encode returns ids that the network embeds (trainable encoder).
  virtual bool trainable() const = 0;
  virtual int vocab_size() const { return 0; }
  virtual StatusOr<torch::Tensor> Encode(const std::string& text) = 0;
  virtual nlohmann::json ToJson() const = 0;
};

/// Word tokens: lower-cased, split on anything but letters and digits. Id 0 = <pad>, 1 = <unk>.
class TokenTextEncoder : public TextEncoder {
 public:
  TokenTextEncoder(std::vector<std::string> vocab, int tokens, int dim, bool closed);
  static std::vector<std::string> Words(const std::string& text);
  static std::vector<std::string> BuildVocab(const std::vector<std::string>& texts);
  std::string name() const override {
    return closed_ ? "token (closed vocabulary)" : "token (<unk> for unknown words)";
  }
  int tokens() const override { return tokens_; }
  int dim() const override { return dim_; }
  bool trainable() const override { return true; }
  int vocab_size() const override { return int(vocab_.size()) + 2; }
  StatusOr<torch::Tensor> Encode(const std::string& text) override;
  nlohmann::json ToJson() const override;
  const std::vector<std::string>& vocab() const { return vocab_; }

 private:
  std::vector<std::string> vocab_;
  std::map<std::string, int64_t> ids_;
  int tokens_, dim_;
  bool closed_;
};

/// A frozen TorchScript module with forward(List[str]) -> Tensor[B, tokens, dim] (e.g. CLIP's
/// text transformer wrapped with its tokenizer, 77 x 512). Results are cached per text.
class TorchScriptTextEncoder : public TextEncoder {
 public:
  static StatusOr<std::unique_ptr<TorchScriptTextEncoder>> Load(const std::string& path, int tokens, int dim);
  std::string name() const override { return "torchscript:" + path_; }
  int tokens() const override { return tokens_; }
  int dim() const override { return dim_; }
  bool trainable() const override { return false; }
  StatusOr<torch::Tensor> Encode(const std::string& text) override;
  nlohmann::json ToJson() const override;

 private:
  TorchScriptTextEncoder() = default;
  std::string path_;
  int tokens_ = 77, dim_ = 512;
  torch::jit::Module module_;
  std::map<std::string, torch::Tensor> cache_;
};

/// Builds the text encoder described by `c.text`: "token" with the vocabulary `vocab`, or
/// "torchscript" loaded from c.text.path (NOT_FOUND / INVALID_ARGUMENT naming the file).
StatusOr<std::unique_ptr<TextEncoder>> MakeTextEncoder(const ActorConfig& c, const std::vector<std::string>& vocab);

}  // namespace behact::actor
