#include "services/mcap/mcap_writer.h"

#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include "services/common/log.h"

namespace behact::mcap {
namespace {

constexpr char kMagic[] = "\x89MCAP0\r\n";
constexpr size_t kMagicSize = 8;

enum Opcode : uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kChunk = 0x06,
  kMessageIndex = 0x07,
  kChunkIndex = 0x08,
  kStatistics = 0x0B,
  kSummaryOffset = 0x0E,
  kDataEnd = 0x0F,
};

// Little-endian primitives, strings (uint32 length + bytes) and maps (uint32 byte length +
// entries), as every MCAP record field is encoded.
void PutU8(std::string* o, uint8_t v) { o->push_back(static_cast<char>(v)); }
void PutU16(std::string* o, uint16_t v) {
  for (int i = 0; i < 2; ++i) o->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
void PutU32(std::string* o, uint32_t v) {
  for (int i = 0; i < 4; ++i) o->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
void PutU64(std::string* o, uint64_t v) {
  for (int i = 0; i < 8; ++i) o->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
void PutString(std::string* o, const std::string& s) {
  PutU32(o, static_cast<uint32_t>(s.size()));
  o->append(s);
}
void PutStringMap(std::string* o, const std::map<std::string, std::string>& m) {
  std::string body;
  for (const auto& [k, v] : m) {
    PutString(&body, k);
    PutString(&body, v);
  }
  PutU32(o, static_cast<uint32_t>(body.size()));
  o->append(body);
}
void PutU16U64Map(std::string* o, const std::map<uint16_t, uint64_t>& m) {
  PutU32(o, static_cast<uint32_t>(m.size() * 10));
  for (const auto& [k, v] : m) {
    PutU16(o, k);
    PutU64(o, v);
  }
}

// opcode + uint64 content length + content.
std::string Record(Opcode op, const std::string& content) {
  std::string r;
  r.reserve(9 + content.size());
  PutU8(&r, op);
  PutU64(&r, content.size());
  r.append(content);
  return r;
}

uint32_t Crc(uint32_t crc, const std::string& bytes) {
  // zlib's crc32 takes uInt lengths; feed large buffers in pieces.
  const auto* p = reinterpret_cast<const Bytef*>(bytes.data());
  size_t left = bytes.size();
  while (left > 0) {
    const uInt n = static_cast<uInt>(std::min<size_t>(left, 1u << 30));
    crc = static_cast<uint32_t>(crc32(crc, p, n));
    p += n;
    left -= n;
  }
  return crc;
}

std::string SchemaRecord(uint16_t id, const std::string& name, const std::string& encoding, const std::string& data) {
  std::string c;
  PutU16(&c, id);
  PutString(&c, name);
  PutString(&c, encoding);
  PutString(&c, data);  // uint32 length-prefixed bytes
  return Record(kSchema, c);
}

std::string ChannelRecord(uint16_t id, uint16_t schema_id, const std::string& topic, const std::string& encoding,
                          const std::map<std::string, std::string>& metadata) {
  std::string c;
  PutU16(&c, id);
  PutU16(&c, schema_id);
  PutString(&c, topic);
  PutString(&c, encoding);
  PutStringMap(&c, metadata);
  return Record(kChannel, c);
}

}  // namespace

StatusOr<std::unique_ptr<McapWriter>> McapWriter::Open(const std::string& path, const McapWriterOptions& options) {
  if (path.empty()) return InvalidArgumentError("an MCAP file needs a path");
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return FailedPreconditionError(path + ": cannot create the MCAP file: " + std::strerror(errno));
  std::unique_ptr<McapWriter> w(new McapWriter(path, f, options));
  std::string head(kMagic, kMagicSize);
  std::string header;
  PutString(&header, options.profile);
  PutString(&header, options.library);
  head += Record(kHeader, header);
  BEHACT_RETURN_IF_ERROR(w->Emit(head));
  return w;
}

McapWriter::McapWriter(std::string path, std::FILE* file, McapWriterOptions options)
    : path_(std::move(path)), options_(std::move(options)), file_(file) {}

McapWriter::~McapWriter() {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_) return;
  if (Status s = CloseLocked(); !s.ok()) log::Error("mcap.close_failed", {{"path", path_}, {"error", s.message()}});
}

Status McapWriter::Emit(const std::string& bytes) {
  if (!error_.ok()) return error_;
  if (!bytes.empty() && std::fwrite(bytes.data(), 1, bytes.size(), file_) != bytes.size()) {
    error_ = DataLossError(path_ + ": writing the MCAP file failed: " + std::strerror(errno));
    return error_;
  }
  data_crc_ = Crc(data_crc_, bytes);
  offset_ += bytes.size();
  return Status::Ok();
}

StatusOr<uint16_t> McapWriter::AddSchema(const std::string& name, const std::string& encoding,
                                         const std::string& data) {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_) return FailedPreconditionError(path_ + ": the MCAP file is closed");
  if (name.empty()) return InvalidArgumentError("an MCAP schema needs a name");
  for (const Schema& s : schemas_) {
    if (s.name == name && s.encoding == encoding && s.data == data) return s.id;
  }
  if (schemas_.size() >= 0xFFFE) return ResourceExhaustedError("too many MCAP schemas");
  const auto id = static_cast<uint16_t>(schemas_.size() + 1);
  schemas_.push_back({id, name, encoding, data});
  // Inside the open chunk, so that a stream reader meets it before the first message using it.
  chunk_ += SchemaRecord(id, name, encoding, data);
  return id;
}

StatusOr<uint16_t> McapWriter::AddChannel(uint16_t schema_id, const std::string& topic,
                                          const std::string& message_encoding,
                                          const std::map<std::string, std::string>& metadata) {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_) return FailedPreconditionError(path_ + ": the MCAP file is closed");
  if (topic.empty()) return InvalidArgumentError("an MCAP channel needs a topic");
  if (schema_id == 0 || schema_id > schemas_.size()) {
    return InvalidArgumentError("MCAP channel " + topic + ": unknown schema id " + std::to_string(schema_id));
  }
  for (const Channel& c : channels_) {
    if (c.topic == topic) return Status(StatusCode::kAlreadyExists, "MCAP channel " + topic + " already exists");
  }
  if (channels_.size() >= 0xFFFF) return ResourceExhaustedError("too many MCAP channels");
  const auto id = static_cast<uint16_t>(channels_.size());
  channels_.push_back({id, schema_id, topic, message_encoding, metadata});
  stats_.channel_message_counts[id] = 0;
  chunk_ += ChannelRecord(id, schema_id, topic, message_encoding, metadata);
  return id;
}

