// The event-driven HTTP server on its own tiny routes: limits (431, 413, 408, 429, 405),
// pipelining, streams, connection caps, TLS, and a starvation load (idle, slow and
// streaming connections held at once) under which /healthz and a POST still answer.
#include "gateway/http_server.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <httplib.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <poll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "gateway/raw_http_client.h"

namespace behact::gateway::http {
namespace {

using namespace std::chrono_literals;

using testing::Connect;
using testing::CountReplies;
using testing::Exchange;
using testing::ParseReplies;
using testing::RaiseFdLimit;
using testing::ReadUntil;
using testing::Reply;
using testing::RssKb;
using testing::SendAll;

std::string Get(const std::string& path) { return "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"; }

/// A server with a few routes, served on its own thread. /stream opens a Stream that the
/// test's `streams` collects; /echo echoes the body on the worker pool.
class TestServer {
 public:
  explicit TestServer(HttpServerOptions opts = {}) {
    Router r;
    r.Get(
        "/healthz", [](const Request&, Response& res) { res.SetContent(R"({"status":"ok"})", "application/json"); },
        Lane::kInline);
    r.Post("/echo", [this](const Request& req, Response& res) {
      ++posts;
      res.SetContent(req.body, "text/plain");
    });
    r.Get(R"(/items/([^/]+))", [](const Request& req, Response& res) { res.SetContent(req.matches[1], "text/plain"); });
    r.Get("/only-get", [](const Request&, Response& res) { res.SetContent("ok", "text/plain"); });
    r.Get("/query", [](const Request& req, Response& res) { res.SetContent(req.Param("q"), "text/plain"); });
    r.Get("/stream", [this](const Request&, Response& res) {
      auto s = std::make_shared<Stream>();
      s->Write(": open\n\n");
      {
        std::lock_guard<std::mutex> lock(mu);
        streams.push_back(s);
      }
      res.headers.Set("Cache-Control", "no-cache");
      res.content_type = "text/event-stream";
      res.stream = s;
    });
    server = std::make_unique<HttpServer>(std::move(r), std::move(opts), nullptr, [this](int) { ++responses; });
    auto p = server->Bind("127.0.0.1", 0);
    EXPECT_TRUE(p.ok()) << p.status().ToString();
    port = p.ok() ? *p : 0;
    thread = std::thread([this] { server->Serve(); });
  }
  ~TestServer() {
    server->Stop();
    thread.join();
  }
  size_t stream_count() {
    std::lock_guard<std::mutex> lock(mu);
    return streams.size();
  }

  std::unique_ptr<HttpServer> server;
  std::thread thread;
  int port = 0;
  std::atomic<int> posts{0}, responses{0};
  std::mutex mu;
  std::vector<std::shared_ptr<Stream>> streams;
};

TEST(HttpServer, AnswersRoutesWithMatchesAndQuery) {
  TestServer s;
  Reply r = Exchange(s.port, Get("/items/abc"));
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, "abc");
  r = Exchange(s.port, Get("/query?q=a%20b+c&x"));
  EXPECT_EQ(r.body, "a b c");
  r = Exchange(s.port, Get("/nothing-here"));
  EXPECT_EQ(r.status, 404);
  EXPECT_NE(r.body.find(R"("code":"not_found")"), std::string::npos) << r.body;
  r = Exchange(s.port, "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\n\r\nhello");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, "hello");
  r = Exchange(s.port,
               "POST /echo HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n3\r\nabc\r\n2\r\nde\r\n0\r\n\r\n");
  EXPECT_EQ(r.body, "abcde");
  EXPECT_GE(s.responses.load(), 5);
}

