// The replay server over real gRPC on 127.0.0.1, port 0.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <type_traits>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "gtest/gtest.h"
#include "job/train_options.h"
#include "nlohmann/json.hpp"
#include "rpc/auth.h"
#include "rpc/convert.h"
#include "rpc/metrics.h"
#include "rpc/replay_service.h"
#include "rpc/step_budget.h"
#include "tests/support/child_process.h"
#include "tests/support/fault_proxy.h"
#include "tests/support/health.h"
#include "tests/support/insert_all.h"
#include "tests/support/random_transitions.h"
#include "tests/support/scrape.h"
#include "tests/support/started_server.h"

namespace desac::rpc {
namespace {

using testing::InsertAll;
using testing::Value;

class ReplayServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ReplayServerOptions o;
    o.buffer.spec = testing::TestSpec();
    o.buffer.capacity = 1000;
    o.buffer.limiter.samples_per_insert = 0;  // only the minimum size gates
    o.buffer.limiter.min_size_to_sample = 8;
    absl::StatusOr<int> port = testing::StartInto(&server_, o);
    ASSERT_TRUE(port.ok()) << port.status();
    channel_ = grpc::CreateChannel(fmt::format("127.0.0.1:{}", *port), grpc::InsecureChannelCredentials());
    stub_ = v1::ReplayService::NewStub(channel_);
  }

  static v1::TransitionChunk Chunk(int n, uint64_t seed) {
    v1::TransitionChunk c;
    ToProto(testing::RandomTransitions(n, seed), &c);
    return c;
  }

  // Streams the chunks on one Insert call and returns its final status.
  grpc::Status InsertAll(const std::vector<v1::TransitionChunk>& chunks, std::vector<v1::InsertAck>* acks = nullptr) {
    return testing::InsertAll(*stub_, chunks, acks);
  }

  v1::ReplayInfo Info() {
    grpc::ClientContext context;
    v1::ReplayInfo info;
    EXPECT_TRUE(stub_->Info(&context, v1::InfoRequest{}, &info).ok());
    return info;
  }

  std::unique_ptr<ReplayServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::ReplayService::Stub> stub_;
};

// A field list and its proto message agree: the same names, each with its
// type, no field on either side alone, and a struct with a distinct value in
// every field survives the round trip. Returns the filled struct's message.
template <typename Struct, typename Proto, typename ForEach>
Proto ExpectFieldListIsTheProto(ForEach&& for_each) {
  using google::protobuf::FieldDescriptor;
  Struct s;
  int listed = 0;
  for_each(s, [&](const char* name, auto& v) {
    using T = std::decay_t<decltype(v)>;
    const FieldDescriptor* fd = Proto::descriptor()->FindFieldByName(name);
    ASSERT_NE(fd, nullptr) << name;
    const FieldDescriptor::CppType expected = std::is_same_v<T, std::string> ? FieldDescriptor::CPPTYPE_STRING
                                              : std::is_same_v<T, bool>      ? FieldDescriptor::CPPTYPE_BOOL
                                              : std::is_same_v<T, int>       ? FieldDescriptor::CPPTYPE_INT32
                                              : std::is_same_v<T, int64_t>   ? FieldDescriptor::CPPTYPE_INT64
                                              : std::is_same_v<T, float>     ? FieldDescriptor::CPPTYPE_FLOAT
                                                                             : FieldDescriptor::CPPTYPE_DOUBLE;
    EXPECT_EQ(fd->cpp_type(), expected) << name;
    ++listed;
    if constexpr (std::is_same_v<T, std::string>)
      v = "desac";
    else if constexpr (std::is_same_v<T, bool>)
      v = true;
    else
      v = static_cast<T>(listed) + static_cast<T>(std::is_floating_point_v<T> ? 0.25 : 0);
  });
  EXPECT_EQ(listed, Proto::descriptor()->field_count());
  Proto wire;
  rpc::ToProto(s, &wire);
  Struct back = rpc::FromProto(wire);
  std::vector<std::string> expected, got;
  for_each(s, [&](const char* name, auto& v) { expected.push_back(fmt::format("{}={}", name, v)); });
  for_each(back, [&](const char* name, auto& v) { got.push_back(fmt::format("{}={}", name, v)); });
  EXPECT_EQ(got, expected);
  return wire;
}

TEST(StatusConversion, EveryListedFieldIsTheProtoFieldOfThatNameAndRoundTrips) {
  const v1::Status wire =
      ExpectFieldListIsTheProto<job::TrainStatus, v1::Status>([](auto& s, auto&& f) { job::ForEachStatusField(s, f); });
  EXPECT_EQ(wire.policy_version(), 5);  // the fifth listed field
  EXPECT_EQ(wire.algo(), "desac");
  EXPECT_TRUE(wire.done());
}

TEST(ReplayInfoConversion, EveryListedFieldIsTheProtoFieldOfThatNameAndRoundTrips) {
  const v1::ReplayInfo wire = ExpectFieldListIsTheProto<replay::ReplayInfo, v1::ReplayInfo>(
      [](auto& i, auto&& f) { replay::ForEachReplayInfoField(i, f); });
  EXPECT_EQ(wire.rejected_chunks(), 5);  // the fifth listed field
  EXPECT_DOUBLE_EQ(wire.samples_per_insert(), 6.25);
  EXPECT_TRUE(wire.closed());
}

TEST_F(ReplayServerTest, InsertsChunksOnOneStreamAndSamplesThem) {
  std::vector<v1::InsertAck> acks;
  ASSERT_TRUE(InsertAll({Chunk(64, 1), Chunk(64, 2)}, &acks).ok());
  ASSERT_FALSE(acks.empty());
  EXPECT_EQ(acks.back().sequence(), 2);  // without a writer id: the chunks' places in the call
  EXPECT_EQ(acks.back().rows(), 64);
  grpc::ClientContext context;
  v1::SampleRequest request;
  request.set_batch_size(32);
  v1::TransitionChunk batch;
  ASSERT_TRUE(stub_->Sample(&context, request, &batch).ok());
  EXPECT_EQ(batch.rewards_size(), 32);
  EXPECT_EQ(batch.observations_size(), 32 * 5);
  const v1::ReplayInfo info = Info();
  EXPECT_EQ(info.size(), 128);
  EXPECT_EQ(info.capacity(), 1000);
  EXPECT_EQ(info.sampled(), 32);
}

