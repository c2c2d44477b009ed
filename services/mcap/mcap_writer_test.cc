// The MCAP writer's files read back record by record: magic, Header, chunks whose CRC and
// message indexes match their messages, DataEnd's CRC of the data section, the summary with its
// offsets and CRC, the Footer; and the ros2msg schema texts.
#include "services/mcap/mcap_writer.h"

#include <unistd.h>
#include <zlib.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "services/mcap/ros2_definitions.h"

namespace behact::mcap {
namespace {

// A little-endian cursor over a byte string; every read past the end fails the test.
class Reader {
 public:
  Reader(const std::string& b, size_t off, size_t end) : b_(b), off_(off), end_(end) {}
  uint64_t U(int n) {
    EXPECT_LE(off_ + n, end_);
    if (off_ + n > end_) return 0;
    uint64_t v = 0;
    for (int i = 0; i < n; ++i) v |= static_cast<uint64_t>(static_cast<uint8_t>(b_[off_ + i])) << (8 * i);
    off_ += n;
    return v;
  }
  std::string Bytes(size_t n) {
    EXPECT_LE(off_ + n, end_);
    if (off_ + n > end_) return "";
    std::string s = b_.substr(off_, n);
    off_ += n;
    return s;
  }
  std::string Str() { return Bytes(U(4)); }
  size_t off() const { return off_; }
  bool done() const { return off_ >= end_; }

