#pragma once
/// An MCAP file writer (https://mcap.dev/spec, major version 0), written from the format's
/// specification: leading magic, Header, a data section of Schema and Channel records and
/// Message records grouped in uncompressed Chunks, each Chunk followed by one MessageIndex record
/// per channel it holds, DataEnd with the CRC32 of the data section, a summary section (Schema,
/// Channel, Statistics and ChunkIndex records) with one SummaryOffset record per group, the
/// Footer with the summary's CRC32, and the closing magic. CRCs are zlib's crc32. This is the
/// layout @mcap/core's McapIndexedReader (Foxglove's reader) reads through the summary, and
/// McapStreamReader reads front to back.
///
/// Thread safety: every method may be called from any thread (one mutex). Records reach the
/// file when a chunk fills up and at Close(); a file not closed has no summary and no footer.
/// Failure: a write error (DATA_LOSS, "<path>: writing the MCAP file failed: <strerror>") is kept
/// and returned by every later call.

#include <cstdint>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "services/common/status.h"

namespace behact::mcap {

struct McapWriterOptions {
  /// The Header's profile: "ros2" for ROS 2 CDR data with ros2msg schemas.
  std::string profile = "ros2";
  /// The Header's library: who wrote the file.
  std::string library = "behact";
  /// A chunk is written once its records reach this many bytes.
  size_t chunk_size_bytes = 4 << 20;
};

/// Counts of what a closed file holds (the Statistics record).
struct McapStatistics {
  uint64_t message_count = 0;
  uint32_t chunk_count = 0;
  uint64_t message_start_time_ns = 0;
  uint64_t message_end_time_ns = 0;
  std::map<uint16_t, uint64_t> channel_message_counts;
};

class McapWriter {
 public:
  /// Creates (truncates) `path` and writes the magic and the Header. INVALID_ARGUMENT for an
  /// empty path; FAILED_PRECONDITION naming the path and the system's reason when it cannot be
  /// created (a missing or read-only folder).
  static StatusOr<std::unique_ptr<McapWriter>> Open(const std::string& path, const McapWriterOptions& options = {});
  ~McapWriter();  ///< Close() when still open (its error is logged, not returned)
  McapWriter(const McapWriter&) = delete;
  McapWriter& operator=(const McapWriter&) = delete;

  /// Registers a schema (`encoding` e.g. "ros2msg"; `data` its text) and returns its id (>= 1).
  /// The same name, encoding and data return the same id.
  StatusOr<uint16_t> AddSchema(const std::string& name, const std::string& encoding, const std::string& data);
  /// Registers a channel of `schema_id` and returns its id. INVALID_ARGUMENT for an unknown
  /// schema or an empty topic; ALREADY_EXISTS for a topic already registered.
  StatusOr<uint16_t> AddChannel(uint16_t schema_id, const std::string& topic, const std::string& message_encoding,
                                const std::map<std::string, std::string>& metadata = {});

  /// Appends one message to `channel`. Times are nanoseconds since the Unix epoch: `log_time_ns`
  /// when it was recorded, `publish_time_ns` when it was published. INVALID_ARGUMENT for an
  /// unknown channel; FAILED_PRECONDITION after Close().
  Status Write(uint16_t channel, uint64_t log_time_ns, uint64_t publish_time_ns, const uint8_t* data, size_t size);
  Status Write(uint16_t channel, uint64_t log_time_ns, uint64_t publish_time_ns, const std::vector<uint8_t>& data) {
    return Write(channel, log_time_ns, publish_time_ns, data.data(), data.size());
  }

  /// Writes the last chunk, DataEnd, the summary and the footer, and closes the file.
  /// FAILED_PRECONDITION when already closed; the write error when one happened.
  Status Close();

  const std::string& path() const { return path_; }
  /// What has been written so far.
  McapStatistics statistics() const;

 private:
  struct Schema {
    uint16_t id;
    std::string name, encoding, data;
  };
  struct Channel {
    uint16_t id, schema_id;
    std::string topic, message_encoding;
    std::map<std::string, std::string> metadata;
    uint32_t sequence = 0;
  };
  struct ChunkIndex {
    uint64_t start_time, end_time, chunk_start_offset, chunk_length;
    std::map<uint16_t, uint64_t> message_index_offsets;
    uint64_t message_index_length, uncompressed_size;
  };

  McapWriter(std::string path, std::FILE* file, McapWriterOptions options);
  /// Appends raw bytes to the file and the data CRC (while in the data section).
  Status Emit(const std::string& bytes);
  Status FlushChunkLocked();
  Status CloseLocked();

  const std::string path_;
  const McapWriterOptions options_;

  mutable std::mutex mu_;  // guards everything below
  std::FILE* file_;
  bool closed_ = false;
  Status error_;           // the first write error
  uint64_t offset_ = 0;    // bytes written to the file
  uint32_t data_crc_ = 0;  // running crc32 of the file up to the current offset
  std::vector<Schema> schemas_;
  std::vector<Channel> channels_;
  std::vector<ChunkIndex> chunk_indexes_;
  McapStatistics stats_;
  // The open chunk: its records, message time range, and per channel (log time, offset) entries.
  std::string chunk_;
  uint64_t chunk_start_time_ = 0, chunk_end_time_ = 0;
  bool chunk_has_messages_ = false;
  std::map<uint16_t, std::vector<std::pair<uint64_t, uint64_t>>> chunk_index_;
};

}  // namespace behact::mcap