TEST_F(ReplayServerTest, MalformedChunksAreRefusedWholeWithInvalidArgument) {
  ASSERT_TRUE(InsertAll({Chunk(10, 1)}).ok());
  v1::TransitionChunk action = Chunk(10, 2), nan = Chunk(10, 3), size = Chunk(10, 4);
  action.set_actions(3, 3.0f);
  nan.set_observations(7, NAN);
  size.add_rewards(1.0f);
  const struct {
    v1::TransitionChunk chunk;
    const char* reason;
  } cases[] = {{action, "transition 3: action is outside [-1, 1]"},
               {nan, "transition 1: observation is not finite"},
               {size, "field sizes disagree"}};
  for (const auto& c : cases) {
    const grpc::Status s = InsertAll({Chunk(5, 9), c.chunk, Chunk(5, 10)});
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.reason;
    EXPECT_NE(s.error_message().find("chunk 1 refused"), std::string::npos) << s.error_message();
    EXPECT_NE(s.error_message().find(c.reason), std::string::npos) << s.error_message();
  }
  v1::TransitionChunk anonymous = Chunk(5, 11);
  anonymous.set_actor_id(-1);
  const grpc::Status refused = InsertAll({anonymous});
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(refused.error_message().find("chunk 0 refused, nothing of it inserted: actor_id must be >= 0, got -1"),
            std::string::npos)
      << refused.error_message();
  const v1::ReplayInfo info = Info();
  EXPECT_EQ(info.size(), 10 + 3 * 5);  // the good chunk before each bad one stays
  EXPECT_EQ(info.rejected_chunks(), 3);
}

// One hostile value per field of a chunk, against the radar's bounds (what
// ENV.md's environment can produce, plus 0.1%): each chunk is refused with
// INVALID_ARGUMENT naming its transition and field, and every Info field but
// the refusal count is exactly as before.
TEST(Metrics, EveryStatusFieldHasItsOwnNameAndOnlyCountersEndInTotal) {
  EXPECT_EQ(LearnerMetricName("updates").name, "desac_learner_updates_total");
  EXPECT_EQ(ReplayMetricName("size").name, "desac_replay_size");
  EXPECT_EQ(ReplayMetricName("inserted").name, "desac_replay_inserted_transitions_total");
  EXPECT_EQ(ActorMetricName("env_steps").name, "desac_actor_env_steps_total");
  const auto check = [](const char* prefix, MetricName (*name_of)(std::string_view), const auto& for_each) {
    std::set<std::string> names;
    for_each([&](const char* field, const auto& value) {
      if constexpr (std::is_same_v<std::decay_t<decltype(value)>, std::string>) return;  // a label of desac_*_info
      const MetricName m = name_of(field);
      EXPECT_EQ(m.name.rfind(prefix, 0), 0u) << m.name;
      const bool total = m.name.size() > 6 && m.name.compare(m.name.size() - 6, 6, "_total") == 0;
      EXPECT_EQ(total, m.counter) << m.name;
      EXPECT_TRUE(names.insert(m.name).second) << m.name << " twice";
    });
    return names.size();
  };
  job::TrainStatus status;
  replay::ReplayInfo info;
  RemoteActorCounters counters;
  EXPECT_EQ(check("desac_learner_", LearnerMetricName, [&](auto&& f) { job::ForEachStatusField(status, f); }), 25u);
  EXPECT_EQ(check("desac_replay_", ReplayMetricName, [&](auto&& f) { replay::ForEachReplayInfoField(info, f); }), 15u);
  EXPECT_EQ(check("desac_actor_", ActorMetricName, [&](auto&& f) { ForEachActorCounter(counters, f); }), 6u);
}

TEST(Metrics, DocsListEveryName) {
  const std::string docs = testing::ReadFile(std::string(DESAC_SOURCE_DIR) + "/docs/METRICS.md");
  ASSERT_FALSE(docs.empty());
  const auto listed = [&](const std::string& name) {
    return docs.find("`" + name + "`") != std::string::npos || docs.find("`" + name + "{") != std::string::npos;
  };
  const auto check = [&](MetricName (*name_of)(std::string_view), const auto& for_each) {
    for_each([&](const char* field, const auto& value) {
      if constexpr (!std::is_same_v<std::decay_t<decltype(value)>, std::string>) {
        EXPECT_TRUE(listed(name_of(field).name)) << name_of(field).name << " (" << field << ")";
      }
    });
  };
  job::TrainStatus status;
  replay::ReplayInfo info;
  RemoteActorCounters counters;
  check(LearnerMetricName, [&](auto&& f) { job::ForEachStatusField(status, f); });
  check(ReplayMetricName, [&](auto&& f) { replay::ForEachReplayInfoField(info, f); });
  check(ActorMetricName, [&](auto&& f) { ForEachActorCounter(counters, f); });
  for (const char* name : {"desac_learner_info", "desac_replay_refused_chunks_total",
                           "desac_grpc_server_handling_seconds", "desac_grpc_server_handled_total"}) {
    EXPECT_TRUE(listed(name)) << name;
  }
}

