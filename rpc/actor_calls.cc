#include "rpc/actor_calls.h"

#include <unistd.h>

#include <random>

#include "common/random.h"

namespace desac::rpc {

std::shared_ptr<grpc::Channel> ActorChannel(const std::string& address, const RemoteActorOptions& o) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(o.max_message_bytes);
  args.SetMaxSendMessageSize(o.max_message_bytes);
  return MakeChannel(address, o.security, args);
}

uint64_t NewProcessId() {
  std::random_device device;
  const uint64_t seed = (uint64_t{device()} << 32) ^ device() ^
                        static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count()) ^
                        (static_cast<uint64_t>(getpid()) << 16);
  const uint64_t id = common::Mix64(seed);
  return id != 0 ? id : 1;
}

}  // namespace desac::rpc
