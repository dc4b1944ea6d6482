#include "rpc/auth.h"

#include <grpcpp/grpcpp.h>
#include <grpcpp/security/tls_certificate_provider.h>
#include <grpcpp/security/tls_credentials_options.h>
#include <grpcpp/support/client_interceptor.h>

#include <cstdlib>
#include <fstream>
#include <sstream>
#include <tuple>
#include <vector>

#include "common/durable_file.h"
#include "fmt/format.h"
#include "spdlog/spdlog.h"

namespace desac::rpc {
namespace {

constexpr char kAuthorization[] = "authorization";

std::string Trimmed(const std::string& s) {
  const size_t begin = s.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return "";
  return s.substr(begin, s.find_last_not_of(" \t\r\n") - begin + 1);
}

// Equal strings, in a time that does not depend on where they differ.
bool SameSecret(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

// Adds the authorization header to every call of a channel.
class TokenInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(const std::string& header) : header_(header) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->insert({kAuthorization, header_});
    }
    methods->Proceed();
  }

 private:
  const std::string& header_;
};

class TokenInterceptorFactory final : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(std::string token) : header_("Bearer " + std::move(token)) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(grpc::experimental::ClientRpcInfo*) override {
    return new TokenInterceptor(header_);
  }

 private:
  const std::string header_;
};

bool IsLoopback(const std::string& host) {
  return host == "localhost" || host == "[::1]" || host == "::1" || host.rfind("127.", 0) == 0;
}

// The PEM text of `file` for `flag`, or "" when no file is given.
absl::StatusOr<std::string> LoadPem(const std::string& file, const char* flag) {
  if (file.empty()) return std::string();
  absl::StatusOr<std::string> text = common::ReadWholeFile(file);
  if (!text.ok()) return absl::InvalidArgumentError(fmt::format("cannot read {} '{}'", flag, file));
  if (text->find("-----BEGIN ") == std::string::npos) {
    return absl::InvalidArgumentError(fmt::format("{} '{}' holds no PEM block", flag, file));
  }
  return *text;
}

// The files of `tls`, read now and again every reload_seconds (gRPC's file
// watcher); null when the material is text in memory or is read once.
std::shared_ptr<grpc::experimental::CertificateProviderInterface> WatchedFiles(const Tls& tls) {
  const TlsFiles& f = tls.files;
  if (f.reload_seconds <= 0 || (f.cert.empty() && f.ca.empty())) return nullptr;
  return std::make_shared<grpc::experimental::FileWatcherCertificateProvider>(f.key, f.cert, f.ca, f.reload_seconds);
}

std::shared_ptr<grpc::ChannelCredentials> ChannelCredentialsOf(const Tls& tls) {
  if (!tls.ClientOn()) return grpc::InsecureChannelCredentials();
  if (auto provider = WatchedFiles(tls)) {
    grpc::experimental::TlsChannelCredentialsOptions options;
    options.set_certificate_provider(provider);
    options.watch_root_certs();
    if (!tls.files.cert.empty()) options.watch_identity_key_cert_pairs();
    return grpc::experimental::TlsCredentials(options);
  }
  grpc::SslCredentialsOptions options;
  options.pem_root_certs = tls.ca;
  options.pem_private_key = tls.private_key;
  options.pem_cert_chain = tls.certificate;
  return grpc::SslCredentials(options);
}

}  // namespace

absl::StatusOr<Tls> LoadTls(const TlsFiles& files) {
  if (files.cert.empty() != files.key.empty()) {
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together");
  }
  if (files.require_client_certificate && files.ca.empty()) {
    return absl::InvalidArgumentError("--mtls needs --tls-ca, the CA that signed the clients' certificates");
  }
  if (files.reload_seconds < 0) {
    return absl::InvalidArgumentError(fmt::format("--tls-reload-s must be >= 0, got {}", files.reload_seconds));
  }
  Tls tls;
  tls.require_client_certificate = files.require_client_certificate;
  tls.files = files;
  for (auto [file, flag, pem] :
       {std::tuple{&files.cert, "--tls-cert", &tls.certificate}, std::tuple{&files.key, "--tls-key", &tls.private_key},
        std::tuple{&files.ca, "--tls-ca", &tls.ca}}) {
    absl::StatusOr<std::string> text = LoadPem(*file, flag);
    if (!text.ok()) return text.status();
    *pem = std::move(*text);
  }
  return tls;
}

