// --token-file (and, on servers, --insecure): the flags of every command that
// serves or calls the distributed service (rpc/auth.h).
#pragma once

#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"
#include "rpc/auth.h"

namespace desac::cli {

struct SecurityFlags {
  std::string token_file;
  bool insecure = false;
};

inline void AddTokenFlag(CLI::App* app, SecurityFlags* f) {
  app->add_option("--token-file", f->token_file,
                  "File holding the shared token every call carries (default: the DESAC_TOKEN environment variable; "
                  "neither: no token)");
}

inline void AddServerSecurityFlags(CLI::App* app, SecurityFlags* f) {
  AddTokenFlag(app, f);
  app->add_flag("--insecure", f->insecure,
                "Allow listening beyond loopback without a token (only on a network you trust)");
}

inline absl::StatusOr<rpc::ServerSecurity> ServerSecurityOf(const SecurityFlags& f) {
  absl::StatusOr<std::string> token = rpc::LoadToken(f.token_file);
  if (!token.ok()) return token.status();
  return rpc::ServerSecurity{*token, f.insecure};
}

}  // namespace desac::cli