TEST(Metrics, AReplaysCallsAndRefusedChunksAreCountedByMethodCodeAndReason) {
  absl::StatusOr<std::unique_ptr<Metrics>> metrics = Metrics::Start("127.0.0.1:0");
  ASSERT_TRUE(metrics.ok()) << metrics.status();
  ReplayServerOptions o = testing::UnlimitedReplay(1000);
  o.buffer.bounds = job::TransitionBoundsFor(job::TrainOptions().Bounds());
  o.metrics = (*metrics)->server_metrics();
  std::unique_ptr<ReplayServer> server;
  const absl::StatusOr<int> port = testing::StartInto(&server, o);
  ASSERT_TRUE(port.ok()) << port.status();
  (*metrics)->ExposeReplay([s = server.get()] { return s->Info(); });
  auto stub = v1::ReplayService::NewStub(
      grpc::CreateChannel(fmt::format("127.0.0.1:{}", *port), grpc::InsecureChannelCredentials()));
  replay::Transitions zeros(testing::TestSpec());
  const std::vector<float> obs(5, 0.0f), action(1, 0.0f);
  for (int i = 0; i < 4; ++i) zeros.Append(obs.data(), action.data(), 0.0f, obs.data(), false, 0);
  v1::TransitionChunk good, not_finite, bad_id;
  ToProto(zeros, &good);
  not_finite = bad_id = good;
  not_finite.set_rewards(1, NAN);
  bad_id.set_actor_id(-1);
  ASSERT_TRUE(InsertAll(*stub, {good}).ok());
  ASSERT_EQ(InsertAll(*stub, {not_finite}).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  ASSERT_EQ(InsertAll(*stub, {bad_id}).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  grpc::ClientContext context;
  v1::InfoRequest request;
  v1::ReplayInfo answer;
  ASSERT_TRUE(stub->Info(&context, request, &answer).ok());

  const testing::Series s = testing::Scrape((*metrics)->port());
  EXPECT_EQ(Value(s, "desac_replay_inserted_transitions_total"), 4);
  EXPECT_EQ(Value(s, "desac_replay_size"), 4);
  EXPECT_EQ(Value(s, "desac_replay_capacity"), 1000);
  EXPECT_EQ(Value(s, "desac_replay_rejected_chunks_total"), 1);  // the buffer's validation; the id is the service's
  EXPECT_EQ(Value(s, "desac_replay_refused_chunks_total", {{"reason", "invalid"}}), 1);
  EXPECT_EQ(Value(s, "desac_replay_refused_chunks_total", {{"reason", "bad_actor_id"}}), 1);
  EXPECT_EQ(Value(s, "desac_replay_refused_chunks_total", {{"reason", "in_flight_bytes"}}), 0);
  const auto call = [](const char* method, const char* code) {
    return std::map<std::string, std::string>{
        {"grpc_service", "desac.v1.ReplayService"}, {"grpc_method", method}, {"grpc_code", code}};
  };
  EXPECT_EQ(Value(s, "desac_grpc_server_handled_total", call("Insert", "OK")), 1);
  EXPECT_EQ(Value(s, "desac_grpc_server_handled_total", call("Insert", "INVALID_ARGUMENT")), 2);
  EXPECT_EQ(Value(s, "desac_grpc_server_handled_total", call("Info", "OK")), 1);
  const std::map<std::string, std::string> insert = {{"grpc_service", "desac.v1.ReplayService"},
                                                     {"grpc_method", "Insert"}};
  EXPECT_EQ(Value(s, "desac_grpc_server_handling_seconds_count", insert), 3);
  std::map<std::string, std::string> everything = insert;
  everything["le"] = "+Inf";
  EXPECT_EQ(Value(s, "desac_grpc_server_handling_seconds_bucket", everything), 3);
  EXPECT_GT(Value(s, "desac_grpc_server_handling_seconds_sum", insert), 0);
  server->Stop();
}

TEST(Metrics, ABadOrBusyAddressIsAOneLineErrorNamingIt) {
  for (const char* wrong : {"9100", "127.0.0.1:", "127.0.0.1:port", "127.0.0.1:70000"}) {
    const absl::StatusOr<std::unique_ptr<Metrics>> m = Metrics::Start(wrong);
    EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument) << wrong;
    EXPECT_NE(m.status().message().find(wrong), std::string::npos) << m.status();
  }
  absl::StatusOr<std::unique_ptr<Metrics>> first = Metrics::Start("127.0.0.1:0");
  ASSERT_TRUE(first.ok()) << first.status();
  const std::string taken = fmt::format("127.0.0.1:{}", (*first)->port());
  const absl::StatusOr<std::unique_ptr<Metrics>> second = Metrics::Start(taken);
  EXPECT_EQ(second.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(second.status().message(), fmt::format("metrics: cannot listen on {}", taken));
}

TEST(ReplayServerStart, ASecondServerOnABusyPortFailsInsteadOfSharingIt) {
  std::unique_ptr<ReplayServer> first, second;
  const absl::StatusOr<int> port = testing::StartInto(&first, testing::UnlimitedReplay(10));
  ASSERT_TRUE(port.ok()) << port.status();
  ReplayServerOptions o = testing::UnlimitedReplay(10);
  o.listen = fmt::format("127.0.0.1:{}", *port);
  const absl::StatusOr<int> again = testing::StartInto(&second, o);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(again.status().message(), fmt::format("replay server: cannot listen on 127.0.0.1:{}", *port));
}

TEST(ReplayServerHostileInput, EveryFieldOutOfRangeIsRefusedNamingItAndChangesNothing) {
  ReplayServerOptions o = testing::UnlimitedReplay(1000);
  o.buffer.bounds = job::TransitionBoundsFor(job::TrainOptions().Bounds());
  std::unique_ptr<ReplayServer> server;
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(
      fmt::format("127.0.0.1:{}", *testing::StartInto(&server, o)), grpc::InsecureChannelCredentials()));
  replay::Transitions zeros(testing::TestSpec());
  const std::vector<float> obs(5, 0.0f), action(1, 0.0f);
  for (int i = 0; i < 4; ++i) zeros.Append(obs.data(), action.data(), 0.0f, obs.data(), false, 0);
  v1::TransitionChunk good;
  ToProto(zeros, &good);
  ASSERT_TRUE(InsertAll(*stub, {good}).ok());
  const float huge = 1e30f;
  const struct {
    std::function<void(v1::TransitionChunk&)> spoil;
    const char* named;
  } hostile[] = {
      {[](auto& c) { c.set_observations(6, NAN); }, "transition 1: observation is not finite"},
      {[&](auto& c) { c.set_observations(6, huge); },
       "transition 1: observation value 1e+30 at index 1 is beyond what the environment can give"},
      {[&](auto& c) { c.set_next_observations(11, -huge); },
       "transition 2: next observation value -1e+30 at index 1 is beyond"},
      {[](auto& c) { c.set_rewards(3, 3e38f); },
       "transition 3: reward 3e+38 is outside what the environment can give, ["},
      {[](auto& c) { c.set_rewards(0, -1.0f); }, "transition 0: reward -1 is outside"},
      {[](auto& c) { c.set_rewards(0, INFINITY); }, "transition 0: reward is not finite"},
      {[](auto& c) { c.set_actions(2, 1.5f); }, "transition 2: action is outside [-1, 1]"},
      {[](auto& c) { c.set_actions(2, NAN); }, "transition 2: action is outside [-1, 1]"},
      {[](auto& c) { c.set_versions(1, -1); }, "transition 1: weights version is negative"},
      {[](auto& c) { c.set_actor_id(-1); }, "actor_id must be >= 0, got -1"},
      {[](auto& c) { c.set_observation_size(7); },
       "chunk has observations of 7 and actions of 1 values; this replay stores 'radar' (5 and 1)"},
      {[](auto& c) { c.add_rewards(0.0f); }, "field sizes disagree"},
  };
  for (const auto& h : hostile) {
    v1::ReplayInfo before;
    ToProto(server->Info(), &before);
    v1::TransitionChunk chunk = good;
    h.spoil(chunk);
    const grpc::Status s = InsertAll(*stub, {chunk});
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << h.named;
    EXPECT_NE(s.error_message().find(h.named), std::string::npos) << s.error_message();
    v1::ReplayInfo after;
    ToProto(server->Info(), &after);
    EXPECT_LE(after.rejected_chunks() - before.rejected_chunks(), 1) << h.named;
    after.set_rejected_chunks(before.rejected_chunks());
    EXPECT_EQ(after.ShortDebugString(), before.ShortDebugString()) << h.named;
  }
  EXPECT_EQ(server->Info().size, 4);
}

// With a checkpoint folder a chunk is acknowledged once a checkpoint on disk
// holds it; a chunk resent on a new call (same writer and sequence) is
// acknowledged without being stored twice, also by a server restarted from
// the checkpoint.
TEST(ReplayServerAcks, ComeWithTheCheckpointAndResendsAreStoredOnce) {
  const std::string dir = ::testing::TempDir() + "/replay-acks";
  std::filesystem::remove_all(dir);
  ReplayServerOptions o;
  o.buffer.spec = testing::TestSpec();
  o.buffer.capacity = 1000;
  o.buffer.limiter.samples_per_insert = 0;
  o.buffer.limiter.min_size_to_sample = 8;
  o.checkpoint = {dir, 0.05};
  const auto chunk = [](int n, int64_t sequence) {
    v1::TransitionChunk c;
    ToProto(testing::RandomTransitions(n, sequence), &c);
    c.set_writer(42);
    c.set_sequence(sequence);
    return c;
  };
  const auto info = [](v1::ReplayService::Stub& stub) {
    grpc::ClientContext context;
    v1::ReplayInfo i;
    EXPECT_TRUE(stub.Info(&context, v1::InfoRequest{}, &i).ok());
    return i;
  };
  {
    std::unique_ptr<ReplayServer> server;
    const int port = *testing::StartInto(&server, o);
    auto stub = v1::ReplayService::NewStub(
        grpc::CreateChannel(fmt::format("127.0.0.1:{}", port), grpc::InsecureChannelCredentials()));
    std::vector<v1::InsertAck> acks;
    ASSERT_TRUE(InsertAll(*stub, {chunk(10, 1), chunk(6, 2)}, &acks).ok());
    ASSERT_FALSE(acks.empty());
    EXPECT_EQ(acks.back().sequence(), 2);
    EXPECT_EQ(acks.back().rows(), 6);
    EXPECT_EQ(info(*stub).checkpoint_size(), 16);  // acknowledged after the checkpoint holding both
    acks.clear();
    ASSERT_TRUE(InsertAll(*stub, {chunk(6, 2), chunk(4, 3)}, &acks).ok());  // 2 resent
    ASSERT_FALSE(acks.empty());
    EXPECT_EQ(acks.back().sequence(), 3);
    EXPECT_EQ(acks.back().rows(), 4);
    EXPECT_EQ(info(*stub).inserted(), 20);
  }
  std::unique_ptr<ReplayServer> restarted;
  const int port = *testing::StartInto(&restarted, o);
  auto stub = v1::ReplayService::NewStub(
      grpc::CreateChannel(fmt::format("127.0.0.1:{}", port), grpc::InsecureChannelCredentials()));
  EXPECT_EQ(info(*stub).size(), 20);
  std::vector<v1::InsertAck> acks;
  ASSERT_TRUE(InsertAll(*stub, {chunk(4, 3), chunk(5, 4)}, &acks).ok());
  ASSERT_FALSE(acks.empty());
  EXPECT_EQ(acks.back().sequence(), 4);
  EXPECT_EQ(info(*stub).inserted(), 25);
  std::filesystem::remove_all(dir);
}

TEST_F(ReplayServerTest, SampleChecksItsBatchSizeAndHonoursDeadlines) {
  grpc::ClientContext bad;
  v1::SampleRequest request;
  request.set_batch_size(0);
  v1::TransitionChunk batch;
  EXPECT_EQ(stub_->Sample(&bad, request, &batch).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  grpc::ClientContext early;  // below the minimum size: waits until the deadline
  early.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(300));
  request.set_batch_size(4);
  EXPECT_EQ(stub_->Sample(&early, request, &batch).error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
}

TEST_F(ReplayServerTest, ServesTheStandardHealthService) {
  bool serving = false;
  ASSERT_TRUE(testing::HealthCheck(channel_, &serving).ok());
  EXPECT_TRUE(serving);
}

// A link with a 2 s round trip (the proxy delays each way 1 s): a channel of
// ours connects on its first attempt and its call is answered. With the
// connect timeout at the first reconnect backoff (100 ms), attempts timed out
// until the backoff outgrew the handshake: six connections here.
TEST_F(ReplayServerTest, AChannelConnectsAcrossALinkWithASecondsLongRoundTrip) {
  testing::FaultProxy proxy(fmt::format("127.0.0.1:{}", server_->port()));
  proxy.SetDelay(std::chrono::milliseconds(1000));
  auto stub = v1::ReplayService::NewStub(MakeChannel(proxy.address(), {}, grpc::ChannelArguments()));
  grpc::ClientContext context;
  context.set_wait_for_ready(true);
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(12));
  v1::ReplayInfo info;
  const grpc::Status status = stub->Info(&context, v1::InfoRequest{}, &info);
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(proxy.connections_accepted(), 1);
}

// With a token, every ReplayService call without it or with another is
// UNAUTHENTICATED and changes nothing; the health check needs none.
TEST(ReplayServerAuth, EveryCallNeedsTheTokenAndTheHealthCheckDoesNot) {
  ReplayServerOptions o = testing::UnlimitedReplay(100);
  o.security.token = "s3cret-token";
  std::unique_ptr<ReplayServer> server;
  const std::string address = fmt::format("127.0.0.1:{}", *testing::StartInto(&server, o));
  v1::TransitionChunk chunk;
  ToProto(testing::RandomTransitions(4, 1), &chunk);
  const auto deadline = [](grpc::ClientContext* c) {
    c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  };
  for (const std::string token : {"", "wrong-token", "s3cret-token "}) {
    auto channel = MakeChannel(address, {token, {}}, grpc::ChannelArguments());
    auto stub = v1::ReplayService::NewStub(channel);
    EXPECT_EQ(testing::InsertAll(*stub, {chunk}).error_code(), grpc::StatusCode::UNAUTHENTICATED) << token;
    v1::SampleRequest request;
    request.set_batch_size(1);
    v1::TransitionChunk batch;
    grpc::ClientContext sample;
    deadline(&sample);
    EXPECT_EQ(stub->Sample(&sample, request, &batch).error_code(), grpc::StatusCode::UNAUTHENTICATED);
    grpc::ClientContext stream_context;
    deadline(&stream_context);
    auto stream = stub->SampleStream(&stream_context, request);
    EXPECT_FALSE(stream->Read(&batch));
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
    grpc::ClientContext info;
    deadline(&info);
    v1::ReplayInfo i;
    const grpc::Status refused = stub->Info(&info, v1::InfoRequest{}, &i);
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_NE(refused.error_message().find("missing or wrong token"), std::string::npos) << refused.error_message();
    bool serving = false;
    EXPECT_TRUE(testing::HealthCheck(channel, &serving).ok());
    EXPECT_TRUE(serving);
  }
  EXPECT_EQ(server->Info().inserted, 0);
  auto stub = v1::ReplayService::NewStub(MakeChannel(address, {"s3cret-token", {}}, grpc::ChannelArguments()));
  EXPECT_TRUE(testing::InsertAll(*stub, {chunk}).ok());
  EXPECT_EQ(server->Info().inserted, 4);
}

// Calls held open beyond --max-calls are refused with RESOURCE_EXHAUSTED; a
// slot comes back when a call ends.
TEST(ReplayServerLimits, CallsBeyondTheCapAreRefusedAndSlotsComeBack) {
  ReplayServerOptions o;
  o.buffer.spec = testing::TestSpec();
  o.buffer.capacity = 100;
  o.buffer.limiter.samples_per_insert = 0;
  o.buffer.limiter.min_size_to_sample = 50;  // nothing to sample: streams wait
  o.max_calls = 2;
  std::unique_ptr<ReplayServer> server;
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(
      fmt::format("127.0.0.1:{}", *testing::StartInto(&server, o)), grpc::InsecureChannelCredentials()));
  v1::SampleRequest request;
  request.set_batch_size(4);
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::TransitionChunk>>> streams;
  const auto open = [&] {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    contexts.back()->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    streams.push_back(stub->SampleStream(contexts.back().get(), request));
  };
  open();
  open();
  ASSERT_TRUE(testing::WaitUntil([&] { return server->Info().blocked_samples == 2; }, std::chrono::seconds(10)));
  open();  // the third
  v1::TransitionChunk batch;
  EXPECT_FALSE(streams[2]->Read(&batch));
  const grpc::Status refused = streams[2]->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(refused.error_message().find("2 calls open, its limit (--max-calls)"), std::string::npos)
      << refused.error_message();
  contexts[0]->TryCancel();
  EXPECT_EQ(streams[0]->Finish().error_code(), grpc::StatusCode::CANCELLED);
  // The slot is back once the server has seen the call end.
  ASSERT_TRUE(testing::WaitUntil(
      [&] {
        v1::TransitionChunk chunk;
        ToProto(testing::RandomTransitions(1, 1), &chunk);
        return testing::InsertAll(*stub, {chunk}).ok();
      },
      std::chrono::seconds(10)));
  contexts[1]->TryCancel();
  (void)streams[1]->Finish();
}