TEST(HttpServer, PreRoutingHookRunsBeforeTheBodyIsRead) {
  std::atomic<int> handled{0};
  std::atomic<size_t> body_seen_by_hook{1};
  Router r;
  r.Post("/echo", [&](const Request& req, Response& res) {
    ++handled;
    res.SetContent(req.body, "text/plain");
  });
  auto hook = [&](const Request& req, Response& res) {
    body_seen_by_hook = req.body.size();
    res.headers.Set("X-Checked", "yes");
    if (req.Header("x-key") == "open") return false;
    res.status = 401;
    res.SetContent(ErrorJson("unauthenticated", "no key"), "application/json");
    return true;
  };
  HttpServer server(std::move(r), {}, hook);
  auto port = server.Bind("127.0.0.1", 0);
  ASSERT_TRUE(port.ok());
  std::thread t([&] { server.Serve(); });
  // Refused on the header alone: the body (still unsent) is never waited for.
  Reply refused = Exchange(*port, "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n", 1, 3000ms);
  EXPECT_EQ(refused.status, 401);
  EXPECT_NE(refused.head.find("Connection: close"), std::string::npos);
  EXPECT_EQ(body_seen_by_hook.load(), 0u);
  Reply passed = Exchange(*port, "POST /echo HTTP/1.1\r\nHost: x\r\nX-Key: open\r\nContent-Length: 2\r\n\r\nhi");
  EXPECT_EQ(passed.status, 200);
  EXPECT_EQ(passed.body, "hi");
  EXPECT_NE(passed.head.find("X-Checked: yes"), std::string::npos);
  EXPECT_EQ(handled.load(), 1);
  server.Stop();
  t.join();
}

TEST(HttpServer, FullWorkerQueueIs503WithRetryAfterWhileInlineRoutesAnswer) {
  std::mutex mu;
  std::condition_variable cv;
  bool release = false;
  std::atomic<int> entered{0};
  Router r;
  r.Get(
      "/healthz", [](const Request&, Response& res) { res.SetContent("ok", "text/plain"); }, Lane::kInline);
  r.Get("/block", [&](const Request&, Response& res) {
    ++entered;
    std::unique_lock<std::mutex> lock(mu);
    cv.wait_for(lock, 10s, [&] { return release; });
    res.SetContent("done", "text/plain");
  });
  HttpServerOptions o;
  o.worker_threads = 1;
  o.max_queued_requests = 1;
  HttpServer server(std::move(r), o);
  auto port = server.Bind("127.0.0.1", 0);
  ASSERT_TRUE(port.ok());
  std::thread t([&] { server.Serve(); });
  const int a = Connect(*port), b = Connect(*port);
  ASSERT_TRUE(SendAll(a, Get("/block")));
  for (int i = 0; i < 500 && entered == 0; ++i) std::this_thread::sleep_for(10ms);
  ASSERT_TRUE(SendAll(b, Get("/block")));  // queued behind the first
  std::this_thread::sleep_for(100ms);
  Reply busy = Exchange(*port, Get("/block"));
  EXPECT_EQ(busy.status, 503);
  EXPECT_NE(busy.head.find("Retry-After: 1"), std::string::npos);
  EXPECT_EQ(Exchange(*port, Get("/healthz")).status, 200);
  {
    std::lock_guard<std::mutex> lock(mu);
    release = true;
  }
  cv.notify_all();
  EXPECT_EQ(ParseReplies(ReadUntil(a, [](const std::string& x) { return CountReplies(x) >= 1; }))[0].body, "done");
  EXPECT_EQ(ParseReplies(ReadUntil(b, [](const std::string& x) { return CountReplies(x) >= 1; }))[0].body, "done");
  EXPECT_EQ(server.stats().overloaded, 1u);
  ::close(a);
  ::close(b);
  server.Stop();
  t.join();
}