absl::StatusOr<std::string> LoadToken(const std::string& token_file) {
  if (token_file.empty()) {
    const char* value = std::getenv(kTokenEnvironmentVariable);
    return value == nullptr ? std::string() : Trimmed(value);
  }
  std::ifstream in(token_file);
  if (!in) return absl::InvalidArgumentError(fmt::format("cannot read the token file '{}'", token_file));
  std::stringstream text;
  text << in.rdbuf();
  std::string token = Trimmed(text.str());
  if (token.empty()) return absl::InvalidArgumentError(fmt::format("the token file '{}' is empty", token_file));
  if (token.find_first_of(" \t\r\n") != std::string::npos) {
    return absl::InvalidArgumentError(fmt::format("the token file '{}' holds more than one word", token_file));
  }
  return token;
}

absl::Status CheckListenAllowed(const std::string& server, const std::string& listen, const ServerSecurity& security) {
  const std::string host = listen.substr(0, listen.rfind(':'));
  if (security.tls.require_client_certificate && !security.tls.ServerOn()) {
    return absl::InvalidArgumentError(fmt::format("{}: --mtls needs --tls-cert and --tls-key", server));
  }
  if (!security.token.empty() || security.tls.require_client_certificate || security.insecure || IsLoopback(host)) {
    return absl::OkStatus();
  }
  return absl::FailedPreconditionError(
      fmt::format("{}: refusing to listen on {} without a token: anyone who reaches it could steer "
                  "training. Give --token-file "
                  "FILE (or set {}) or --mtls, or --insecure on a network you trust",
                  server, listen, kTokenEnvironmentVariable));
}

TokenGate::TokenGate(std::string token, std::string server)
    : expected_(token.empty() ? "" : "Bearer " + token), server_(std::move(server)) {}

grpc::Status TokenGate::Admit(const grpc::ServerContextBase& context) {
  if (expected_.empty()) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find(kAuthorization);
  if (it != metadata.end() && SameSecret(std::string_view(it->second.data(), it->second.size()), expected_)) {
    return grpc::Status::OK;
  }
  std::string peer = context.peer();
  peer = peer.substr(0, peer.rfind(':'));  // the address without the client's port
  {
    absl::MutexLock lock(&mu_);
    if (refused_peers_.insert(peer).second) {
      spdlog::warn("{}: refused a call from {}: {} token", server_, peer, it == metadata.end() ? "no" : "a wrong");
    }
  }
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, fmt::format("{}: missing or wrong token (--token-file or {})",
                                                                     server_, kTokenEnvironmentVariable));
}

std::shared_ptr<grpc::ServerCredentials> ServerCredentialsOf(const ServerSecurity& security) {
  const Tls& tls = security.tls;
  if (!tls.ServerOn()) return grpc::InsecureServerCredentials();
  const grpc_ssl_client_certificate_request_type request =
      tls.require_client_certificate ? GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY
                                     : GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE;
  if (auto provider = WatchedFiles(tls)) {
    grpc::experimental::TlsServerCredentialsOptions options(provider);
    options.watch_identity_key_cert_pairs();
    if (!tls.files.ca.empty()) options.watch_root_certs();
    options.set_cert_request_type(request);
    return grpc::experimental::TlsServerCredentials(options);
  }
  grpc::SslServerCredentialsOptions options(request);
  options.pem_root_certs = tls.ca;
  options.pem_key_cert_pairs.push_back({tls.private_key, tls.certificate});
  return grpc::SslServerCredentials(options);
}

void PollReconnectsPromptly() {
  setenv("GRPC_CLIENT_CHANNEL_BACKUP_POLL_INTERVAL_MS", std::to_string(kReconnectFirstMs).c_str(), /*overwrite=*/0);
}

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, const ClientSecurity& security,
                                           const grpc::ChannelArguments& given) {
  const std::shared_ptr<grpc::ChannelCredentials> credentials = ChannelCredentialsOf(security.tls);
  grpc::ChannelArguments args = given;
  // gRPC's own reconnect backoff (1 s growing 1.6x to 120 s, a 20 s minimum
  // connect timeout) can keep a client started before its server waiting many
  // seconds after the server is up (scripts/reconnect-delay.py measures it); the
  // callers' retries are 100 ms doubling to 1 s, and so are the channel's.
  // gRPC's "min reconnect backoff" is the connect timeout, not a backoff.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, kReconnectFirstMs);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, kConnectTimeoutMs);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, kReconnectMaxMs);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, kClientKeepaliveMs);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, kClientKeepaliveMs);
  // Pings go on while a blocked write sends no data (gRPC stops after 2 by default).
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  if (security.token.empty()) return grpc::CreateCustomChannel(address, credentials, args);
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<TokenInterceptorFactory>(security.token));
  return grpc::experimental::CreateCustomChannelWithInterceptors(address, credentials, args, std::move(interceptors));
}

}  // namespace desac::rpc