Status McapWriter::Write(uint16_t channel, uint64_t log_time_ns, uint64_t publish_time_ns, const uint8_t* data,
                         size_t size) {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_) return FailedPreconditionError(path_ + ": the MCAP file is closed");
  if (!error_.ok()) return error_;
  if (channel >= channels_.size()) {
    return InvalidArgumentError("MCAP: unknown channel id " + std::to_string(channel));
  }
  Channel& ch = channels_[channel];
  std::string content;
  content.reserve(22 + size);
  PutU16(&content, channel);
  PutU32(&content, ch.sequence++);
  PutU64(&content, log_time_ns);
  PutU64(&content, publish_time_ns);
  content.append(reinterpret_cast<const char*>(data), size);
  chunk_index_[channel].emplace_back(log_time_ns, chunk_.size());
  chunk_ += Record(kMessage, content);
  if (!chunk_has_messages_) {
    chunk_start_time_ = chunk_end_time_ = log_time_ns;
    chunk_has_messages_ = true;
  } else {
    chunk_start_time_ = std::min(chunk_start_time_, log_time_ns);
    chunk_end_time_ = std::max(chunk_end_time_, log_time_ns);
  }
  if (stats_.message_count == 0) {
    stats_.message_start_time_ns = stats_.message_end_time_ns = log_time_ns;
  } else {
    stats_.message_start_time_ns = std::min(stats_.message_start_time_ns, log_time_ns);
    stats_.message_end_time_ns = std::max(stats_.message_end_time_ns, log_time_ns);
  }
  ++stats_.message_count;
  ++stats_.channel_message_counts[channel];
  if (chunk_.size() >= options_.chunk_size_bytes) return FlushChunkLocked();
  return Status::Ok();
}