// Chunks the rate limiter holds back count against --max-in-flight-bytes
// over every stream: one more is refused with RESOURCE_EXHAUSTED, inserting
// nothing; a held chunk's bytes come back when its stream ends.
TEST(ReplayServerLimits, ChunksBeyondTheInFlightBytesAreRefusedAndTheirBytesComeBack) {
  v1::TransitionChunk chunk;
  ToProto(testing::RandomTransitions(4000, 1), &chunk);
  const int64_t bytes = static_cast<int64_t>(chunk.ByteSizeLong());
  ReplayServerOptions o;
  o.buffer.spec = testing::TestSpec();
  o.buffer.capacity = 100'000;
  o.buffer.limiter.samples_per_insert = 1;  // nothing samples: every chunk is held back after the first row
  o.buffer.limiter.min_size_to_sample = 1;
  o.max_message_bytes = static_cast<int>(bytes) + 1024;
  o.max_in_flight_bytes = 2 * bytes + bytes / 2;  // room for two held chunks
  std::unique_ptr<ReplayServer> server;
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(
      fmt::format("127.0.0.1:{}", *testing::StartInto(&server, o)), grpc::InsecureChannelCredentials()));
  struct Call {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReaderWriter<v1::TransitionChunk, v1::InsertAck>> stream;
  };
  std::vector<std::unique_ptr<Call>> calls;
  const auto send = [&] {
    calls.push_back(std::make_unique<Call>());
    calls.back()->context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    calls.back()->stream = stub->Insert(&calls.back()->context);
    EXPECT_TRUE(calls.back()->stream->Write(chunk));
  };
  const auto blocked = [&](int64_t n) {
    return testing::WaitUntil([&] { return server->Info().blocked_inserts == n; }, std::chrono::seconds(10));
  };
  send();
  send();
  ASSERT_TRUE(blocked(2));
  const int64_t inserted = server->Info().inserted;
  send();  // the third: 3 x bytes > the limit
  const grpc::Status refused = calls[2]->stream->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(refused.error_message().find(fmt::format("chunk 0 refused, nothing of it inserted: with its {} bytes the "
                                                     "replay would hold {} bytes",
                                                     bytes, 3 * bytes)),
            std::string::npos)
      << refused.error_message();
  EXPECT_EQ(server->Info().inserted, inserted);
  EXPECT_EQ(server->Info().blocked_inserts, 2);
  calls[0]->context.TryCancel();
  (void)calls[0]->stream->Finish();
  ASSERT_TRUE(blocked(1));
  send();  // fits again
  EXPECT_TRUE(blocked(2));
  for (size_t i : {size_t{1}, size_t{3}}) {
    calls[i]->context.TryCancel();
    (void)calls[i]->stream->Finish();
  }
}

