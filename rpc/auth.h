// Who may call a desac server, and who can read the traffic: a shared token,
// sent by every client as "authorization: Bearer TOKEN" and checked by both
// services on every call (the standard health check and reflection stay open),
// and TLS with a server certificate and, optionally, client certificates
// (mTLS), all from files. The token comes from a file (--token-file) or the
// environment (DESAC_TOKEN), never from a flag that `ps` would show. A server
// with neither a token nor mTLS binds loopback only unless told --insecure.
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
class ServerCredentials;
class Status;
}  // namespace grpc

namespace desac::rpc {

// The environment variable read when no token file is given.
inline constexpr char kTokenEnvironmentVariable[] = "DESAC_TOKEN";

// The token in `token_file` (one line; surrounding white space dropped), else
// DESAC_TOKEN's value, else "" (no token). InvalidArgument naming the file if
// it cannot be read or holds no token.
absl::StatusOr<std::string> LoadToken(const std::string& token_file);

// Where a process's TLS material is (PEM files; "": none).
struct TlsFiles {
  std::string cert;                         // this process's certificate chain: a server's, or a client's for mTLS
  std::string key;                          // its private key
  std::string ca;                           // the CA that signed the peers' certificates
  bool require_client_certificate = false;  // servers: mTLS, clients checked against `ca`
  // Seconds between looks at the files for a rotated certificate, key or CA,
  // which new connections then use; 0: read once, at start.
  int reload_seconds = 60;
};

// The PEM text of those files. A server speaks TLS when it has a certificate;
// a client when it has a CA to check the server against.
struct Tls {
  std::string certificate, private_key, ca;
  bool require_client_certificate = false;
  // Where the text came from (LoadTls). With reload_seconds > 0 credentials
  // read and watch these files; without files (text set in memory) they use
  // the text.
  TlsFiles files;
  bool ServerOn() const { return !certificate.empty(); }
  bool ClientOn() const { return !ca.empty(); }
};

// InvalidArgument naming the file that cannot be read or holds no PEM block,
// or the flag that is missing (a certificate without its key, mTLS without a CA).
absl::StatusOr<Tls> LoadTls(const TlsFiles& files);

// What a server admits.
struct ServerSecurity {
  std::string token;      // "": every caller
  bool insecure = false;  // may bind beyond loopback without a token or mTLS
  Tls tls;
};

// What a client presents.
struct ClientSecurity {
  std::string token;  // "": none
  Tls tls;
};

// OK for a loopback address (127.0.0.0/8, [::1], localhost), or with a token,
// or with mTLS, or with `insecure`; else FailedPrecondition saying how to proceed.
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

// TLS credentials when the server has a certificate, else plaintext ones.
std::shared_ptr<grpc::ServerCredentials> ServerCredentialsOf(const ServerSecurity& security);

// Every client's waits between tries to reach a server: 100 ms doubling to
// 1 s (the channel's reconnects and the callers' retries alike).
inline constexpr int kReconnectFirstMs = 100, kReconnectMaxMs = 1'000;
// Every client channel pings its server after kClientKeepaliveMs without
// traffic from it and drops the connection if no answer comes as long again:
// a partition or a frozen server fails the calls (and is logged) within
// about 2 x this, instead of when it heals. Servers accept pings this often.
inline constexpr int kClientKeepaliveMs = 5'000;
// Every connection attempt (TCP, TLS and HTTP/2 handshakes) is given at least
// this long before the channel gives up on it and backs off. gRPC reads this
// from its "min reconnect backoff"; at the 100 ms we once set there, every
// attempt over a link with a round trip longer than its backoff timed out
// (each one an outage in the logs): six of them over a 2 s round trip.
inline constexpr int kConnectTimeoutMs = 5'000;

// gRPC's client channels make progress on a connection attempt that no call
// is polling only from a backup poller, every 5 s by default: a client
// started before its server reached it up to 5 s after the server listened.
// Sets it to kReconnectFirstMs for this process (unless the environment's
// GRPC_CLIENT_CHANNEL_BACKUP_POLL_INTERVAL_MS says otherwise); call it before
// anything of gRPC is made.
void PollReconnectsPromptly();

// A channel whose every call carries the token (none if it is ""), over TLS
// when the client has a CA, reconnecting kReconnectFirstMs doubling to kReconnectMaxMs apart.
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, const ClientSecurity& security,
                                           const grpc::ChannelArguments& args);

}  // namespace desac::rpc
