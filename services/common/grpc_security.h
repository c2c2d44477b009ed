#pragma once
/// The one home of gRPC credentials for BehAct's services (brain, actor, bridge, sim control)
/// and their clients (gateway, `behact` tools): TLS (mutual when the server is given a CA),
/// and a shared bearer token checked on every call.
///
/// Server: no token and no TLS -> insecure (the default, for loopback). TLS -> the server
/// presents --tls-cert/--tls-key; with --tls-ca it requires and verifies client certificates.
/// A token -> every call, health checks included, must carry `authorization: Bearer <token>`
/// metadata, else UNAUTHENTICATED before any handler runs. A token without TLS is accepted on
/// loopback addresses only (gRPC local credentials: the server refuses non-loopback peers),
/// because a token sent in clear over a network can be read by anyone on the path.
/// Client: the same material; --grpc-tls-ca verifies the server, --grpc-tls-cert/--grpc-tls-key
/// present a client certificate, the token goes out on every call. A server certificate must
/// name (subjectAltName) the host its clients dial, e.g. IP:127.0.0.1 or DNS:brain.

#include <memory>
#include <string>

#include "services/common/status.h"

namespace CLI {
class App;
}
namespace grpc {
class Channel;
class ChannelArguments;
class ServerCredentials;
}  // namespace grpc

namespace behact::grpc_security {

/// File paths (PEM for TLS); empty = not used.
struct Options {
  std::string token_file = {};
  std::string tls_cert = {};  ///< server: its certificate chain; client: its own (mTLS)
  std::string tls_key = {};   ///< the private key of tls_cert
  std::string tls_ca = {};    ///< server: roots client certificates must chain to; client: roots for the server
  bool empty() const { return token_file.empty() && tls_cert.empty() && tls_key.empty() && tls_ca.empty(); }
};

/// --grpc-token-file, --tls-cert, --tls-key, --tls-ca for a service binary.
void AddServerFlags(CLI::App& app, Options* options);
/// --grpc-token-file, --grpc-tls-ca, --grpc-tls-cert, --grpc-tls-key for a client of the services.
void AddClientFlags(CLI::App& app, Options* options);

/// The loaded token and PEM material. Cheap to copy; immutable, so thread-safe.
class Credentials {
 public:
  /// Insecure, no token.
  Credentials() = default;
  /// Reads the files (the token with ReadSecretFile's checks). INVALID_ARGUMENT for a key
  /// without a certificate (or the reverse), any unreadable file, a bad token file.
  static StatusOr<Credentials> Load(const Options& options);

  /// Credentials for a server listening on `listen` ("HOST:PORT"); INVALID_ARGUMENT for a
  /// token without TLS on a non-loopback address, or a CA without a server certificate.
  StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentials(const std::string& listen) const;
  /// A channel to `target` with these credentials (and the token on every call).
  std::shared_ptr<grpc::Channel> Channel(const std::string& target, const grpc::ChannelArguments& args) const;
  std::shared_ptr<grpc::Channel> Channel(const std::string& target) const;

  const std::string& token() const { return token_; }
  bool tls() const { return !cert_.empty() || !ca_.empty(); }

 private:
  std::string token_, cert_, key_, ca_;
};

/// Load(options) then ServerCredentials(listen): what a service's main needs from its flags.
StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentialsFor(const Options& options,
                                                                        const std::string& listen);

/// "authorization"'s value for `token`: "Bearer <token>".
std::string BearerValue(const std::string& token);

}  // namespace behact::grpc_security
