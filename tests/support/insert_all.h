// One Insert call to a replay server with the given chunks, for tests and
// benchmarks: writes them, reads the acknowledgements (the server ends the
// call only once they are read), returns the call's status.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <vector>

#include "desac.grpc.pb.h"

namespace desac::testing {

inline grpc::Status InsertAll(v1::ReplayService::Stub& stub, const std::vector<v1::TransitionChunk>& chunks,
                              std::vector<v1::InsertAck>* acks = nullptr) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  auto stream = stub.Insert(&context);
  for (const auto& c : chunks) {
    if (!stream->Write(c)) break;
  }
  stream->WritesDone();
  for (v1::InsertAck ack; stream->Read(&ack);) {
    if (acks != nullptr) acks->push_back(ack);
  }
  return stream->Finish();
}

}  // namespace desac::testing