TEST(Auth, ABindBeyondLoopbackNeedsATokenOrInsecure) {
  EXPECT_TRUE(CheckListenAllowed("replay", "127.0.0.1:0", {}).ok());
  EXPECT_TRUE(CheckListenAllowed("replay", "localhost:50051", {}).ok());
  EXPECT_TRUE(CheckListenAllowed("replay", "[::1]:50051", {}).ok());
  const absl::Status refused = CheckListenAllowed("replay", "0.0.0.0:50051", {});
  EXPECT_EQ(refused.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(refused.message().find("refusing to listen on 0.0.0.0:50051 without a token"), std::string::npos)
      << refused.message();
  EXPECT_TRUE(CheckListenAllowed("replay", "0.0.0.0:50051", {"t", false, {}}).ok());
  EXPECT_TRUE(CheckListenAllowed("replay", "0.0.0.0:50051", {"", true, {}}).ok());
  ReplayServerOptions o;
  o.buffer.spec = testing::TestSpec();
  o.listen = "0.0.0.0:0";
  std::unique_ptr<ReplayServer> server;
  EXPECT_EQ(testing::StartInto(&server, o).status().code(), absl::StatusCode::kFailedPrecondition);
}

// TLS material made by deploy/make-tls.sh, once per suite: the deployment's
// CA and certificate, and a second CA that signed nothing of ours.
class ReplayServerTls : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    for (const char* name : {"ours", "theirs"}) {
      const std::string dir = Dir(name);
      std::filesystem::remove_all(dir);
      ASSERT_EQ(std::system(fmt::format("{}/deploy/make-tls.sh {}", DESAC_SOURCE_DIR, dir).c_str()), 0);
    }
  }
  static void TearDownTestSuite() {
    for (const char* name : {"ours", "theirs"}) std::filesystem::remove_all(Dir(name));
  }
  // One per process: ctest runs each test in a process of its own, in parallel.
  static std::string Dir(const char* name) {
    return fmt::format("{}/desac-tls-{}-{}", ::testing::TempDir(), name, getpid());
  }
  static TlsFiles Files(const char* name) {
    const std::string dir = Dir(name);
    return {dir + "/cert.pem", dir + "/key.pem", dir + "/ca.pem", false};
  }
  static Tls Load(const TlsFiles& files) {
    absl::StatusOr<Tls> tls = LoadTls(files);
    EXPECT_TRUE(tls.ok()) << tls.status();
    return tls.ok() ? *tls : Tls{};
  }
  // A server with a token, our certificate and, if asked, mTLS; its address.
  std::string Start(bool mtls) {
    ReplayServerOptions o = testing::UnlimitedReplay(100);
    o.security.token = "s3cret-token";
    TlsFiles files = Files("ours");
    files.require_client_certificate = mtls;
    o.security.tls = Load(files);
    absl::StatusOr<int> port = testing::StartInto(&server_, o);
    EXPECT_TRUE(port.ok()) << port.status();
    return fmt::format("127.0.0.1:{}", port.value_or(0));
  }
  // Info as this client sees it.
  static grpc::Status Info(const std::string& address, const ClientSecurity& client) {
    auto stub = v1::ReplayService::NewStub(MakeChannel(address, client, grpc::ChannelArguments()));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ReplayInfo info;
    return stub->Info(&context, v1::InfoRequest{}, &info);
  }

  std::unique_ptr<ReplayServer> server_;
};