 private:
  const std::string& b_;
  size_t off_, end_;
};

struct Rec {
  uint8_t op;
  size_t start;  // offset of the opcode
  size_t body;   // offset of the content
  uint64_t len;  // content length
};

std::vector<Rec> Records(const std::string& b, size_t from, size_t to) {
  std::vector<Rec> out;
  Reader r(b, from, to);
  while (!r.done()) {
    Rec rec;
    rec.start = r.off();
    rec.op = static_cast<uint8_t>(r.U(1));
    rec.len = r.U(8);
    rec.body = r.off();
    r.Bytes(rec.len);
    out.push_back(rec);
    if (::testing::Test::HasFailure()) break;
  }
  return out;
}

uint32_t Crc(const std::string& s, size_t from, size_t to) {
  return static_cast<uint32_t>(crc32(0, reinterpret_cast<const Bytef*>(s.data() + from), static_cast<uInt>(to - from)));
}

std::string ReadFile(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "/mcap_writer_test_" + std::to_string(getpid()) + "_" + name;
}

const std::string kMagic("\x89MCAP0\r\n", 8);

TEST(McapWriterTest, FileReadsBackRecordByRecord) {
  const std::string path = TempPath("ok.mcap");
  McapWriterOptions options;
  options.chunk_size_bytes = 256;  // several chunks
  auto w = McapWriter::Open(path, options);
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  auto schema = (*w)->AddSchema("std_msgs/msg/String", "ros2msg", "string data\n");
  ASSERT_TRUE(schema.ok());
  EXPECT_EQ(*schema, 1);
  auto a = (*w)->AddChannel(*schema, "/a", "cdr");
  auto b = (*w)->AddChannel(*schema, "/b", "cdr", {{"k", "v"}});
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ((*w)->AddChannel(*schema, "/a", "cdr").status().code(), StatusCode::kAlreadyExists);
  EXPECT_EQ((*w)->AddChannel(7, "/c", "cdr").status().code(), StatusCode::kInvalidArgument);
  // Payloads that say which message they are: channel, index.
  std::map<std::pair<uint16_t, uint64_t>, std::string> sent;  // (channel, log time) -> payload
  for (int i = 0; i < 40; ++i) {
    const uint16_t ch = i % 3 == 0 ? *b : *a;
    const uint64_t t = 1'000'000'000ull + 10'000'000ull * i;
    const std::string payload = "msg-" + std::to_string(ch) + "-" + std::to_string(i);
    sent[{ch, t}] = payload;
    ASSERT_TRUE((*w)->Write(ch, t, t - 5, reinterpret_cast<const uint8_t*>(payload.data()), payload.size()).ok());
  }
  EXPECT_EQ((*w)->Write(9, 1, 1, nullptr, 0).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE((*w)->Close().ok());
  EXPECT_EQ((*w)->Close().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ((*w)->Write(*a, 1, 1, nullptr, 0).code(), StatusCode::kFailedPrecondition);

  const std::string f = ReadFile(path);
  ASSERT_GT(f.size(), 2 * kMagic.size());
  EXPECT_EQ(f.substr(0, 8), kMagic);
  EXPECT_EQ(f.substr(f.size() - 8), kMagic);

  // Footer: the last record before the closing magic, 20 bytes of content.
  const size_t footer_at = f.size() - 8 - (1 + 8 + 20);
  Reader fr(f, footer_at, f.size() - 8);
  ASSERT_EQ(fr.U(1), 0x02u);
  ASSERT_EQ(fr.U(8), 20u);
  const uint64_t summary_start = fr.U(8);
  const uint64_t summary_offset_start = fr.U(8);
  const uint32_t summary_crc = static_cast<uint32_t>(fr.U(4));
  EXPECT_EQ(summary_crc, Crc(f, summary_start, footer_at + 1 + 8 + 16));

  // Data section: Header, chunks each followed by their message indexes, DataEnd.
  const std::vector<Rec> data = Records(f, 8, summary_start);
  ASSERT_GE(data.size(), 3u);
  ASSERT_EQ(data.front().op, 0x01);
  Reader hr(f, data.front().body, data.front().body + data.front().len);
  EXPECT_EQ(hr.Str(), "ros2");
  EXPECT_EQ(hr.Str(), "behact");
  ASSERT_EQ(data.back().op, 0x0F);
  ASSERT_EQ(data.back().len, 4u);
  EXPECT_EQ(Reader(f, data.back().body, data.back().body + 4).U(4), Crc(f, 0, data.back().start));

  std::map<std::pair<uint16_t, uint64_t>, std::string> got;
  std::map<size_t, size_t> chunk_starts;  // chunk offset -> record length
  std::map<size_t, uint16_t> message_index_at;
  int chunks = 0;
  bool saw_schema = false, saw_channels = false;
  for (size_t i = 1; i + 1 < data.size(); ++i) {
    const Rec& rec = data[i];
    if (rec.op == 0x07) {
      message_index_at[rec.start] = static_cast<uint16_t>(Reader(f, rec.body, rec.body + 2).U(2));
      continue;
    }
    ASSERT_EQ(rec.op, 0x06) << "record " << i;
    ++chunks;
    chunk_starts[rec.start] = 9 + rec.len;
    Reader cr(f, rec.body, rec.body + rec.len);
    const uint64_t t0 = cr.U(8), t1 = cr.U(8), usize = cr.U(8);
    const uint32_t crc = static_cast<uint32_t>(cr.U(4));
    EXPECT_EQ(cr.Str(), "");
    const uint64_t rsize = cr.U(8);
    EXPECT_EQ(rsize, usize);
    const size_t records_at = cr.off();
    EXPECT_EQ(crc, Crc(f, records_at, records_at + rsize));
    std::map<uint16_t, std::vector<std::pair<uint64_t, uint64_t>>> offsets;  // from the chunk's messages
    for (const Rec& in : Records(f, records_at, records_at + rsize)) {
      Reader mr(f, in.body, in.body + in.len);
      if (in.op == 0x03) {
        EXPECT_EQ(mr.U(2), 1u);
        EXPECT_EQ(mr.Str(), "std_msgs/msg/String");
        EXPECT_EQ(mr.Str(), "ros2msg");
        EXPECT_EQ(mr.Str(), "string data\n");
        saw_schema = true;
        continue;
      }
      if (in.op == 0x04) {
        saw_channels = true;
        continue;
      }
      ASSERT_EQ(in.op, 0x05);
      const uint16_t ch = static_cast<uint16_t>(mr.U(2));
      mr.U(4);  // sequence
      const uint64_t log = mr.U(8), pub = mr.U(8);
      EXPECT_EQ(pub + 5, log);
      EXPECT_GE(log, t0);
      EXPECT_LE(log, t1);
      got[{ch, log}] = mr.Bytes(in.len - 22);
      offsets[ch].push_back({log, in.start - records_at});
    }
    // The message indexes right after the chunk list exactly these messages.
    size_t j = i + 1;
    for (; j + 1 < data.size() && data[j].op == 0x07; ++j) {
      Reader ir(f, data[j].body, data[j].body + data[j].len);
      const uint16_t ch = static_cast<uint16_t>(ir.U(2));
      const uint64_t n = ir.U(4) / 16;
      std::vector<std::pair<uint64_t, uint64_t>> entries;
      for (uint64_t k = 0; k < n; ++k) {
        const uint64_t t = ir.U(8);
        entries.push_back({t, ir.U(8)});
      }
      EXPECT_EQ(entries, offsets[ch]) << "channel " << ch;
      offsets.erase(ch);
    }
    EXPECT_TRUE(offsets.empty());
  }
  EXPECT_TRUE(saw_schema);
  EXPECT_TRUE(saw_channels);
  EXPECT_GE(chunks, 3);
  EXPECT_EQ(got, sent);

  // Summary: schemas, channels, statistics, chunk indexes, then one SummaryOffset per group.
  std::map<uint8_t, std::pair<uint64_t, uint64_t>> groups;
  int chunk_indexes = 0;
  for (const Rec& rec : Records(f, summary_start, footer_at)) {
    Reader r(f, rec.body, rec.body + rec.len);
    if (rec.start >= summary_offset_start) {
      ASSERT_EQ(rec.op, 0x0E);
      const uint8_t op = static_cast<uint8_t>(r.U(1));
      const uint64_t start = r.U(8);
      groups[op] = {start, r.U(8)};
      continue;
    }
    if (rec.op == 0x0B) {
      EXPECT_EQ(r.U(8), 40u);  // messages
      EXPECT_EQ(r.U(2), 1u);   // schemas
      EXPECT_EQ(r.U(4), 2u);   // channels
      r.U(4);
      r.U(4);
      EXPECT_EQ(r.U(4), static_cast<uint64_t>(chunks));
      EXPECT_EQ(r.U(8), 1'000'000'000u);
      EXPECT_EQ(r.U(8), 1'000'000'000u + 390'000'000u);
      EXPECT_EQ(r.U(4), 20u);  // two (uint16, uint64) entries
      std::map<uint64_t, uint64_t> counts;
      for (int k = 0; k < 2; ++k) {
        const uint64_t ch = r.U(2);
        counts[ch] = r.U(8);
      }
      EXPECT_EQ(counts[*a], 26u);
      EXPECT_EQ(counts[*b], 14u);
    } else if (rec.op == 0x08) {
      ++chunk_indexes;
      r.U(8);
      r.U(8);
      const uint64_t start = r.U(8), length = r.U(8);
      ASSERT_TRUE(chunk_starts.count(start)) << start;
      EXPECT_EQ(chunk_starts[start], length);
      const uint64_t map_len = r.U(4);
      for (uint64_t k = 0; k < map_len / 10; ++k) {
        const uint16_t ch = static_cast<uint16_t>(r.U(2));
        const uint64_t at = r.U(8);
        ASSERT_TRUE(message_index_at.count(at)) << at;
        EXPECT_EQ(message_index_at[at], ch);
      }
    } else {
      EXPECT_TRUE(rec.op == 0x03 || rec.op == 0x04) << int(rec.op);
    }
  }
  EXPECT_EQ(chunk_indexes, chunks);
  for (uint8_t op : {0x03, 0x04, 0x0B, 0x08}) {
    ASSERT_TRUE(groups.count(op)) << int(op);
    // Each group's range holds only records of its opcode.
    for (const Rec& rec : Records(f, groups[op].first, groups[op].first + groups[op].second)) EXPECT_EQ(rec.op, op);
  }
  std::filesystem::remove(path);
}

TEST(McapWriterTest, EmptyFileIsStillComplete) {
  const std::string path = TempPath("empty.mcap");
  auto w = McapWriter::Open(path);
  ASSERT_TRUE(w.ok());
  ASSERT_TRUE((*w)->Close().ok());
  const std::string f = ReadFile(path);
  EXPECT_EQ(f.substr(0, 8), kMagic);
  EXPECT_EQ(f.substr(f.size() - 8), kMagic);
  std::filesystem::remove(path);
}

TEST(McapWriterTest, UnwritablePathIsAClearError) {
  auto w = McapWriter::Open("/nonexistent-dir/x/y.mcap");
  ASSERT_FALSE(w.ok());
  EXPECT_EQ(w.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(w.status().message().find("/nonexistent-dir/x/y.mcap"), std::string::npos);
  EXPECT_NE(w.status().message().find("No such file"), std::string::npos) << w.status().message();
  EXPECT_EQ(McapWriter::Open("").status().code(), StatusCode::kInvalidArgument);
}

TEST(McapWriterTest, FullDiskIsReportedByWriteOrClose) {
  if (access("/dev/full", W_OK) != 0) GTEST_SKIP() << "no /dev/full on this machine";
  McapWriterOptions options;
  options.chunk_size_bytes = 16;
  auto w = McapWriter::Open("/dev/full", options);
  Status s = w.ok() ? Status::Ok() : w.status();
  if (w.ok()) {
    auto sc = (*w)->AddSchema("std_msgs/msg/String", "ros2msg", "string data\n");
    auto ch = (*w)->AddChannel(*sc, "/a", "cdr");
    const std::string payload(100000, 'x');
    for (int i = 0; i < 10 && s.ok(); ++i) {
      s = (*w)->Write(*ch, i, i, reinterpret_cast<const uint8_t*>(payload.data()), payload.size());
    }
    Status c = (*w)->Close();
    if (s.ok()) s = c;
  }
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/dev/full"), std::string::npos) << s.message();
}

TEST(Ros2DefinitionsTest, EverySchemaNamesEachDependencyOnce) {
  const std::string sep = std::string(80, '=') + "\nMSG: ";
  for (const std::string& type : KnownRos2Types()) {
    auto s = Ros2MsgSchema(type);
    ASSERT_TRUE(s.ok()) << type;
    EXPECT_EQ(Ros2TypeName(type), type);
    // Every "pkg/Type name" field whose type is in another package has its MSG section.
    size_t pos = 0;
    std::map<std::string, int> sections;
    while ((pos = s->find(sep, pos)) != std::string::npos) {
      pos += sep.size();
      sections[s->substr(pos, s->find('\n', pos) - pos)]++;
    }
    for (const auto& [name, n] : sections) EXPECT_EQ(n, 1) << type << " " << name;
    if (s->find("std_msgs/Header header") != std::string::npos) {
      EXPECT_EQ(sections.count("std_msgs/Header"), 1u) << type;
      EXPECT_EQ(sections.count("builtin_interfaces/Time"), 1u) << type;
    }
  }
  auto image = Ros2MsgSchema("sensor_msgs/Image");
  ASSERT_TRUE(image.ok());
  EXPECT_EQ(image->rfind("std_msgs/Header header\n\nuint32 height\nuint32 width\nstring encoding\n", 0), 0u);
  auto tf = Ros2MsgSchema("tf2_msgs/msg/TFMessage");
  ASSERT_TRUE(tf.ok());
  for (const char* dep : {"geometry_msgs/TransformStamped", "geometry_msgs/Transform", "geometry_msgs/Vector3",
                          "geometry_msgs/Quaternion", "std_msgs/Header", "builtin_interfaces/Time"}) {
    EXPECT_NE(tf->find(sep + dep + "\n"), std::string::npos) << dep;
  }
  auto traj = Ros2MsgSchema("trajectory_msgs/msg/JointTrajectory");
  ASSERT_TRUE(traj.ok());
  EXPECT_NE(traj->find(sep + "trajectory_msgs/JointTrajectoryPoint\n"), std::string::npos);
  EXPECT_NE(traj->find(sep + "builtin_interfaces/Duration\n"), std::string::npos);
  EXPECT_EQ(Ros2MsgSchema("nav_msgs/msg/Odometry").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Ros2TypeName("std_msgs/String"), "std_msgs/msg/String");
}

}  // namespace
}  // namespace behact::mcap
