// The shared token and TLS on a real gRPC server (the health service) on loopback: a call
// without the token or with a wrong one is UNAUTHENTICATED, with it the call is answered; a
// token without TLS is refused on a non-loopback address; token files are checked.
#include "services/common/grpc_security.h"

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>

#include "grpc/health/v1/health.grpc.pb.h"
#include "services/common/child_process.h"
#include "services/common/secrets.h"

namespace behact::grpc_security {
namespace {

std::string TempFile(const std::string& name, const std::string& text, mode_t mode) {
  const std::string dir = ::testing::TempDir() + "/behact_grpc_security_" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/" + name;
  std::ofstream(path, std::ios::trunc) << text;
  ::chmod(path.c_str(), mode);
  return path;
}

grpc::Status Check(const std::shared_ptr<grpc::Channel>& channel) {
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckRequest req;
  grpc::health::v1::HealthCheckResponse resp;
  grpc::Status s = stub->Check(&ctx, req, &resp);
  if (s.ok() && resp.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    return {grpc::StatusCode::INTERNAL, "not serving"};
  }
  return s;
}

/// Answers SERVING and counts the calls that reached it.
class CountingHealth final : public grpc::health::v1::Health::Service {
 public:
  grpc::Status Check(grpc::ServerContext*, const grpc::health::v1::HealthCheckRequest*,
                     grpc::health::v1::HealthCheckResponse* resp) override {
    ++calls;
    resp->set_status(grpc::health::v1::HealthCheckResponse::SERVING);
    return grpc::Status::OK;
  }
  std::atomic<int> calls{0};
};

struct TestServer {
  explicit TestServer(const std::shared_ptr<grpc::ServerCredentials>& creds) {
    grpc::ServerBuilder b;
    b.AddListeningPort("127.0.0.1:0", creds, &port);
    b.RegisterService(&health);
    server = b.BuildAndStart();
  }
  ~TestServer() {
    if (server) server->Shutdown();
  }
  CountingHealth health;
  std::string address() const { return "127.0.0.1:" + std::to_string(port); }
  int port = 0;
  std::unique_ptr<grpc::Server> server;
};

TEST(GrpcSecurity, ACallWithoutTheTokenIsUnauthenticatedAndWithItAnswered) {
  const std::string token_file = TempFile("token", "  0123456789abcdef\n", 0600);
  auto server_creds = Credentials::Load({.token_file = token_file});
  ASSERT_TRUE(server_creds.ok()) << server_creds.status().ToString();
  EXPECT_EQ(server_creds->token(), "0123456789abcdef");
  auto creds = server_creds->ServerCredentials("127.0.0.1:0");
  ASSERT_TRUE(creds.ok()) << creds.status().ToString();
  TestServer server(*creds);
  ASSERT_NE(server.port, 0);

  const grpc::Status none = Check(Credentials().Channel(server.address()));
  EXPECT_EQ(none.error_code(), grpc::StatusCode::UNAUTHENTICATED) << none.error_message();
  EXPECT_EQ(none.error_message(), "missing 'authorization: Bearer <token>' metadata");

  auto wrong = Credentials::Load({.token_file = TempFile("wrong", "0123456789abcdeX", 0600)});
  ASSERT_TRUE(wrong.ok());
  const grpc::Status bad = Check(wrong->Channel(server.address()));
  EXPECT_EQ(bad.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(bad.error_message(), "wrong bearer token");

  EXPECT_EQ(server.health.calls.load(), 0) << "a refused call never reaches the handler";

  const grpc::Status ok = Check(server_creds->Channel(server.address()));
  EXPECT_TRUE(ok.ok()) << ok.error_code() << " " << ok.error_message();
  EXPECT_EQ(server.health.calls.load(), 1);
}

TEST(GrpcSecurity, WithoutATokenTheServerIsInsecureAsBefore) {
  auto creds = Credentials().ServerCredentials("127.0.0.1:0");
  ASSERT_TRUE(creds.ok());
  TestServer server(*creds);
  ASSERT_NE(server.port, 0);
  EXPECT_TRUE(Check(Credentials().Channel(server.address())).ok());
}

TEST(GrpcSecurity, ATokenInClearIsRefusedOffLoopbackAndFilesAreChecked) {
  auto c = Credentials::Load({.token_file = TempFile("token2", "abc", 0600)});
  ASSERT_TRUE(c.ok());
  auto off = c->ServerCredentials("0.0.0.0:50051");
  ASSERT_FALSE(off.ok());
  EXPECT_EQ(off.status().message(),
            "--grpc-token-file on the non-loopback address 0.0.0.0:50051 needs --tls-cert and --tls-key: a token "
            "sent in clear can be read on the network");
  EXPECT_TRUE(c->ServerCredentials("[::1]:0").ok());

  const std::string open = TempFile("open", "abc", 0644);
  auto world = Credentials::Load({.token_file = open});
  ASSERT_FALSE(world.ok());
  EXPECT_EQ(world.status().message(), "--grpc-token-file: secret file " + open +
                                          " may be read or written by other users (chmod 600 " + open + ")");
  EXPECT_TRUE(ReadSecretFile(TempFile("group", "abc", 0640)).ok()) << "group access is allowed";
  EXPECT_EQ(
      ReadSecretFile(TempFile("empty", " \n", 0600)).status().message(),
      "secret file " + ::testing::TempDir() + "/behact_grpc_security_" + std::to_string(getpid()) + "/empty is empty");
  EXPECT_FALSE(ReadSecretFile(TempFile("spaces", "a b", 0600)).ok());
  EXPECT_FALSE(ReadSecretFile("/nonexistent/token").ok());
  EXPECT_FALSE(Credentials::Load({.tls_cert = open}).ok()) << "a certificate needs its key";
}

/// Runs openssl with `args` in `dir`; false when it fails (or is not installed).
bool Openssl(const std::string& dir, const std::vector<std::string>& args) {
  process::ChildProcess p;
  std::vector<std::string> argv = {"/bin/sh", "-c", "cd '" + dir + "' && exec openssl \"$@\"", "openssl"};
  argv.insert(argv.end(), args.begin(), args.end());
  process::ChildOptions o;
  o.forward_output = false;
  o.merge_stderr = true;
  o.keep_output = true;
  if (!p.Start(argv, o).ok()) return false;
  const int code = p.Wait();
  if (code != 0) ADD_FAILURE() << "openssl failed: " << p.Output();
  return code == 0;
}

/// A test CA, and a server and a client certificate it signed (EC P-256, one day).
std::string MakeCertificates() {
  const std::string dir = ::testing::TempDir() + "/behact_grpc_tls_" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/server.ext") << "subjectAltName=IP:127.0.0.1,DNS:localhost\n";
  const std::vector<std::string> ec = {"-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"};
  auto req = [&](const std::string& name, const std::string& cn, std::vector<std::string> extra) {
    std::vector<std::string> a = {"req"};
    a.insert(a.end(), extra.begin(), extra.end());
    a.insert(a.end(), ec.begin(), ec.end());
    a.insert(a.end(), {"-keyout", name + ".key", "-subj", "/CN=" + cn});
    return a;
  };
  bool ok = Openssl(dir, [&] {
    auto a = req("ca", "behact test CA", {"-x509", "-days", "1"});
    a.insert(a.end(), {"-out", "ca.pem"});
    return a;
  }());
  for (const std::string name : {"server", "client"}) {
    auto a = req(name, name == "server" ? "localhost" : "behact-client", {});
    a.insert(a.end(), {"-out", name + ".csr"});
    ok = ok && Openssl(dir, a);
    std::vector<std::string> sign = {"x509",   "-req",   "-in",        name + ".csr",     "-CA",
                                     "ca.pem", "-CAkey", "ca.key",     "-CAcreateserial", "-days",
                                     "1",      "-out",   name + ".pem"};
    if (name == "server") sign.insert(sign.end(), {"-extfile", "server.ext"});
    ok = ok && Openssl(dir, sign);
  }
  for (const char* key : {"ca.key", "server.key", "client.key"}) ::chmod((dir + "/" + key).c_str(), 0600);
  return ok ? dir : "";
}

TEST(GrpcSecurity, TlsAndMutualTlsWithTheTokenOnTop) {
  if (access("/usr/bin/openssl", X_OK) != 0) GTEST_SKIP() << "openssl is not installed";
  const std::string d = MakeCertificates();
  ASSERT_FALSE(d.empty());
  const std::string token_file = TempFile("tls-token", "tls-t0ken", 0600);

  // TLS with the token: a client that trusts the CA but sends no token is refused.
  auto server =
      Credentials::Load({.token_file = token_file, .tls_cert = d + "/server.pem", .tls_key = d + "/server.key"});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto creds = server->ServerCredentials("0.0.0.0:0");
  ASSERT_TRUE(creds.ok()) << "with TLS a token may leave loopback: " << creds.status().ToString();
  {
    TestServer s(*creds);
    ASSERT_NE(s.port, 0);
    EXPECT_EQ(Check(Credentials().Channel(s.address())).error_code(), grpc::StatusCode::UNAVAILABLE)
        << "a plaintext client cannot talk to a TLS server";
    auto trusting = Credentials::Load({.tls_ca = d + "/ca.pem"});
    ASSERT_TRUE(trusting.ok());
    EXPECT_EQ(Check(trusting->Channel(s.address())).error_code(), grpc::StatusCode::UNAUTHENTICATED);
    auto full = Credentials::Load({.token_file = token_file, .tls_ca = d + "/ca.pem"});
    ASSERT_TRUE(full.ok());
    const grpc::Status ok = Check(full->Channel(s.address()));
    EXPECT_TRUE(ok.ok()) << ok.error_message();
    EXPECT_EQ(s.health.calls.load(), 1);
  }

  // Mutual TLS: the server asks for a client certificate signed by the CA.
  auto mtls = ServerCredentialsFor(
      {.tls_cert = d + "/server.pem", .tls_key = d + "/server.key", .tls_ca = d + "/ca.pem"}, "127.0.0.1:0");
  ASSERT_TRUE(mtls.ok()) << mtls.status().ToString();
  TestServer s(*mtls);
  ASSERT_NE(s.port, 0);
  auto no_cert = Credentials::Load({.tls_ca = d + "/ca.pem"});
  ASSERT_TRUE(no_cert.ok());
  EXPECT_FALSE(Check(no_cert->Channel(s.address())).ok()) << "no client certificate";
  auto with_cert =
      Credentials::Load({.tls_cert = d + "/client.pem", .tls_key = d + "/client.key", .tls_ca = d + "/ca.pem"});
  ASSERT_TRUE(with_cert.ok());
  const grpc::Status ok = Check(with_cert->Channel(s.address()));
  EXPECT_TRUE(ok.ok()) << ok.error_message();
  EXPECT_EQ(s.health.calls.load(), 1);
}

TEST(Secrets, LoopbackAddressesAndConstantTimeEquals) {
  for (const char* a : {"127.0.0.1", "127.1.2.3", "localhost", "::1", "[::1]"}) EXPECT_TRUE(IsLoopbackAddress(a)) << a;
  for (const char* a : {"0.0.0.0", "::", "10.0.0.5", "192.168.1.2", "127.0.0.1.evil.com", "example.com", ""}) {
    EXPECT_FALSE(IsLoopbackAddress(a)) << a;
  }
  EXPECT_TRUE(ConstantTimeEquals("s3cret", "s3cret"));
  EXPECT_FALSE(ConstantTimeEquals("s3cret", "s3creT"));
  EXPECT_FALSE(ConstantTimeEquals("s3cret", "s3cre"));
}

}  // namespace
}  // namespace behact::grpc_security
