#include "rpc/clients.h"

#include <grpcpp/grpcpp.h>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/auth.h"
#include "rpc/convert.h"
#include "rpc/status.h"

namespace desac::rpc {
namespace {

// "SERVER ADDRESS did not answer CALL (CODE: MESSAGE)", with the gRPC code
// kept, and for an unreachable server the TLS settings to check: a TLS
// mismatch reads like a server that is not there.
absl::Status NoAnswer(const char* server, const std::string& address, const char* call, const grpc::Status& s,
                      bool tls) {
  std::string hint;
  if (s.error_code() == grpc::StatusCode::UNAVAILABLE) {
    hint = tls ? "; is it running and serving TLS with a certificate signed by --tls-ca, and (if "
                 "it has --mtls) "
                 "do --tls-cert/--tls-key hold one it trusts?"
               : "; is it running, and without TLS (else give --tls-ca)?";
  }
  return absl::Status(FromGrpc(s).code(), fmt::format("{} {} did not answer {} ({}: {}){}", server, address, call,
                                                      static_cast<int>(s.error_code()), s.error_message(), hint));
}

void SetDeadline(grpc::ClientContext* context, std::chrono::milliseconds timeout) {
  context->set_deadline(std::chrono::system_clock::now() + timeout);
}

}  // namespace

struct LearnerClient::Stub {
  std::unique_ptr<v1::LearnerService::Stub> stub;
};

LearnerClient::LearnerClient(std::string address, const ClientSecurity& security)
    : address_(std::move(address)),
      tls_(security.tls.ClientOn()),
      stub_(new Stub{v1::LearnerService::NewStub(MakeChannel(address_, security, grpc::ChannelArguments()))}) {}
LearnerClient::~LearnerClient() = default;

absl::StatusOr<job::TrainStatus> LearnerClient::GetStatus(std::chrono::milliseconds timeout) const {
  grpc::ClientContext context;
  SetDeadline(&context, timeout);
  v1::Status status;
  const grpc::Status s = stub_->stub->GetStatus(&context, v1::StatusRequest{}, &status);
  if (!s.ok()) return NoAnswer("learner", address_, "GetStatus", s, tls_);
  return FromProto(status);
}

struct ReplayClient::Stub {
  std::unique_ptr<v1::ReplayService::Stub> stub;
};

ReplayClient::ReplayClient(std::string address, const ClientSecurity& security)
    : address_(std::move(address)),
      tls_(security.tls.ClientOn()),
      stub_(new Stub{v1::ReplayService::NewStub(MakeChannel(address_, security, grpc::ChannelArguments()))}) {}
ReplayClient::~ReplayClient() = default;

absl::StatusOr<replay::ReplayInfo> ReplayClient::Info(std::chrono::milliseconds timeout) const {
  grpc::ClientContext context;
  SetDeadline(&context, timeout);
  v1::ReplayInfo info;
  const grpc::Status s = stub_->stub->Info(&context, v1::InfoRequest{}, &info);
  if (!s.ok()) return NoAnswer("replay", address_, "Info", s, tls_);
  return FromProto(info);
}

}  // namespace desac::rpc
