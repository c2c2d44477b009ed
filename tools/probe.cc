#include "tools/probe.h"

#include <chrono>
#include <cstdio>
#include <string>

#include <grpcpp/grpcpp.h>
#include <httplib.h>

#include "grpc/health/v1/health.grpc.pb.h"
#include "services/common/cli.h"
#include "services/common/grpc_security.h"

namespace behact::tools {
namespace {

int ProbeGrpc(const std::string& rest, int timeout_ms, const grpc_security::Credentials& credentials) {
  const size_t slash = rest.find('/');
  const std::string target = rest.substr(0, slash);
  const std::string service = slash == std::string::npos ? "" : rest.substr(slash + 1);
  auto channel = credentials.Channel(target);
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(timeout_ms));
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  const grpc::Status s = stub->Check(&ctx, req, &resp);
  if (!s.ok()) {
    std::fprintf(stderr, "probe: grpc://%s: %s\n", rest.c_str(), s.error_message().c_str());
    return 1;
  }
  if (resp.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
    std::fprintf(stderr, "probe: grpc://%s: not serving\n", rest.c_str());
    return 1;
  }
  return 0;
}

int ProbeHttp(const std::string& rest, int timeout_ms) {
  const size_t slash = rest.find('/');
  const std::string host_port = rest.substr(0, slash);
  const std::string path = slash == std::string::npos ? "/" : rest.substr(slash);
  httplib::Client client("http://" + host_port);
  client.set_connection_timeout(std::chrono::milliseconds(timeout_ms));
  client.set_read_timeout(std::chrono::milliseconds(timeout_ms));
  auto res = client.Get(path.c_str());
  if (!res) {
    std::fprintf(stderr, "probe: http://%s: %s\n", rest.c_str(), httplib::to_string(res.error()).c_str());
    return 1;
  }
  if (res->status < 200 || res->status >= 300) {
    std::fprintf(stderr, "probe: http://%s: HTTP %d\n", rest.c_str(), res->status);
    return 1;
  }
  return 0;
}

}  // namespace

int ProbeMain(int argc, char** argv) {
  int timeout_ms = 2000;
  std::string url;
  CLI::App app("Health probe: exit 0 when the gRPC health service answers SERVING, or the HTTP GET answers 2xx.",
               "behact probe");
  app.add_option("url", url, "grpc://HOST:PORT[/SERVICE] or http://HOST:PORT/PATH")->type_name("URL");
  cli::AddPositive(app, "--timeout-ms", &timeout_ms, "connection and answer timeout, ms");
  grpc_security::Options security;
  grpc_security::AddClientFlags(app, &security);
  if (auto code = cli::Parse(app, argc, argv)) return *code;
  if (url.rfind("grpc://", 0) == 0) {
    auto credentials = grpc_security::Credentials::Load(security);
    if (!credentials.ok()) return cli::BadFlag(app.get_name(), credentials.status().message());
    return ProbeGrpc(url.substr(7), timeout_ms, *credentials);
  }
  if (url.rfind("http://", 0) == 0) return ProbeHttp(url.substr(7), timeout_ms);
  return cli::BadFlag(app.get_name(), "expected grpc://HOST:PORT or http://HOST:PORT/PATH, got '" + url + "'");
}

}  // namespace behact::tools