TEST(HttpServer, WrongMethodOnKnownRouteIs405WithAllow) {
  TestServer s;
  Reply r = Exchange(s.port, "POST /only-get HTTP/1.1\r\nHost: x\r\nContent-Length: 0\r\n\r\n");
  EXPECT_EQ(r.status, 405);
  EXPECT_NE(r.head.find("Allow: GET, HEAD, OPTIONS"), std::string::npos) << r.head;
  EXPECT_NE(r.body.find("method_not_allowed"), std::string::npos);
  r = Exchange(s.port, "DELETE /items/7 HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(r.status, 405);
}

// A path or method that is not valid UTF-8 reaches the error's JSON text: the answer carries
// U+FFFD in their place and the server goes on (writing it once threw and ended the process).
TEST(HttpServer, BytesThatAreNotUtf8InAnErrorAnswerAreReplaced) {
  TestServer s;
  Reply r = Exchange(s.port, "DELETE /items/%9A%C1 HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(r.status, 405);
  EXPECT_NE(r.body.find("/items/\xEF\xBF\xBD"), std::string::npos) << r.body;
  r = Exchange(s.port, "GET /none\x9a HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(r.status, 404);
  EXPECT_EQ(Exchange(s.port, Get("/healthz")).status, 200);
}

TEST(HttpServer, PipelinedRequestsAreAnsweredInOrder) {
  TestServer s;
  const int fd = Connect(s.port);
  ASSERT_GE(fd, 0);
  ASSERT_TRUE(SendAll(
      fd, Get("/items/first") + "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 3\r\n\r\nmid" + Get("/items/last")));
  const std::string raw = ReadUntil(fd, [](const std::string& b) { return CountReplies(b) >= 3; });
  ::close(fd);
  auto replies = ParseReplies(raw);
  ASSERT_EQ(replies.size(), 3u) << raw;
  EXPECT_EQ(replies[0].body, "first");
  EXPECT_EQ(replies[1].body, "mid");
  EXPECT_EQ(replies[2].body, "last");
}

TEST(HttpServer, TooManyOrTooLargeHeadersAre431) {
  HttpServerOptions o;
  o.max_header_count = 20;
  TestServer s(o);
  std::string req = "GET /healthz HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 25; ++i) req += "X-H" + std::to_string(i) + ": v\r\n";
  Reply r = Exchange(s.port, req + "\r\n");
  EXPECT_EQ(r.status, 431);
  EXPECT_NE(r.body.find("request_header_fields_too_large"), std::string::npos);
  r = Exchange(s.port, "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(20000, 'a') + "\r\n\r\n");
  EXPECT_EQ(r.status, 431);
  EXPECT_EQ(s.server->stats().header_limit, 2u);
  // Just under the limits passes.
  std::string ok = "GET /healthz HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 18; ++i) ok += "X-H" + std::to_string(i) + ": v\r\n";
  EXPECT_EQ(Exchange(s.port, ok + "\r\n").status, 200);
}

TEST(HttpServer, MillionHeaderFloodIsRefusedAndMemoryStaysFlat) {
  TestServer s;
  // Warm up: the first connections allocate the server's steady-state buffers.
  for (int i = 0; i < 5; ++i) ASSERT_EQ(Exchange(s.port, Get("/healthz")).status, 200);
  const long before_kb = RssKb();
  std::atomic<int> refused{0};
  for (int round = 0; round < 3; ++round) {
    const int fd = Connect(s.port);
    ASSERT_GE(fd, 0);
    std::string block;
    for (int i = 0; i < 1000; ++i) block += "X-Flood-" + std::to_string(i) + ": v\r\n";
    bool writable = SendAll(fd, "GET /healthz HTTP/1.1\r\nHost: x\r\n");
    // 1,000,000 headers (about 18 MB) unless the server stops reading or closes first.
    for (int i = 0; i < 1000 && writable; ++i) writable = SendAll(fd, block);
    const std::string raw = ReadUntil(
        fd, [](const std::string& b) { return CountReplies(b) >= 1; }, 3000ms);
    auto replies = ParseReplies(raw);
    if (!writable || (!replies.empty() && replies[0].status == 431)) ++refused;
    if (!replies.empty()) {
      EXPECT_EQ(replies[0].status, 431);
    }
    ::close(fd);
  }
  const long after_kb = RssKb();
  EXPECT_EQ(refused.load(), 3);
  EXPECT_LE(after_kb, before_kb + before_kb / 10 + 4096) << "VmRSS " << before_kb << " -> " << after_kb << " kB";
  EXPECT_EQ(Exchange(s.port, Get("/healthz")).status, 200);
}

TEST(HttpServer, OversizedBodyIs413) {
  HttpServerOptions o;
  o.max_body_bytes = 1024;
  TestServer s(o);
  Reply r = Exchange(s.port, "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 5000\r\n\r\n" + std::string(5000, 'a'));
  EXPECT_EQ(r.status, 413);
  EXPECT_NE(r.body.find("payload_too_large"), std::string::npos);
  std::string chunked = "POST /echo HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n";
  for (int i = 0; i < 5; ++i) chunked += "200\r\n" + std::string(512, 'b') + "\r\n";
  r = Exchange(s.port, chunked + "0\r\n\r\n");
  EXPECT_EQ(r.status, 413);
  EXPECT_EQ(s.posts.load(), 0);
  r = Exchange(s.port, "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 1024\r\n\r\n" + std::string(1024, 'a'));
  EXPECT_EQ(r.status, 200);
}

TEST(HttpServer, BurstFromOneAddressGets429WithRetryAfter) {
  HttpServerOptions o;
  o.rate_limit_per_s = 5;
  o.rate_limit_burst = 10;
  TestServer s(o);
  const int fd = Connect(s.port, 7);
  ASSERT_GE(fd, 0);
  std::string burst;
  for (int i = 0; i < 30; ++i) burst += Get("/items/x");
  ASSERT_TRUE(SendAll(fd, burst));
  auto replies = ParseReplies(ReadUntil(fd, [](const std::string& b) { return CountReplies(b) >= 30; }));
  ::close(fd);
  ASSERT_EQ(replies.size(), 30u);
  int ok = 0, limited = 0;
  for (const Reply& r : replies) {
    if (r.status == 200) ++ok;
    if (r.status == 429) {
      ++limited;
      EXPECT_NE(r.head.find("Retry-After: "), std::string::npos);
      EXPECT_NE(r.body.find(R"("code":"rate_limited")"), std::string::npos);
    }
  }
  // The burst allowance (10), plus at most the few tokens refilled while the burst is answered.
  EXPECT_GE(ok, 10);
  EXPECT_LE(ok, 15);
  EXPECT_EQ(ok + limited, 30);
  // /healthz is exempt, and another address has its own bucket.
  EXPECT_EQ(Exchange(s.port, Get("/healthz"), 7).status, 200);
  EXPECT_EQ(Exchange(s.port, Get("/items/y"), 8).status, 200);
  EXPECT_EQ(s.server->stats().rate_limited, static_cast<uint64_t>(limited));
}

TEST(HttpServer, IncompleteRequestGets408AndClose) {
  HttpServerOptions o;
  o.request_timeout = 300ms;
  TestServer s(o);
  const int fd = Connect(s.port);
  ASSERT_GE(fd, 0);
  ASSERT_TRUE(SendAll(fd, "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: a"));
  const std::string raw = ReadUntil(
      fd, [](const std::string&) { return false; }, 5000ms);  // until close
  ::close(fd);
  auto replies = ParseReplies(raw);
  ASSERT_EQ(replies.size(), 1u) << raw;
  EXPECT_EQ(replies[0].status, 408);
  EXPECT_NE(replies[0].head.find("Connection: close"), std::string::npos);
  EXPECT_EQ(s.server->stats().request_timeouts, 1u);
}

TEST(HttpServer, ConnectionsOverThePerAddressCapAreClosedAtAccept) {
  HttpServerOptions o;
  o.max_connections_per_address = 4;
  TestServer s(o);
  std::vector<int> held;
  for (int i = 0; i < 4; ++i) {
    held.push_back(Connect(s.port, 9));
    ASSERT_GE(held.back(), 0);
  }
  ASSERT_EQ(Exchange(s.port, Get("/healthz"), 9).status, 0) << "a fifth connection from 127.0.0.9 is refused";
  EXPECT_EQ(Exchange(s.port, Get("/healthz"), 10).status, 200) << "another address is not";
  EXPECT_EQ(s.server->stats().connections_refused_address, 1u);
  for (int fd : held) ::close(fd);
}

TEST(HttpServer, StreamsSeeClientCloseAndSlowReadersAreDropped) {
  HttpServerOptions o;
  o.max_stream_buffer_bytes = 64 * 1024;
  TestServer s(o);
  const int fd = Connect(s.port);
  ASSERT_GE(fd, 0);
  ASSERT_TRUE(SendAll(fd, Get("/stream")));
  std::string head = ReadUntil(fd, [](const std::string& b) { return b.find(": open") != std::string::npos; });
  EXPECT_NE(head.find("Transfer-Encoding: chunked"), std::string::npos) << head;
  EXPECT_NE(head.find("text/event-stream"), std::string::npos);
  ASSERT_EQ(s.stream_count(), 1u);
  auto stream = s.streams[0];
  EXPECT_TRUE(stream->Write("data: 1\n\n"));
  EXPECT_NE(ReadUntil(fd, [](const std::string& b) { return b.find("data: 1") != std::string::npos; }).find("data: 1"),
            std::string::npos);
  ::close(fd);
  for (int i = 0; i < 500 && !stream->closed(); ++i) std::this_thread::sleep_for(10ms);
  EXPECT_TRUE(stream->closed());
  EXPECT_FALSE(stream->Write("data: 2\n\n"));

  // A client that never reads: the producer's writes are refused once the bound is reached.
  const int slow = Connect(s.port);
  int rcv = 4096;
  setsockopt(slow, SOL_SOCKET, SO_RCVBUF, &rcv, sizeof(rcv));
  ASSERT_TRUE(SendAll(slow, Get("/stream")));
  for (int i = 0; i < 500 && s.stream_count() < 2; ++i) std::this_thread::sleep_for(10ms);
  ASSERT_EQ(s.stream_count(), 2u);
  auto second = s.streams[1];
  const std::string chunk(16 * 1024, 'x');
  bool refused = false;
  for (int i = 0; i < 20000 && !refused; ++i) {
    refused = !second->Write(chunk);
    if (i % 64 == 0) std::this_thread::sleep_for(1ms);
  }
  EXPECT_TRUE(refused);
  for (int i = 0; i < 500 && s.server->stats().streams_dropped == 0; ++i) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(s.server->stats().streams_dropped, 1u);
  ::close(slow);
}

TEST(HttpServer, HealthzAndPostsAnswerWhileIdleSlowAndStreamingConnectionsAreHeld) {
  RaiseFdLimit();
  rlimit lim{};
  getrlimit(RLIMIT_NOFILE, &lim);
  if (lim.rlim_cur < 3000) GTEST_SKIP() << "needs 3000 file descriptors, RLIMIT_NOFILE is " << lim.rlim_cur;
  TestServer s;  // default limits: 256 connections per address, so the load comes from 40 addresses
  std::vector<int> idle, slow, streams;
  for (int i = 0; i < 1000; ++i) {
    const int fd = Connect(s.port, 20 + i % 40);
    ASSERT_GE(fd, 0) << "idle connection " << i;
    idle.push_back(fd);
  }
  for (int i = 0; i < 100; ++i) {
    const int fd = Connect(s.port, 60 + i % 10);
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(SendAll(fd, Get("/stream")));
    streams.push_back(fd);
  }
  for (int i = 0; i < 200; ++i) {
    const int fd = Connect(s.port, 80 + i % 10);
    ASSERT_GE(fd, 0);
    slow.push_back(fd);
  }
  // Slow clients: one header byte each every 500 ms, never completing their request.
  std::atomic<bool> stop{false};
  std::thread dripper([&] {
    const std::string request = "GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: ";
    size_t at = 0;
    while (!stop) {
      for (int fd : slow) SendAll(fd, std::string(1, at < request.size() ? request[at] : 'a'));
      ++at;
      for (int i = 0; i < 50 && !stop; ++i) std::this_thread::sleep_for(10ms);
    }
  });
  for (int i = 0; i < 500 && s.stream_count() < 100; ++i) std::this_thread::sleep_for(10ms);
  ASSERT_EQ(s.stream_count(), 100u);
  for (int i = 0; i < 500 && s.server->stats().open_connections < 1300; ++i) std::this_thread::sleep_for(10ms);
  EXPECT_GE(s.server->stats().open_connections, 1300);

  // Spread over two seconds, so the slow clients drip several bytes meanwhile.
  int healthy = 0;
  for (int i = 0; i < 50; ++i) {
    std::this_thread::sleep_for(40ms);
    Reply r = Exchange(s.port, Get("/healthz"), 2, 5000ms);
    if (r.status == 200 && r.body == R"({"status":"ok"})") ++healthy;
  }
  EXPECT_EQ(healthy, 50);
  Reply post = Exchange(s.port, "POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 6\r\n\r\ncancel", 3, 5000ms);
  EXPECT_EQ(post.status, 200);
  EXPECT_EQ(post.body, "cancel");
  // The streams still deliver.
  for (auto& st : s.streams) EXPECT_TRUE(st->Write("data: tick\n\n"));
  EXPECT_NE(ReadUntil(streams[42], [](const std::string& b) { return b.find("data: tick") != std::string::npos; })
                .find("data: tick"),
            std::string::npos);
  stop = true;
  dripper.join();
  for (int fd : idle) ::close(fd);
  for (int fd : slow) ::close(fd);
  for (int fd : streams) ::close(fd);
}

/// A self-signed certificate and key for 127.0.0.1 written as PEM files under `dir`.
bool WriteSelfSigned(const std::string& dir) {
  EVP_PKEY* key = EVP_EC_gen("P-256");
  if (!key) return false;
  X509* cert = X509_new();
  ASN1_INTEGER_set(X509_get_serialNumber(cert), 1);
  X509_gmtime_adj(X509_getm_notBefore(cert), 0);
  X509_gmtime_adj(X509_getm_notAfter(cert), 3600);
  X509_set_pubkey(cert, key);
  X509_NAME* name = X509_get_subject_name(cert);
  X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC, reinterpret_cast<const unsigned char*>("127.0.0.1"), -1, -1, 0);
  X509_set_issuer_name(cert, name);
  bool ok = X509_sign(cert, key, EVP_sha256()) > 0;
  FILE* c = std::fopen((dir + "/cert.pem").c_str(), "w");
  FILE* k = std::fopen((dir + "/key.pem").c_str(), "w");
  ok = ok && c && k && PEM_write_X509(c, cert) == 1 &&
       PEM_write_PrivateKey(k, key, nullptr, nullptr, 0, nullptr, nullptr) == 1;
  if (c) std::fclose(c);
  if (k) std::fclose(k);
  X509_free(cert);
  EVP_PKEY_free(key);
  return ok;
}

TEST(HttpServer, ServesHttpsWithACertificate) {
  const std::string dir = ::testing::TempDir() + "/behact_http_tls_" + std::to_string(::getpid());
  std::filesystem::create_directories(dir);
  ASSERT_TRUE(WriteSelfSigned(dir));
  HttpServerOptions o;
  o.tls_cert_file = dir + "/cert.pem";
  o.tls_key_file = dir + "/key.pem";
  TestServer s(o);
  EXPECT_TRUE(s.server->tls());
  httplib::SSLClient client("127.0.0.1", s.port);
  client.enable_server_certificate_verification(false);
  client.set_read_timeout(5, 0);
  auto r = client.Get("/items/secure");
  ASSERT_TRUE(r) << httplib::to_string(r.error());
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body, "secure");
  auto p = client.Post("/echo", "over tls", "text/plain");
  ASSERT_TRUE(p);
  EXPECT_EQ(p->body, "over tls");
  // Plain HTTP to the TLS port gets no HTTP answer.
  EXPECT_EQ(Exchange(s.port, Get("/items/plain"), 1, 2000ms).status, 0);
  std::filesystem::remove_all(dir);

  HttpServerOptions bad;
  bad.tls_cert_file = dir + "/missing.pem";
  bad.tls_key_file = dir + "/missing.pem";
  HttpServer server(Router{}, bad);
  auto bound = server.Bind("127.0.0.1", 0);
  EXPECT_FALSE(bound.ok());
  EXPECT_NE(bound.status().message().find("certificate"), std::string::npos) << bound.status().message();
}

TEST(HttpServer, ServesStaticFilesWithoutTraversal) {
  const std::string dir = ::testing::TempDir() + "/behact_http_static_" + std::to_string(::getpid());
  std::filesystem::create_directories(dir + "/web");
  std::ofstream(dir + "/web/index.html") << "<html>index</html>";
  std::ofstream(dir + "/web/app.js") << "let x = 1;";
  std::ofstream(dir + "/secret.txt") << "secret";
  HttpServerOptions o;
  o.static_dir = dir + "/web";
  TestServer s(o);
  Reply r = Exchange(s.port, Get("/"));
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, "<html>index</html>");
  EXPECT_NE(r.head.find("Content-Type: text/html"), std::string::npos);
  r = Exchange(s.port, Get("/app.js"));
  EXPECT_NE(r.head.find("Content-Type: text/javascript"), std::string::npos);
  EXPECT_EQ(Exchange(s.port, Get("/../secret.txt")).status, 404);
  EXPECT_EQ(Exchange(s.port, Get("/%2e%2e/secret.txt")).status, 404);
  EXPECT_EQ(Exchange(s.port, Get("/missing.css")).status, 404);
  const int fd = Connect(s.port);
  ASSERT_TRUE(SendAll(fd, "HEAD /app.js HTTP/1.1\r\nHost: x\r\n\r\n"));
  const std::string head = ReadUntil(fd, [](const std::string& b) { return b.find("\r\n\r\n") != std::string::npos; });
  ::close(fd);
  EXPECT_EQ(head.rfind("HTTP/1.1 200", 0), 0u) << head;
  EXPECT_NE(head.find("Content-Length: 10"), std::string::npos) << head;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace behact::gateway::http