TEST_F(ReplayServerTls, APlaintextClientAndOneTrustingAnotherCaFailTheCaOfTheDeploymentGetsIn) {
  const std::string address = Start(/*mtls=*/false);
  EXPECT_EQ(Info(address, {"s3cret-token", {}}).error_code(), grpc::StatusCode::UNAVAILABLE);
  Tls other_ca;
  other_ca.ca = Load(Files("theirs")).ca;
  EXPECT_EQ(Info(address, {"s3cret-token", other_ca}).error_code(), grpc::StatusCode::UNAVAILABLE);
  Tls ours;
  ours.ca = Load(Files("ours")).ca;  // no client certificate: this server asks for none
  EXPECT_TRUE(Info(address, {"s3cret-token", ours}).ok());
  // Encrypted, the token is still checked, and the health check still needs none.
  EXPECT_EQ(Info(address, {"wrong-token", ours}).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  bool serving = false;
  EXPECT_TRUE(testing::HealthCheck(MakeChannel(address, {"", ours}, grpc::ChannelArguments()), &serving).ok());
  EXPECT_TRUE(serving);
}

TEST_F(ReplayServerTls, WithMtlsAClientNeedsACertificateOfTheDeploymentsCa) {
  const std::string address = Start(/*mtls=*/true);
  Tls no_certificate;
  no_certificate.ca = Load(Files("ours")).ca;
  EXPECT_EQ(Info(address, {"s3cret-token", no_certificate}).error_code(), grpc::StatusCode::UNAVAILABLE);
  Tls foreign = Load(Files("theirs"));  // a certificate our CA did not sign
  foreign.ca = no_certificate.ca;
  foreign.files = {};  // the text above, not the files it came from
  EXPECT_EQ(Info(address, {"s3cret-token", foreign}).error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_TRUE(Info(address, {"s3cret-token", Load(Files("ours"))}).ok());
}

// Puts the certificate, key and CA of `from_dir` into `dir`, each by a rename, as an
// operator replacing them would.
void InstallTls(const std::string& from_dir, const std::string& dir) {
  std::filesystem::create_directories(dir);
  for (const char* file : {"cert.pem", "key.pem", "ca.pem"}) {
    std::filesystem::copy_file(from_dir + "/" + file, dir + "/" + file + ".new",
                               std::filesystem::copy_options::overwrite_existing);
    std::filesystem::rename(dir + "/" + file + ".new", dir + "/" + file);
  }
}

// Info on `channel`, or its error, every 100 ms until it succeeds or 30 s pass.
grpc::Status InfoUntilOk(const std::shared_ptr<grpc::Channel>& channel) {
  auto stub = v1::ReplayService::NewStub(channel);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (true) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
    v1::ReplayInfo info;
    const grpc::Status status = stub->Info(&context, v1::InfoRequest{}, &info);
    if (status.ok() || std::chrono::steady_clock::now() > deadline) return status;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

// A server watching its files serves a replaced certificate and CA to new
// connections without a restart: clients that trust only the new CA get in,
// those that trust only the old one no longer do.
TEST_F(ReplayServerTls, ARotatedCertificateReachesNewConnectionsWithoutARestart) {
  const std::string dir = Dir("rotating");
  InstallTls(Dir("ours"), dir);
  ReplayServerOptions o = testing::UnlimitedReplay(100);
  o.security.token = "s3cret-token";
  o.security.tls = Load({dir + "/cert.pem", dir + "/key.pem", dir + "/ca.pem", false, /*reload_seconds=*/1});
  const absl::StatusOr<int> port = testing::StartInto(&server_, o);
  ASSERT_TRUE(port.ok()) << port.status();
  const std::string address = fmt::format("127.0.0.1:{}", *port);
  Tls old_ca, new_ca;
  old_ca.ca = Load(Files("ours")).ca;
  new_ca.ca = Load(Files("theirs")).ca;
  EXPECT_TRUE(Info(address, {"s3cret-token", old_ca}).ok());
  EXPECT_EQ(Info(address, {"s3cret-token", new_ca}).error_code(), grpc::StatusCode::UNAVAILABLE);

  InstallTls(Dir("theirs"), dir);
  const grpc::Status rotated = InfoUntilOk(MakeChannel(address, {"s3cret-token", new_ca}, grpc::ChannelArguments()));
  EXPECT_TRUE(rotated.ok()) << rotated.error_message();
  EXPECT_EQ(Info(address, {"s3cret-token", old_ca}).error_code(), grpc::StatusCode::UNAVAILABLE);
  std::filesystem::remove_all(dir);
}

// A client watching its CA file reconnects to a server that came back with a
// new certificate once the file holds the new CA, on the same channel; a
// client that read its CA once cannot.
TEST_F(ReplayServerTls, AClientWatchingItsCaFileReconnectsToARotatedServer) {
  const std::string client_dir = Dir("client");
  InstallTls(Dir("ours"), client_dir);
  ClientSecurity watching{"s3cret-token", Load({"", "", client_dir + "/ca.pem", false, /*reload_seconds=*/1})};
  ClientSecurity read_once = watching;
  read_once.tls.files.reload_seconds = 0;
  const std::string address = Start(/*mtls=*/false);
  const auto watching_channel = MakeChannel(address, watching, grpc::ChannelArguments());
  const auto read_once_channel = MakeChannel(address, read_once, grpc::ChannelArguments());
  ASSERT_TRUE(InfoUntilOk(watching_channel).ok());
  ASSERT_TRUE(InfoUntilOk(read_once_channel).ok());

  // The server comes back on its port with the new material; the client's CA file is replaced.
  server_->Stop();
  server_->Wait();
  ReplayServerOptions o = testing::UnlimitedReplay(100);
  o.listen = address;
  o.security.token = "s3cret-token";
  o.security.tls = Load(Files("theirs"));
  std::unique_ptr<ReplayServer> rotated;
  ASSERT_TRUE(testing::StartInto(&rotated, o).ok());
  InstallTls(Dir("theirs"), client_dir);
  const grpc::Status reconnected = InfoUntilOk(watching_channel);
  EXPECT_TRUE(reconnected.ok()) << reconnected.error_message();
  auto stub = v1::ReplayService::NewStub(read_once_channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  v1::ReplayInfo info;
  EXPECT_FALSE(stub->Info(&context, v1::InfoRequest{}, &info).ok());  // its handshakes fail
  rotated->Stop();
  std::filesystem::remove_all(client_dir);
}

// Watching its files, a client still checks that the certificate names the
// server it meant to reach (the name is forced here, as a DNS answer could).
TEST_F(ReplayServerTls, AWatchingClientStillChecksTheServersName) {
  const std::string address = Start(/*mtls=*/false);
  const ClientSecurity watching{"s3cret-token", Load({"", "", Files("ours").ca, false, /*reload_seconds=*/1})};
  for (const auto& [name, expected] :
       {std::pair{"localhost", grpc::StatusCode::OK}, std::pair{"replay", grpc::StatusCode::OK},
        std::pair{"not-desac.example", grpc::StatusCode::UNAVAILABLE}}) {
    grpc::ChannelArguments args;
    args.SetSslTargetNameOverride(name);
    auto stub = v1::ReplayService::NewStub(MakeChannel(address, watching, args));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    // The watcher loads its files on a thread of its own: a handshake before
    // its first load fails (UNAVAILABLE, as seen once in CI under load), and
    // the callers retry that; a name it accepts must get through by the deadline.
    context.set_wait_for_ready(expected == grpc::StatusCode::OK);
    v1::ReplayInfo info;
    EXPECT_EQ(stub->Info(&context, v1::InfoRequest{}, &info).error_code(), expected) << name;
  }
}

TEST_F(ReplayServerTls, MtlsAloneMayBindBeyondLoopbackAndBadFilesAreNamed) {
  ServerSecurity mtls;
  mtls.tls = Load(Files("ours"));
  EXPECT_FALSE(CheckListenAllowed("replay", "0.0.0.0:50051", mtls).ok());  // TLS without mTLS admits anyone
  mtls.tls.require_client_certificate = true;
  EXPECT_TRUE(CheckListenAllowed("replay", "0.0.0.0:50051", mtls).ok());
  mtls.tls.certificate.clear();
  EXPECT_NE(CheckListenAllowed("replay", "127.0.0.1:0", mtls).message().find("--mtls needs --tls-cert"),
            std::string::npos);

  TlsFiles files = Files("ours");
  files.key.clear();
  EXPECT_EQ(LoadTls(files).status().message(), "--tls-cert and --tls-key go together");
  files = Files("ours");
  files.ca.clear();
  files.require_client_certificate = true;
  EXPECT_NE(LoadTls(files).status().message().find("--mtls needs --tls-ca"), std::string::npos);
  files = Files("ours");
  files.ca = "/nonexistent/ca.pem";
  EXPECT_EQ(LoadTls(files).status().message(), "cannot read --tls-ca '/nonexistent/ca.pem'");
  const std::string not_pem = ::testing::TempDir() + "/desac-not-pem";
  std::ofstream(not_pem) << "s3cret-token\n";
  files.ca = not_pem;
  EXPECT_EQ(LoadTls(files).status().message(), fmt::format("--tls-ca '{}' holds no PEM block", not_pem));
  std::filesystem::remove(not_pem);
}

// An actor may report what it can have stepped since its last report: a
// full bucket at first, refilled at the rate up to the burst; a refused
// report takes nothing; actors have buckets of their own.
// Episode reports are checked against the environment's own bounds: the
// pendulum's returns are negative, down to 200 steps of its worst reward.
TEST(EpisodeReports, ReturnsAreCheckedAgainstTheEnvironmentsBounds) {
  const auto report = [](double episode_return) {
    v1::EpisodeReport r;
    r.set_env_steps(200);
    v1::Episode* e = r.add_episodes();
    e->set_episode_return(episode_return);
    e->set_length(200);
    e->set_outcome(v1::OUTCOME_TIMEOUT);
    return r;
  };
  const env::OutputBounds pendulum = job::PresetOptions("pendulum")->Bounds();
  EXPECT_TRUE(EpisodesFromProto(report(-1234.5), pendulum).ok());
  EXPECT_TRUE(EpisodesFromProto(report(0.0), pendulum).ok());
  EXPECT_TRUE(EpisodesFromProto(report(pendulum.min_return), pendulum).ok());
  const absl::Status low = EpisodesFromProto(report(pendulum.min_return * 1.01), pendulum).status();
  EXPECT_EQ(low.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(low.message().find("episode 0: return"), std::string::npos) << low;
  EXPECT_FALSE(EpisodesFromProto(report(1.0), pendulum).ok());
  // The radar's: a negative return is refused.
  EXPECT_FALSE(EpisodesFromProto(report(-1.0), job::TrainOptions().Bounds()).ok());
}

TEST(StepBudget, AReportMayHoldWhatTheActorCanHaveSteppedSinceItsLast) {
  StepBudget budget;
  const StepBudget::Clock::time_point t0{};
  const auto at = [&](double seconds) {
    return t0 + std::chrono::duration_cast<StepBudget::Clock::duration>(std::chrono::duration<double>(seconds));
  };
  ASSERT_EQ(StepBudget::kBurst, 6e8);
  EXPECT_TRUE(budget.Charge(1, 600'000'000, at(0)).ok());
  const absl::Status refused = budget.Charge(1, 1, at(0));
  EXPECT_EQ(refused.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.message().find("env_steps 1 is more than actor 1 can have taken since its last report (at most 0"),
            std::string::npos)
      << refused;
  EXPECT_FALSE(budget.Charge(1, 20'000'001, at(2)).ok());      // 2 s refill 2e7
  EXPECT_TRUE(budget.Charge(1, 20'000'000, at(2)).ok());       // the refusal took nothing
  EXPECT_TRUE(budget.Charge(2, 600'000'000, at(2)).ok());      // another actor's bucket
  EXPECT_FALSE(budget.Charge(1, 600'000'001, at(1000)).ok());  // refilled to the burst, no more
  EXPECT_TRUE(budget.Charge(1, 600'000'000, at(1000)).ok());
}

TEST(Auth, TheTokenComesFromItsFileElseTheEnvironment) {
  const std::string file = ::testing::TempDir() + "/desac-token";
  std::ofstream(file) << "  abc123\n";
  EXPECT_EQ(*LoadToken(file), "abc123");
  std::ofstream(file) << "\n";
  EXPECT_NE(LoadToken(file).status().message().find("is empty"), std::string::npos);
  std::ofstream(file) << "two words\n";
  EXPECT_NE(LoadToken(file).status().message().find("more than one word"), std::string::npos);
  EXPECT_NE(LoadToken("/nonexistent/token").status().message().find("cannot read the token file '/nonexistent/token'"),
            std::string::npos);
  setenv(kTokenEnvironmentVariable, "from-env", 1);
  EXPECT_EQ(*LoadToken(""), "from-env");
  unsetenv(kTokenEnvironmentVariable);
  EXPECT_EQ(*LoadToken(""), "");
  std::filesystem::remove(file);
}

TEST_F(ReplayServerTest, StopWakesABlockedSamplerAndIsIdempotent) {
  auto blocked = std::async(std::launch::async, [&] {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    v1::SampleRequest request;
    request.set_batch_size(4);
    v1::TransitionChunk batch;
    return stub_->Sample(&context, request, &batch).error_code();
  });
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (server_->Info().blocked_samples == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::yield();
  }
  server_->Stop();
  server_->Stop();
  ASSERT_EQ(blocked.wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_NE(blocked.get(), grpc::StatusCode::OK);
}

// Threads of this process, from /proc.
int ThreadCount() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("Threads:", 0) == 0) return std::stoi(line.substr(8));
  }
  return -1;
}

// Calls the limiter holds back wait without a thread each (the callback
// API), and a cancelled one leaves the queue at once.
TEST_F(ReplayServerTest, HeldBackStreamsTakeNoThreadAndLeaveWhenCancelled) {
  constexpr int kStreams = 64;
  const int before = ThreadCount();
  ASSERT_GT(before, 1);
  grpc::CompletionQueue cq;
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientAsyncReader<v1::TransitionChunk>>> readers;
  v1::SampleRequest request;
  request.set_batch_size(4);
  for (int i = 0; i < kStreams; ++i) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    readers.push_back(stub_->PrepareAsyncSampleStream(contexts.back().get(), request, &cq));
    readers.back()->StartCall(reinterpret_cast<void*>(static_cast<intptr_t>(i)));
  }
  const auto waited = [&](int64_t n) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (server_->Info().blocked_samples != n && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    return server_->Info().blocked_samples;
  };
  ASSERT_EQ(waited(kStreams), kStreams);  // the buffer is below its minimum size
  EXPECT_LT(ThreadCount() - before, kStreams / 4) << "threads before " << before;
  for (auto& c : contexts) c->TryCancel();
  EXPECT_EQ(waited(0), 0);
  cq.Shutdown();
  void* tag;
  bool ok;
  while (cq.Next(&tag, &ok)) {
  }
}

}  // namespace
}  // namespace desac::rpc
