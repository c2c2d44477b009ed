#include "services/common/grpc_security.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/security/auth_metadata_processor.h>
#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/support/client_interceptor.h>

#include <fstream>
#include <sstream>
#include <vector>

#include <CLI/CLI.hpp>

#include "services/common/secrets.h"

namespace behact::grpc_security {
namespace {

StatusOr<std::string> ReadPem(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return InvalidArgumentError(std::string(flag) + ": cannot read " + path);
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().find("-----BEGIN ") == std::string::npos) {
    return InvalidArgumentError(std::string(flag) + ": " + path + " is not a PEM file");
  }
  return text.str();
}

bool IsLoopbackListen(const std::string& listen) { return IsLoopbackAddress(listen.substr(0, listen.rfind(':'))); }

/// Refuses every call whose metadata lacks the bearer token, before any handler runs.
class TokenProcessor final : public grpc::AuthMetadataProcessor {
 public:
  explicit TokenProcessor(std::string token) : expected_(BearerValue(token)) {}
  bool IsBlocking() const override { return false; }
  grpc::Status Process(const InputMetadata& auth_metadata, grpc::AuthContext*, OutputMetadata* consumed,
                       OutputMetadata*) override {
    auto it = auth_metadata.find("authorization");
    if (it == auth_metadata.end()) {
      return {grpc::StatusCode::UNAUTHENTICATED, "missing 'authorization: Bearer <token>' metadata"};
    }
    const std::string_view got(it->second.data(), it->second.size());
    if (!ConstantTimeEquals(got, expected_)) return {grpc::StatusCode::UNAUTHENTICATED, "wrong bearer token"};
    consumed->insert({"authorization", std::string(got)});
    return grpc::Status::OK;
  }

 private:
  const std::string expected_;
};

/// Adds the token to every call's initial metadata (works on any channel, whatever its
/// security level, unlike call credentials).
class TokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(const std::string* value) : value_(value) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->insert({"authorization", *value_});
    }
    methods->Proceed();
  }

 private:
  const std::string* value_;
};

class TokenInterceptorFactory final : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(std::string token) : value_(BearerValue(token)) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(grpc::experimental::ClientRpcInfo*) override {
    return new TokenInterceptor(&value_);
  }

 private:
  const std::string value_;  // outlives the channel's interceptors: the channel owns the factory
};

}  // namespace

std::string BearerValue(const std::string& token) { return "Bearer " + token; }

void AddServerFlags(CLI::App& app, Options* o) {
  app.add_option("--grpc-token-file", o->token_file,
                 "require 'authorization: Bearer TOKEN' on every call, TOKEN read from PATH (mode 600); "
                 "without TLS only on a loopback address")
      ->type_name("PATH");
  app.add_option("--tls-cert", o->tls_cert, "serve gRPC over TLS with this PEM certificate chain (needs --tls-key)")
      ->type_name("PATH");
  app.add_option("--tls-key", o->tls_key, "the PEM private key of --tls-cert")->type_name("PATH");
  app.add_option("--tls-ca", o->tls_ca, "require client certificates signed by these PEM roots (mutual TLS)")
      ->type_name("PATH");
}

void AddClientFlags(CLI::App& app, Options* o) {
  app.add_option("--grpc-token-file", o->token_file,
                 "send 'authorization: Bearer TOKEN' to the services, TOKEN from PATH")
      ->type_name("PATH");
  app.add_option("--grpc-tls-ca", o->tls_ca, "talk TLS to the services, verifying them against these PEM roots")
      ->type_name("PATH");
  app.add_option("--grpc-tls-cert", o->tls_cert,
                 "present this PEM client certificate (mutual TLS; needs --grpc-tls-key)")
      ->type_name("PATH");
  app.add_option("--grpc-tls-key", o->tls_key, "the PEM private key of --grpc-tls-cert")->type_name("PATH");
}

StatusOr<Credentials> Credentials::Load(const Options& o) {
  Credentials c;
  if (!o.token_file.empty()) {
    auto token = ReadSecretFile(o.token_file);
    if (!token.ok()) return InvalidArgumentError("--grpc-token-file: " + token.status().message());
    c.token_ = std::move(*token);
  }
  if (o.tls_cert.empty() != o.tls_key.empty()) {
    return InvalidArgumentError("a TLS certificate and its key go together (give both files or neither)");
  }
  if (!o.tls_cert.empty()) {
    BEHACT_ASSIGN_OR_RETURN(c.cert_, ReadPem(o.tls_cert, "TLS certificate"));
    BEHACT_ASSIGN_OR_RETURN(c.key_, ReadPem(o.tls_key, "TLS key"));
  }
  if (!o.tls_ca.empty()) {
    BEHACT_ASSIGN_OR_RETURN(c.ca_, ReadPem(o.tls_ca, "TLS CA"));
  }
  return c;
}

StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials::ServerCredentials(const std::string& listen) const {
  std::shared_ptr<grpc::ServerCredentials> creds;
  if (!cert_.empty()) {
    grpc::SslServerCredentialsOptions ssl(ca_.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                                      : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
    ssl.pem_root_certs = ca_;
    ssl.pem_key_cert_pairs.push_back({key_, cert_});
    creds = grpc::SslServerCredentials(ssl);
  } else if (!ca_.empty()) {
    return InvalidArgumentError("--tls-ca needs --tls-cert and --tls-key (the server's own certificate)");
  } else if (!token_.empty()) {
    if (!IsLoopbackListen(listen)) {
      return InvalidArgumentError("--grpc-token-file on the non-loopback address " + listen +
                                  " needs --tls-cert and --tls-key: a token sent in clear can be read on the network");
    }
    creds = grpc::experimental::LocalServerCredentials(LOCAL_TCP);
  } else {
    return grpc::InsecureServerCredentials();
  }
  if (!token_.empty()) creds->SetAuthMetadataProcessor(std::make_shared<TokenProcessor>(token_));
  return creds;
}

std::shared_ptr<grpc::Channel> Credentials::Channel(const std::string& target,
                                                    const grpc::ChannelArguments& args) const {
  std::shared_ptr<grpc::ChannelCredentials> creds;
  if (tls()) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = ca_;
    ssl.pem_private_key = key_;
    ssl.pem_cert_chain = cert_;
    creds = grpc::SslCredentials(ssl);
  } else if (!token_.empty()) {
    creds = grpc::experimental::LocalCredentials(LOCAL_TCP);  // the servers' side of a token without TLS
  } else {
    creds = grpc::InsecureChannelCredentials();
  }
  if (token_.empty()) return grpc::CreateCustomChannel(target, creds, args);
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<TokenInterceptorFactory>(token_));
  return grpc::experimental::CreateCustomChannelWithInterceptors(target, creds, args, std::move(interceptors));
}

StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentialsFor(const Options& options,
                                                                        const std::string& listen) {
  BEHACT_ASSIGN_OR_RETURN(Credentials c, Credentials::Load(options));
  return c.ServerCredentials(listen);
}

std::shared_ptr<grpc::Channel> Credentials::Channel(const std::string& target) const {
  return Channel(target, grpc::ChannelArguments());
}

}  // namespace behact::grpc_security
