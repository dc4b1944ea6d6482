// Replay throughput: in-process inserts and samples, and the same over
// loopback gRPC (streaming Insert from T threads, unary Sample, and
// the learner's prefetching sampler), with sample latency percentiles.
// Run: build/bin/desac_bench_replay (docs/BENCHMARKS.md has the numbers).
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <thread>
#include <vector>

#include "benchmark/benchmark.h"
#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "replay/replay_buffer.h"
#include "rpc/convert.h"
#include "rpc/remote_sampler.h"
#include "rpc/replay_service.h"
#include "tests/support/insert_all.h"
#include "tests/support/random_transitions.h"

namespace desac::rpc {
namespace {

replay::ReplayBufferOptions Unlimited() {
  replay::ReplayBufferOptions o;
  o.spec = testing::TestSpec();
  o.capacity = 1'000'000;
  o.limiter.samples_per_insert = 0;  // measure the buffer, not the limiter
  o.limiter.min_size_to_sample = 256;
  return o;
}

auto Far() { return replay::Clock::now() + std::chrono::seconds(60); }

// Per-iteration latencies, reported as p50 / p99 counters (microseconds).
class Latencies {
 public:
  void Start() { start_ = std::chrono::steady_clock::now(); }
  void Stop() {
    us_.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start_).count());
  }
  void Report(benchmark::State& state) {
    if (us_.empty()) return;
    std::sort(us_.begin(), us_.end());
    state.counters["p50_us"] = us_[us_.size() / 2];
    state.counters["p99_us"] = us_[std::min(us_.size() - 1, us_.size() * 99 / 100)];
  }

 private:
  std::chrono::steady_clock::time_point start_;
  std::vector<double> us_;
};

void BM_BufferInsert(benchmark::State& state) {
  std::unique_ptr<replay::ReplayBuffer> buffer = *replay::ReplayBuffer::Create(Unlimited());
  const replay::Transitions chunk = testing::RandomTransitions(state.range(0), 1);
  for (auto _ : state) benchmark::DoNotOptimize(buffer->Insert(chunk, Far()));
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_BufferInsert)->Arg(64)->Arg(512);

void BM_BufferSample(benchmark::State& state) {
  std::unique_ptr<replay::ReplayBuffer> buffer = *replay::ReplayBuffer::Create(Unlimited());
  (void)buffer->Insert(testing::RandomTransitions(100'000, 1), Far());
  replay::Transitions batch;
  Latencies latencies;
  for (auto _ : state) {
    latencies.Start();
    benchmark::DoNotOptimize(buffer->Sample(state.range(0), &batch, Far()));
    latencies.Stop();
  }
  latencies.Report(state);
}
BENCHMARK(BM_BufferSample)->Arg(256)->Unit(benchmark::kMicrosecond);

// A server for the gRPC benchmarks, started on a free loopback port, with the
// Insert flow-control window of the replay's default or (0) gRPC's own.
struct Server {
  explicit Server(int window_bytes) {
    ReplayServerOptions o;
    o.buffer = Unlimited();
    o.stream_window_bytes = window_bytes;
    server = *ReplayServer::BuildAndStart(o);
    port = server->port();
    channel = grpc::CreateChannel(fmt::format("127.0.0.1:{}", port), grpc::InsecureChannelCredentials());
  }
  std::unique_ptr<ReplayServer> server;
  int port = 0;
  std::shared_ptr<grpc::Channel> channel;
};

Server& SharedServer(bool grpc_window = false) {
  static Server* ours = new Server(ReplayServerOptions{}.stream_window_bytes);  // outlive the benchmark threads
  static Server* theirs = new Server(0);
  return grpc_window ? *theirs : *ours;
}

// Args: chunk size, and 1 for gRPC's own flow-control window (the baseline
// of the replay's small one).
void BM_GrpcInsert(benchmark::State& state) {
  auto stub = v1::ReplayService::NewStub(SharedServer(state.range(1) == 1).channel);
  v1::TransitionChunk chunk;
  ToProto(testing::RandomTransitions(state.range(0), state.thread_index() + 1), &chunk);
  grpc::ClientContext context;
  auto stream = stub->Insert(&context);
  for (auto _ : state) {
    if (!stream->Write(chunk)) state.SkipWithError("stream broke");
  }
  stream->WritesDone();
  for (v1::InsertAck ack; stream->Read(&ack);) {
  }
  if (!stream->Finish().ok()) state.SkipWithError("insert failed");
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_GrpcInsert)
    ->ArgNames({"chunk", "grpc_window"})
    ->ArgsProduct({{64, 512}, {0, 1}})
    ->Threads(1)
    ->Threads(2)
    ->Threads(4)
    ->Threads(8)
    ->UseRealTime();

void BM_GrpcSample(benchmark::State& state) {
  Server& s = SharedServer();
  auto stub = v1::ReplayService::NewStub(s.channel);
  {  // enough to sample from
    v1::TransitionChunk chunk;
    ToProto(testing::RandomTransitions(1024, 3), &chunk);
    (void)testing::InsertAll(*stub, {chunk});
  }
  v1::SampleRequest request;
  request.set_batch_size(static_cast<int>(state.range(0)));
  v1::TransitionChunk batch;
  Latencies latencies;
  for (auto _ : state) {
    latencies.Start();
    grpc::ClientContext context;
    if (!stub->Sample(&context, request, &batch).ok()) state.SkipWithError("sample failed");
    latencies.Stop();
  }
  latencies.Report(state);
}
BENCHMARK(BM_GrpcSample)->Arg(256)->Unit(benchmark::kMicrosecond)->UseRealTime();

// What the learner sees: a Sample() from the prefetch queue of the streaming
// client, with the stream refilling it in the background while the learner
// works for range(1) ms per batch (a fast-preset DESAC update takes ~13 ms;
// 0 drains the queue as fast as the stream fills it).
void BM_RemoteSamplerSample(benchmark::State& state) {
  Server& s = SharedServer();
  RemoteSamplerOptions o;
  o.replay = fmt::format("127.0.0.1:{}", s.port);
  o.batch_size = static_cast<int>(state.range(0));
  std::unique_ptr<RemoteSampler> sampler = *RemoteSampler::Create(o);
  replay::Transitions batch;
  Latencies latencies;
  for (auto _ : state) {
    latencies.Start();
    if (!sampler->Sample(o.batch_size, &batch, Far()).ok()) state.SkipWithError("sample failed");
    latencies.Stop();
    if (state.range(1) > 0) {
      state.PauseTiming();
      std::this_thread::sleep_for(std::chrono::milliseconds(state.range(1)));
      state.ResumeTiming();
    }
  }
  latencies.Report(state);
}
BENCHMARK(BM_RemoteSamplerSample)
    ->ArgNames({"batch", "work_ms"})
    ->Args({256, 0})
    ->Args({256, 5})
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

}  // namespace
}  // namespace desac::rpc

BENCHMARK_MAIN();