Status McapWriter::FlushChunkLocked() {
  if (chunk_.empty()) return Status::Ok();
  std::string content;
  PutU64(&content, chunk_start_time_);
  PutU64(&content, chunk_end_time_);
  PutU64(&content, chunk_.size());  // uncompressed size
  PutU32(&content, Crc(0, chunk_));
  PutString(&content, "");  // no compression
  PutU64(&content, chunk_.size());
  content += chunk_;
  ChunkIndex index{};
  index.start_time = chunk_start_time_;
  index.end_time = chunk_end_time_;
  index.chunk_start_offset = offset_;
  index.uncompressed_size = chunk_.size();
  const std::string chunk_record = Record(kChunk, content);
  index.chunk_length = chunk_record.size();
  BEHACT_RETURN_IF_ERROR(Emit(chunk_record));
  // One MessageIndex per channel with messages in the chunk, entries in log-time order.
  std::string indexes;
  for (auto& [channel, entries] : chunk_index_) {
    std::stable_sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::string c;
    PutU16(&c, channel);
    PutU32(&c, static_cast<uint32_t>(entries.size() * 16));
    for (const auto& [time, off] : entries) {
      PutU64(&c, time);
      PutU64(&c, off);
    }
    index.message_index_offsets[channel] = offset_ + indexes.size();
    indexes += Record(kMessageIndex, c);
  }
  index.message_index_length = indexes.size();
  BEHACT_RETURN_IF_ERROR(Emit(indexes));
  chunk_indexes_.push_back(std::move(index));
  ++stats_.chunk_count;
  chunk_.clear();
  chunk_index_.clear();
  chunk_has_messages_ = false;
  chunk_start_time_ = chunk_end_time_ = 0;
  return Status::Ok();
}

Status McapWriter::Close() {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_) return FailedPreconditionError(path_ + ": the MCAP file is already closed");
  return CloseLocked();
}

Status McapWriter::CloseLocked() {
  closed_ = true;
  Status s = FlushChunkLocked();
  if (s.ok()) {
    std::string data_end;
    PutU32(&data_end, data_crc_);
    s = Emit(Record(kDataEnd, data_end));
  }
  if (s.ok()) {
    // The summary: one group per record kind, each announced by a SummaryOffset record.
    const uint64_t summary_start = offset_;
    std::string summary;
    std::vector<std::pair<Opcode, std::pair<uint64_t, uint64_t>>> groups;  // opcode, (start, length)
    const auto group = [&](Opcode op, const std::string& records) {
      if (records.empty()) return;
      groups.push_back({op, {summary_start + summary.size(), records.size()}});
      summary += records;
    };
    std::string records;
    for (const Schema& sc : schemas_) records += SchemaRecord(sc.id, sc.name, sc.encoding, sc.data);
    group(kSchema, records);
    records.clear();
    for (const Channel& c : channels_) {
      records += ChannelRecord(c.id, c.schema_id, c.topic, c.message_encoding, c.metadata);
    }
    group(kChannel, records);
    {
      std::string c;
      PutU64(&c, stats_.message_count);
      PutU16(&c, static_cast<uint16_t>(schemas_.size()));
      PutU32(&c, static_cast<uint32_t>(channels_.size()));
      PutU32(&c, 0);  // attachments
      PutU32(&c, 0);  // metadata
      PutU32(&c, stats_.chunk_count);
      PutU64(&c, stats_.message_start_time_ns);
      PutU64(&c, stats_.message_end_time_ns);
      PutU16U64Map(&c, stats_.channel_message_counts);
      group(kStatistics, Record(kStatistics, c));
    }
    records.clear();
    for (const ChunkIndex& ci : chunk_indexes_) {
      std::string c;
      PutU64(&c, ci.start_time);
      PutU64(&c, ci.end_time);
      PutU64(&c, ci.chunk_start_offset);
      PutU64(&c, ci.chunk_length);
      PutU16U64Map(&c, ci.message_index_offsets);
      PutU64(&c, ci.message_index_length);
      PutString(&c, "");
      PutU64(&c, ci.uncompressed_size);  // compressed size: the same, uncompressed
      PutU64(&c, ci.uncompressed_size);
      records += Record(kChunkIndex, c);
    }
    group(kChunkIndex, records);
    const uint64_t summary_offset_start = summary_start + summary.size();
    for (const auto& [op, range] : groups) {
      std::string c;
      PutU8(&c, op);
      PutU64(&c, range.first);
      PutU64(&c, range.second);
      summary += Record(kSummaryOffset, c);
    }
    // The footer's CRC covers the summary and summary offset sections and the footer up to
    // (and including) its summary_offset_start field.
    std::string footer;
    PutU8(&footer, kFooter);
    PutU64(&footer, 8 + 8 + 4);
    PutU64(&footer, summary_start);
    PutU64(&footer, summary_offset_start);
    PutU32(&footer, Crc(Crc(0, summary), footer));
    s = Emit(summary + footer + std::string(kMagic, kMagicSize));
  }
  if (std::fclose(file_) != 0 && s.ok()) {
    s = DataLossError(path_ + ": closing the MCAP file failed: " + std::strerror(errno));
  }
  file_ = nullptr;
  if (!s.ok() && error_.ok()) error_ = s;
  return s;
}

McapStatistics McapWriter::statistics() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

}  // namespace behact::mcap
