// The remote actor's transport, one part at a time, against scripted fake
// servers reached through in-process channels (the parts take any stub): a
// replay that loses an acknowledgement and drops the call, one that refuses
// the token, a learner whose weights stream reconnects and publishes
// versions out of order, and one that answers episode reports as scripted.
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <future>
#include <memory>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/synchronization/mutex.h"
#include "absl/synchronization/notification.h"
#include "desac.grpc.pb.h"
#include "gtest/gtest.h"
#include "rpc/actor_calls.h"
#include "rpc/convert.h"
#include "rpc/remote_policy_source.h"
#include "rpc/remote_reporter.h"
#include "rpc/remote_transition_sink.h"
#include "tests/support/random_transitions.h"

namespace desac::rpc {
namespace {

// How each Insert call of the fake replay goes: it acknowledges the first
// `acknowledge` chunks it reads; reading one more, it ends the call with
// `end`, that chunk's acknowledgement lost.
struct InsertScript {
  int acknowledge = 1 << 30;
  grpc::Status end = grpc::Status::OK;
};

class ScriptedReplay final : public v1::ReplayService::Service {
 public:
  explicit ScriptedReplay(std::vector<InsertScript> scripts) : scripts_(std::move(scripts)) {}

  grpc::Status Insert(grpc::ServerContext*,
                      grpc::ServerReaderWriter<v1::InsertAck, v1::TransitionChunk>* stream) override {
    InsertScript script;
    size_t call;
    {
      absl::MutexLock lock(&mu_);
      call = sequences_.size();
      sequences_.emplace_back();
      if (call < scripts_.size()) script = scripts_[call];
    }
    v1::TransitionChunk chunk;
    for (int read = 0; stream->Read(&chunk); ++read) {
      {
        absl::MutexLock lock(&mu_);
        sequences_[call].push_back(chunk.sequence());
        writers_.push_back(chunk.writer());
      }
      if (read >= script.acknowledge) return script.end;
      v1::InsertAck ack;
      ack.set_sequence(chunk.sequence());
      ack.set_rows(chunk.rewards_size());
      stream->Write(ack);
    }
    return grpc::Status::OK;
  }

  // The sequences each call read, call by call.
  std::vector<std::vector<int64_t>> sequences() const {
    absl::MutexLock lock(&mu_);
    return sequences_;
  }
  std::vector<uint64_t> writers() const {
    absl::MutexLock lock(&mu_);
    return writers_;
  }

 private:
  const std::vector<InsertScript> scripts_;
  mutable absl::Mutex mu_;
  std::vector<std::vector<int64_t>> sequences_ ABSL_GUARDED_BY(mu_);
  std::vector<uint64_t> writers_ ABSL_GUARDED_BY(mu_);
};

// A learner whose first SubscribeWeights call publishes version 3 and, once
// `drop` is notified, fails UNAVAILABLE; the second publishes 5, 4 (older
// than what the actor holds) and 6, then waits for `end` and returns.
class ScriptedLearner final : public v1::LearnerService::Service {
 public:
  grpc::Status SubscribeWeights(grpc::ServerContext*, const v1::WeightsRequest* request,
                                grpc::ServerWriter<v1::Weights>* writer) override {
    int call;
    {
      absl::MutexLock lock(&mu_);
      call = static_cast<int>(requests_.size());
      requests_.push_back(*request);
    }
    if (call == 0) {
      writer->Write(Publication(3));
      drop.WaitForNotification();
      return grpc::Status(grpc::StatusCode::UNAVAILABLE, "restarting");
    }
    for (int64_t version : {5, 4, 6}) writer->Write(Publication(version));
    end.WaitForNotification();
    return grpc::Status::CANCELLED;
  }

  std::vector<v1::WeightsRequest> requests() const {
    absl::MutexLock lock(&mu_);
    return requests_;
  }

  absl::Notification drop, end;

 private:
  static v1::Weights Publication(int64_t version) {
    actor::Policy p;
    auto snapshot = std::make_shared<model::WeightsSnapshot>();
    snapshot->version = version;
    snapshot->tensors.push_back({"trunk.0.weight", {1, 2}, {0.5f, -0.5f}});
    p.weights = snapshot;
    model::NetworkOptions network;
    network.observation_size = 5;
    network.action_size = 1;
    v1::Weights w;
    ToProto(p, network, &w);
    return w;
  }

  mutable absl::Mutex mu_;
  std::vector<v1::WeightsRequest> requests_ ABSL_GUARDED_BY(mu_);
};

// A fake server of `service`, reached in process.
class FakeServer {
 public:
  explicit FakeServer(grpc::Service* service) {
    grpc::ServerBuilder builder;
    builder.RegisterService(service);
    server_ = builder.BuildAndStart();
  }
  ~FakeServer() { server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2)); }
  std::shared_ptr<grpc::Channel> channel() { return server_->InProcessChannel(grpc::ChannelArguments()); }

