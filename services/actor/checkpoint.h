#pragma once
/// The actor's checkpoint file (RUN_DIR/model.pt, models/*.pt): a magic line, the JSON metadata
/// (format, config, text encoder, training state), the model's and the optimizer's LibTorch
/// archives, and an FNV-1a 64 checksum over all of it. Torch-free: the archives are opaque bytes.

#include <string>

#include <nlohmann/json.hpp>

#include "services/common/status.h"

namespace behact::actor {

/// Writes PATH.tmp, fsyncs it, renames it over `path` and fsyncs the directory, so that a crash
/// leaves either the old file or the new one. INTERNAL naming the file when a step fails.
Status WriteCheckpointFile(const std::string& path, const nlohmann::json& meta, const std::string& model_bytes,
                           const std::string& optimizer_bytes);

struct CheckpointContents {
  nlohmann::json meta;
  std::string model_bytes, optimizer_bytes;
};

/// NOT_FOUND for a missing file; DATA_LOSS ("corrupt checkpoint PATH: ...") for a bad header, a
/// checksum mismatch (truncated or modified), bad section lengths or unparsable metadata.
StatusOr<CheckpointContents> ReadCheckpointFile(const std::string& path);

}  // namespace behact::actor
