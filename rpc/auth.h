// Who may call a desac server: a shared token, sent by every client as
// "authorization: Bearer TOKEN" and checked by both services on every call
// (the standard health check and reflection stay open). The token comes from
// a file (--token-file) or the environment (DESAC_TOKEN), never from a flag
// that `ps` would show. A server without a token binds loopback only unless
// told --insecure.
#pragma once

#include <memory>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/container/flat_hash_set.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"

namespace grpc {
class Channel;
class ChannelArguments;
class ServerContextBase;
class Status;
}  // namespace grpc

namespace desac::rpc {

// The environment variable read when no token file is given.
inline constexpr char kTokenEnvironmentVariable[] = "DESAC_TOKEN";

// The token in `token_file` (one line; surrounding white space dropped), else
// DESAC_TOKEN's value, else "" (no token). InvalidArgument naming the file if
// it cannot be read or holds no token.
absl::StatusOr<std::string> LoadToken(const std::string& token_file);

// What a server admits.
struct ServerSecurity {
  std::string token;      // "": every caller
  bool insecure = false;  // may bind beyond loopback without a token
};

// OK for a loopback address (127.0.0.0/8, [::1], localhost), or with a token,
// or with `insecure`; else FailedPrecondition saying how to proceed.
absl::Status CheckListenAllowed(const std::string& server, const std::string& listen, const ServerSecurity& security);

// The server's check. Thread-safe.
class TokenGate {
 public:
  explicit TokenGate(std::string token, std::string server);
  // OK if the gate has no token or the call carries it; else UNAUTHENTICATED,
  // logged once per peer address.
  grpc::Status Admit(const grpc::ServerContextBase& context);

 private:
  const std::string expected_;  // "Bearer TOKEN", or "" for no check
  const std::string server_;
  absl::Mutex mu_;
  absl::flat_hash_set<std::string> refused_peers_ ABSL_GUARDED_BY(mu_);
};

// A channel whose every call carries the token (none if it is "").
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, const std::string& token,
                                           const grpc::ChannelArguments& args);

}  // namespace desac::rpc