 private:
  std::unique_ptr<grpc::Server> server_;
};

RemoteActorOptions QuickOptions() {
  RemoteActorOptions o;
  o.replay = "fake-replay:1";
  o.learner = "fake-learner:2";
  o.core.id = 3;
  o.first_backoff_ms = 1;
  o.max_backoff_ms = 5;
  // Each Put waits for its chunk's acknowledgement: the test knows what is in flight.
  o.max_unacknowledged_bytes = 1;
  o.finish_wait_ms = 5'000;
  return o;
}

// A policy source of the server's learner, subscribed on a thread of its own
// as RemoteActor::Run has it.
struct Subscribed {
  explicit Subscribed(FakeServer& server)
      : source(o, calls, counters, v1::LearnerService::NewStub(server.channel())), thread([this] {
          source.Subscribe();
          source.Halted();
        }) {}
  ~Subscribed() { Stop(); }
  void Stop() {
    calls.Halt();
    if (thread.joinable()) thread.join();
  }

  const RemoteActorOptions o = QuickOptions();  // the parts keep a reference
  Calls calls;
  RemoteActorCounters counters;
  RemotePolicySource source;
  std::thread thread;
};

// The replay reads chunk 2, loses its acknowledgement and drops the call: the
// sink reconnects and resends chunk 2 (same writer, same sequence) before 3,
// and counts each chunk sent once.
TEST(RemoteTransitionSink, ReconnectsAndResendsAChunkWhoseAcknowledgementWasLost) {
  ScriptedReplay replay({{1, grpc::Status(grpc::StatusCode::UNAVAILABLE, "restarting")}});
  FakeServer server(&replay);
  const RemoteActorOptions o = QuickOptions();
  Calls calls;
  RemoteActorCounters counters;
  {
    RemoteTransitionSink sink(o, calls, counters, v1::ReplayService::NewStub(server.channel()));
    for (int c = 1; c <= 3; ++c) ASSERT_TRUE(sink.Put(testing::RandomTransitions(4 + c, c)).ok()) << c;
    sink.Finish();
  }
  EXPECT_EQ(replay.sequences(), (std::vector<std::vector<int64_t>>{{1, 2}, {2, 3}}));
  const std::vector<uint64_t> writers = replay.writers();
  ASSERT_EQ(writers.size(), 4u);
  EXPECT_NE(writers[0], 0u);
  for (uint64_t w : writers) EXPECT_EQ(w, writers[0]);
  EXPECT_EQ(counters.chunks_sent.load(), 3);
  EXPECT_EQ(counters.transitions_sent.load(), 5 + 6 + 7);
  EXPECT_EQ(counters.transitions_unacknowledged.load(), 0);
}

// A refused token is final: one error naming the replay and what to give,
// at once, nothing counted as sent, no second call.
TEST(RemoteTransitionSink, ARefusedTokenEndsThePutWithOneLineAndNoRetry) {
  ScriptedReplay replay({{0, grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "bad token")}});
  FakeServer server(&replay);
  const RemoteActorOptions o = QuickOptions();  // the parts keep a reference
  Calls calls;
  RemoteActorCounters counters;
  RemoteTransitionSink sink(o, calls, counters, v1::ReplayService::NewStub(server.channel()));
  const absl::Status s = sink.Put(testing::RandomTransitions(8, 1));
  EXPECT_EQ(s.code(), absl::StatusCode::kUnauthenticated) << s;
  EXPECT_NE(s.message().find("replay fake-replay:1 refused a chunk of 8 transitions"), std::string::npos) << s;
  EXPECT_NE(s.message().find("bad token"), std::string::npos) << s;
  EXPECT_NE(s.message().find("--token-file"), std::string::npos) << s;
  EXPECT_EQ(s.message().find('\n'), std::string::npos) << s;
  EXPECT_EQ(replay.sequences().size(), 1u);
  EXPECT_EQ(counters.transitions_sent.load(), 0);
}

