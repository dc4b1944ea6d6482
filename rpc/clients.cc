#include "rpc/clients.h"

#include <grpcpp/grpcpp.h>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "rpc/auth.h"
#include "rpc/convert.h"
#include "rpc/reconnect.h"

namespace desac::rpc {
namespace {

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
  if (!s.ok()) return CallError("learner " + address_, "GetStatus", s, tls_);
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
  if (!s.ok()) return CallError("replay " + address_, "Info", s, tls_);
  return FromProto(info);
}

}  // namespace desac::rpc
