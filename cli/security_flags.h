// --token-file and --tls-* (and, on servers, --mtls and --insecure): the flags
// of every command that serves or calls the distributed service (rpc/auth.h).
#pragma once

#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "rpc/auth.h"

namespace desac::cli {

struct SecurityFlags {
  std::string token_file;
  rpc::TlsFiles tls;
  bool insecure = false;
};

// The flags of a client; a server that is also a client (the learner) uses
// the same certificate and CA on both sides.
inline void AddClientSecurityFlags(CLI::App* app, SecurityFlags* f) {
  app->add_option("--token-file", f->token_file,
                  "File holding the shared token every call carries (default: the DESAC_TOKEN "
                  "environment variable; "
                  "neither: no token)");
  app->add_option("--tls-ca", f->tls.ca,
                  "PEM file of the CA that signed the servers' (and, with --mtls, the clients') certificates; "
                  "a client speaks TLS when it has one");
  app->add_option("--tls-cert", f->tls.cert,
                  "PEM file of this process's certificate chain (a server's; a client's for mTLS)");
  app->add_option("--tls-key", f->tls.key, "PEM file of the private key of --tls-cert");
  app->add_option("--tls-reload-s", f->tls.reload_seconds,
                  "Seconds between looks at the --tls-* files for a rotated certificate, key or CA, which new "
                  "connections then use; 0: read them once, at start")
      ->check(CLI::Range(0, 86'400))
      ->capture_default_str();
}

inline void AddServerSecurityFlags(CLI::App* app, SecurityFlags* f) {
  AddClientSecurityFlags(app, f);
  app->add_flag("--mtls", f->tls.require_client_certificate,
                "Require every client to present a certificate signed by --tls-ca");
  app->add_flag("--insecure", f->insecure,
                "Allow listening beyond loopback without a token or mTLS (only on a network you trust)");
}

inline absl::StatusOr<rpc::ClientSecurity> ClientSecurityOf(const SecurityFlags& f) {
  absl::StatusOr<std::string> token = rpc::LoadToken(f.token_file);
  if (!token.ok()) return token.status();
  absl::StatusOr<rpc::Tls> tls = rpc::LoadTls(f.tls);
  if (!tls.ok()) return tls.status();
  return rpc::ClientSecurity{*token, *tls};
}

inline absl::StatusOr<rpc::ServerSecurity> ServerSecurityOf(const SecurityFlags& f) {
  absl::StatusOr<rpc::ClientSecurity> client = ClientSecurityOf(f);
  if (!client.ok()) return client.status();
  return rpc::ServerSecurity{client->token, f.insecure, client->tls};
}

}  // namespace desac::cli