// RESOURCE_EXHAUSTED has two meanings: a quota that frees up (the replay's
// --max-calls or --max-in-flight-bytes) is retried like an outage and the
// chunk goes in; a message over the size limit is final, with what to change.
TEST(RemoteTransitionSink, AQuotaIsRetriedAndAMessageTooLargeIsFinal) {
  struct Outcome {
    absl::Status put;
    std::vector<std::vector<int64_t>> sequences;
    int64_t sent = 0;
  };
  // One chunk put to a replay whose first Insert call ends with `refusal`.
  const auto put_through = [](const std::string& refusal) {
    ScriptedReplay replay({{0, grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, refusal)}});
    FakeServer server(&replay);
    const RemoteActorOptions o = QuickOptions();
    Calls calls;
    RemoteActorCounters counters;
    Outcome out;
    {
      RemoteTransitionSink sink(o, calls, counters, v1::ReplayService::NewStub(server.channel()));
      out.put = sink.Put(testing::RandomTransitions(8, 1));
      if (out.put.ok()) sink.Finish();
    }
    out.sequences = replay.sequences();
    out.sent = counters.transitions_sent.load();
    return out;
  };
  const Outcome quota = put_through("replay: 256 calls open, its limit (--max-calls); try again later");
  EXPECT_TRUE(quota.put.ok()) << quota.put;
  EXPECT_EQ(quota.sequences, (std::vector<std::vector<int64_t>>{{1}, {1}}));  // refused, then resent
  EXPECT_EQ(quota.sent, 8);
  const Outcome too_large = put_through("Received message larger than max (20000 vs. 4096)");
  EXPECT_EQ(too_large.put.code(), absl::StatusCode::kFailedPrecondition) << too_large.put;
  EXPECT_NE(too_large.put.message().find("lower --chunk below the replay's --max-message-bytes"), std::string::npos)
      << too_large.put;
  EXPECT_EQ(too_large.sequences.size(), 1u);  // no retry
  EXPECT_EQ(too_large.sent, 0);
}

// The weights stream: the first publication gives the network; after a
// dropped call the source asks for what is newer than the version it acts
// with, keeps its instance id, and ignores a version older than it holds.
TEST(RemotePolicySource, ReconnectsAskingForNewerWeightsAndIgnoresOlderVersions) {
  ScriptedLearner learner;
  FakeServer server(&learner);
  Subscribed subscribed(server);
  RemotePolicySource& source = subscribed.source;
  absl::StatusOr<model::NetworkOptions> network = source.WaitFirst();
  ASSERT_TRUE(network.ok()) << network.status();
  EXPECT_EQ(network->observation_size, 5);
  absl::StatusOr<std::optional<actor::Policy>> first = source.Newest(0);
  ASSERT_TRUE(first.ok() && first->has_value());
  EXPECT_EQ((*first)->weights->version, 3);
  EXPECT_EQ(subscribed.counters.policy_version.load(), 3);
  learner.drop.Notify();

  std::optional<actor::Policy> newest = *first;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (newest->weights->version != 6 && std::chrono::steady_clock::now() < deadline) {
    absl::StatusOr<std::optional<actor::Policy>> p = source.Newest(newest->serial);
    ASSERT_TRUE(p.ok()) << p.status();
    if (p->has_value()) newest = **p;
    std::this_thread::yield();
  }
  EXPECT_EQ(newest->weights->version, 6);
  EXPECT_EQ(newest->serial, 3);  // 3, 5, 6: version 4 was never taken

  subscribed.Stop();
  learner.end.Notify();
  const std::vector<v1::WeightsRequest> requests = learner.requests();
  ASSERT_EQ(requests.size(), 2u);
  EXPECT_EQ(requests[0].have_version(), -1);
  EXPECT_EQ(requests[1].have_version(), 3);
  EXPECT_EQ(requests[0].actor_id(), 3);
  EXPECT_NE(requests[0].instance(), 0u);
  EXPECT_EQ(requests[1].instance(), requests[0].instance());
}

// A learner refusing the token: the first wait ends with its one line.
TEST(RemotePolicySource, ARefusedWeightsStreamEndsTheFirstWaitWithOneLine) {
  class Refusing final : public v1::LearnerService::Service {
    grpc::Status SubscribeWeights(grpc::ServerContext*, const v1::WeightsRequest*,
                                  grpc::ServerWriter<v1::Weights>*) override {
      return grpc::Status(grpc::StatusCode::PERMISSION_DENIED, "not this token");
    }
  } learner;
  FakeServer server(&learner);
  Subscribed subscribed(server);
  const absl::StatusOr<model::NetworkOptions> network = subscribed.source.WaitFirst();
  EXPECT_EQ(network.status().code(), absl::StatusCode::kPermissionDenied) << network.status();
  EXPECT_NE(network.status().message().find("learner fake-learner:2 refused the weights stream"), std::string::npos)
      << network.status();
  EXPECT_NE(network.status().message().find("not this token"), std::string::npos) << network.status();
  EXPECT_EQ(network.status().message().find('\n'), std::string::npos) << network.status();
}

// A learner whose ReportEpisodes answers the scripted codes in turn (OK once
// they are used up) and keeps every report it was sent.
class ScriptedReports final : public v1::LearnerService::Service {
 public:
  explicit ScriptedReports(std::vector<grpc::Status> answers) : answers_(std::move(answers)) {}
  grpc::Status ReportEpisodes(grpc::ServerContext*, const v1::EpisodeReport* report, v1::ReportSummary*) override {
    absl::MutexLock lock(&mu_);
    reports_.push_back(*report);
    if (answers_.empty()) return grpc::Status::OK;
    const grpc::Status answer = answers_.front();
    if (answers_.size() > 1 || answer.ok()) answers_.erase(answers_.begin());  // the last error repeats
    return answer;
  }
  std::vector<v1::EpisodeReport> reports() const {
    absl::MutexLock lock(&mu_);
    return reports_;
  }

 private:
  mutable absl::Mutex mu_;
  std::vector<grpc::Status> answers_ ABSL_GUARDED_BY(mu_);
  std::vector<v1::EpisodeReport> reports_ ABSL_GUARDED_BY(mu_);
};

std::vector<env::EpisodeRecord> Episodes(int n, double first_return) {
  std::vector<env::EpisodeRecord> episodes(n);
  for (int i = 0; i < n; ++i) episodes[i].episode_return = first_return + i;
  return episodes;
}

// A report the learner cannot take (a refused token; a report it refuses)
// ends the actor's run with one line naming the learner and what it refused;
// it was dropped (INVALID_ARGUMENT) or retried for ever (UNAUTHENTICATED) before.
TEST(RemoteReporter, ARefusedReportEndsTheRunWithOneLine) {
  for (const grpc::Status& refusal : {grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "bad token"),
                                      grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "episode 0 has length -1")}) {
    ScriptedReports learner({refusal});
    FakeServer server(&learner);
    const RemoteActorOptions o = QuickOptions();
    Calls calls;
    RemoteActorCounters counters;
    RemoteReporter reporter(o, calls, counters, v1::LearnerService::NewStub(server.channel()));
    const absl::Status s = reporter.Record(8, Episodes(1, 10.0));
    EXPECT_EQ(static_cast<int>(s.code()), static_cast<int>(refusal.error_code())) << s;
    EXPECT_NE(s.message().find("learner fake-learner:2 refused an episode report (8 env steps, 1 episodes)"),
              std::string::npos)
        << s;
    EXPECT_NE(s.message().find(refusal.error_message()), std::string::npos) << s;
    EXPECT_EQ(s.message().find('\n'), std::string::npos) << s;
    EXPECT_EQ(learner.reports().size(), 1u);  // no retry
  }
}

// A learner away: the report is retried with the next, which carries every
// step and episode of both.
TEST(RemoteReporter, WhatAnUnavailableLearnerMissedGoesWithTheNextReport) {
  ScriptedReports learner({grpc::Status(grpc::StatusCode::UNAVAILABLE, "restarting")});
  FakeServer server(&learner);
  RemoteActorOptions o = QuickOptions();
  o.report_every_ms = 1;
  Calls calls;
  RemoteActorCounters counters;
  RemoteReporter reporter(o, calls, counters, v1::LearnerService::NewStub(server.channel()));
  ASSERT_TRUE(reporter.Record(8, Episodes(2, 10.0)).ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(5));  // past report_every_ms
  ASSERT_TRUE(reporter.Record(8, Episodes(1, 20.0)).ok());
  const std::vector<v1::EpisodeReport> reports = learner.reports();
  ASSERT_EQ(reports.size(), 2u);
  EXPECT_EQ(reports[1].env_steps(), 16);
  ASSERT_EQ(reports[1].episodes_size(), 3);
  EXPECT_EQ(reports[1].episodes(0).episode_return(), 10.0);
  EXPECT_EQ(reports[1].episodes(2).episode_return(), 20.0);
  EXPECT_EQ(counters.env_steps.load(), 16);
  EXPECT_EQ(counters.episodes.load(), 3);
}

// An evaluation's answer is retried while the learner is away, for up to a
// minute; stopping the actor ends the wait at once (it slept through it before).
TEST(RemoteReporter, AnEvaluationAnswerRetriedWhileTheLearnerIsAwayEndsWhenTheActorStops) {
  ScriptedReports learner({grpc::Status(grpc::StatusCode::UNAVAILABLE, "away")});
  FakeServer server(&learner);
  const RemoteActorOptions o = QuickOptions();
  Calls calls;
  RemoteActorCounters counters;
  RemoteReporter reporter(o, calls, counters, v1::LearnerService::NewStub(server.channel()));
  std::future<absl::Status> answered =
      std::async(std::launch::async, [&] { return reporter.RecordEvaluation(7, Episodes(3, 0.0)); });
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (learner.reports().size() < 3 && std::chrono::steady_clock::now() < deadline) std::this_thread::yield();
  ASSERT_GE(learner.reports().size(), 3u);  // retried
  EXPECT_EQ(learner.reports()[0].evaluation_id(), 7);
  calls.Halt();
  ASSERT_EQ(answered.wait_for(std::chrono::seconds(10)), std::future_status::ready);
  EXPECT_TRUE(absl::IsCancelled(answered.get()));
}

}  // namespace
}  // namespace desac::rpc
