// The learner service and the remote sampler over real gRPC on 127.0.0.1, port
// 0, with a Trainer whose "remote" replay is an in-process buffer.
#include "rpc/learner_service.h"

#include <grpcpp/grpcpp.h>

#include <filesystem>
#include <future>
#include <thread>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "gtest/gtest.h"
#include "job/trainer.h"
#include "replay/replay_buffer.h"
#include "rpc/auth.h"
#include "rpc/convert.h"
#include "rpc/remote_actor.h"
#include "rpc/remote_sampler.h"
#include "rpc/replay_service.h"
#include "tests/support/health.h"
#include "tests/support/insert_all.h"
#include "tests/support/random_transitions.h"
#include "tests/support/started_server.h"

namespace desac::rpc {
namespace {

using Clock = std::chrono::steady_clock;

job::TrainOptions Tiny() {
  job::TrainOptions o = *job::PresetOptions("fast");
  o.learner.batch_size = 16;
  o.learner.quantiles = o.learner.target_quantiles = 4;
  o.learner.network.hidden = 8;
  o.learner.workers = 1;
  o.updates = 30;
  o.push_every = 10;
  o.warmup_steps = 100;
  o.min_replay_size = 16;
  o.actor_threads = 0;
  o.eval_episodes = 0;
  o.curriculum = "1@0,9@20";
  return o;
}

class LearnerServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    replay::ReplayBufferOptions b;
    b.spec = testing::TestSpec();
    b.capacity = 1000;
    b.limiter.samples_per_insert = 0;
    b.limiter.min_size_to_sample = 16;
    auto buffer = *replay::ReplayBuffer::Create(b);
    buffer_ = buffer.get();
    dir_ = ::testing::TempDir() + "learner_service_test_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name();
    std::filesystem::remove_all(dir_);
    absl::StatusOr<std::unique_ptr<job::Trainer>> t = job::Trainer::Create(Tiny(), dir_, false, std::move(buffer));
    ASSERT_TRUE(t.ok()) << t.status();
    trainer_ = std::move(*t);
    absl::StatusOr<int> port = testing::StartInto(&server_, LearnerServerOptions{}, trainer_.get());
    ASSERT_TRUE(port.ok()) << port.status();
    stub_ = v1::LearnerService::NewStub(
        grpc::CreateChannel(fmt::format("127.0.0.1:{}", *port), grpc::InsecureChannelCredentials()));
  }

  v1::Status GetStatus() {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::Status s;
    EXPECT_TRUE(stub_->GetStatus(&context, v1::StatusRequest{}, &s).ok());
    return s;
  }

  grpc::Status Report(const std::vector<env::EpisodeRecord>& episodes, int64_t env_steps) {
    v1::EpisodeReport report;
    ToProto(3, env_steps, episodes, &report);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ReportSummary summary;
    return stub_->ReportEpisodes(&context, report, &summary);
  }

  // An actor of 4 radar environments, 64 transitions a chunk, against `replay` and this learner.
  RemoteActorOptions ActorOptions(const std::string& replay) const {
    RemoteActorOptions o;
    o.replay = replay;
    o.learner = fmt::format("127.0.0.1:{}", server_->port());
    o.core.envs = 4;
    o.chunk = 64;
    return o;
  }
  // Whether `actor` counts `n` transitions sent within a minute.
  static bool SentAtLeast(const RemoteActor& actor, int64_t n) {
    const auto deadline = Clock::now() + std::chrono::seconds(60);
    while (actor.counters().transitions_sent.load() < n && Clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return actor.counters().transitions_sent.load() >= n;
  }

  std::string dir_;
  replay::ReplayBuffer* buffer_ = nullptr;  // owned by the trainer
  std::unique_ptr<job::Trainer> trainer_;
  std::unique_ptr<LearnerServer> server_;  // stops before the trainer goes
  std::unique_ptr<v1::LearnerService::Stub> stub_;
};

// A report of more env steps than an actor can have taken since its last
// is refused and counts nothing (rpc/step_budget.h has the arithmetic).
TEST_F(LearnerServiceTest, AReportOfMoreStepsThanAnActorCanTakeIsRefusedAndCountsNothing) {
  ASSERT_TRUE(Report({}, 600'000'000).ok());  // a full bucket: a first report, or one after an outage
  const v1::Status before = GetStatus();
  const grpc::Status refused = Report({{50.0, 10, env::Outcome::kTarget}}, 600'000'000);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(
      refused.error_message().find("env_steps 600000000 is more than actor 3 can have taken since its last report"),
      std::string::npos)
      << refused.error_message();
  const v1::Status after = GetStatus();
  EXPECT_EQ(after.env_steps(), 600'000'000);
  EXPECT_EQ(after.episodes(), before.episodes());
}

// The message cap must hold the policy's weights twice over.
TEST_F(LearnerServiceTest, AMessageCapBelowTwiceTheWeightsIsRefusedAtStart) {
  v1::Weights message;
  ToProto(trainer_->board().Latest(), trainer_->options().learner.network, &message);
  const int weights_bytes = static_cast<int>(message.ByteSizeLong());
  LearnerServerOptions o;
  o.max_message_bytes = std::max(1024, 2 * weights_bytes - 1);
  ASSERT_GT(2 * weights_bytes, o.max_message_bytes) << "a policy of " << weights_bytes << " bytes";
  std::unique_ptr<LearnerServer> small;
  const absl::Status s = testing::StartInto(&small, o, trainer_.get()).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), fmt::format("the policy's weights message is {} bytes, more than half of "
                                     "--max-message-bytes {}",
                                     weights_bytes, o.max_message_bytes));
  o.max_message_bytes = 2 * weights_bytes + 1024;
  EXPECT_TRUE(testing::StartInto(&small, o, trainer_.get()).ok());
}

TEST_F(LearnerServiceTest, SubscribersGetTheNewestWeightsAtOnceThenEveryVersionUntilDone) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  v1::WeightsRequest request;
  request.set_have_version(-1);
  auto reader = stub_->SubscribeWeights(&context, request);
  v1::Weights first;
  ASSERT_TRUE(reader->Read(&first));
  EXPECT_EQ(first.version(), 0);
  EXPECT_TRUE(first.random_actions());  // no env step reported yet: the warm-up
  ASSERT_EQ(first.env_parameters().size(), 1u);
  EXPECT_EQ(first.env_parameters().at("detection_scale"), 1.0f);
  EXPECT_EQ(first.network().observation_size(), 5);
  EXPECT_EQ(first.network().action_size(), 1);
  EXPECT_EQ(first.network().algo(), "desac");
  EXPECT_EQ(first.network().hidden(), 8);
  absl::StatusOr<model::WeightsSnapshot> weights = WeightsFromProto(first);
  ASSERT_TRUE(weights.ok()) << weights.status();
  const actor::Policy published = trainer_->board().Latest();
  ASSERT_EQ(weights->tensors.size(), published.weights->tensors.size());
  for (size_t i = 0; i < weights->tensors.size(); ++i) {
    EXPECT_EQ(weights->tensors[i].name, published.weights->tensors[i].name);
    EXPECT_EQ(weights->tensors[i].shape, published.weights->tensors[i].shape);
    EXPECT_EQ(weights->tensors[i].values, published.weights->tensors[i].values);  // bit for bit
  }

  ASSERT_TRUE(Report({}, 100).ok());  // the warm-up is over
  ASSERT_TRUE(buffer_->Insert(testing::RandomTransitions(64, 1), Clock::now() + std::chrono::seconds(5)).ok());
  std::thread run([&] { EXPECT_TRUE(trainer_->Run(nullptr).ok()); });
  std::vector<v1::Weights> seen;
  for (v1::Weights w; reader->Read(&w);) seen.push_back(w);
  EXPECT_TRUE(reader->Finish().ok());  // the stream ends when the learner is done
  run.join();
  ASSERT_FALSE(seen.empty());
  for (const v1::Weights& w : seen) EXPECT_FALSE(w.random_actions());
  EXPECT_TRUE(seen.back().done());
  // A slow reader may skip publications (it gets the newest), but versions
  // never go back, come every push_every updates and carry their stage.
  int64_t previous = 0;
  for (const v1::Weights& w : seen) {
    EXPECT_GE(w.version(), previous);
    EXPECT_EQ(w.version() % 10, 0);
    EXPECT_EQ(w.env_parameters().at("detection_scale"),
              w.version() >= 20 ? 9.0f : 1.0f);  // curriculum 1@0,9@20
    EXPECT_EQ(w.curriculum_stage(), w.version() >= 20 ? 1 : 0);
    previous = w.version();
  }
  EXPECT_EQ(seen.back().version(), 30);
  const v1::Status s = GetStatus();
  EXPECT_EQ(s.updates(), 30);
  EXPECT_EQ(s.policy_version(), 30);
  EXPECT_TRUE(s.done());
}

// With a token, every LearnerService call without it or with another is
// UNAUTHENTICATED and changes nothing; the health check needs none.
TEST_F(LearnerServiceTest, WithATokenEveryCallNeedsItAndTheHealthCheckDoesNot) {
  std::unique_ptr<LearnerServer> guarded;
  LearnerServerOptions o;
  o.security.token = "s3cret-token";
  const std::string address = fmt::format("127.0.0.1:{}", *testing::StartInto(&guarded, o, trainer_.get()));
  const auto deadline = [](grpc::ClientContext* c) {
    c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  };
  for (const std::string token : {"", "wrong-token"}) {
    auto channel = MakeChannel(address, {token, {}}, grpc::ChannelArguments());
    auto stub = v1::LearnerService::NewStub(channel);
    grpc::ClientContext status_context;
    deadline(&status_context);
    v1::Status status;
    EXPECT_EQ(stub->GetStatus(&status_context, v1::StatusRequest{}, &status).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
    v1::EpisodeReport report;
    ToProto(3, 100, {{101.0, 150, env::Outcome::kTarget}}, &report);
    grpc::ClientContext report_context;
    deadline(&report_context);
    v1::ReportSummary summary;
    EXPECT_EQ(stub->ReportEpisodes(&report_context, report, &summary).error_code(), grpc::StatusCode::UNAUTHENTICATED);
    grpc::ClientContext weights_context;
    deadline(&weights_context);
    v1::WeightsRequest request;
    request.set_have_version(-1);
    auto reader = stub->SubscribeWeights(&weights_context, request);
    v1::Weights weights;
    EXPECT_FALSE(reader->Read(&weights));
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
    bool serving = false;
    EXPECT_TRUE(testing::HealthCheck(channel, &serving).ok());
    EXPECT_TRUE(serving);
  }
  EXPECT_EQ(GetStatus().episodes(), 0);  // the refused report changed nothing
  EXPECT_EQ(GetStatus().env_steps(), 0);
  EXPECT_EQ(guarded->actors_connected(), 0);
  auto stub = v1::LearnerService::NewStub(MakeChannel(address, {"s3cret-token", {}}, grpc::ChannelArguments()));
  grpc::ClientContext context;
  deadline(&context);
  v1::Status status;
  EXPECT_TRUE(stub->GetStatus(&context, v1::StatusRequest{}, &status).ok());
}

// Weights streams beyond --max-calls are refused with RESOURCE_EXHAUSTED and
// do not count as connected actors.
TEST_F(LearnerServiceTest, WeightsStreamsBeyondTheCapAreRefused) {
  std::unique_ptr<LearnerServer> capped;
  LearnerServerOptions o;
  o.max_calls = 1;
  auto stub = v1::LearnerService::NewStub(
      grpc::CreateChannel(fmt::format("127.0.0.1:{}", *testing::StartInto(&capped, o, trainer_.get())),
                          grpc::InsecureChannelCredentials()));
  v1::WeightsRequest request;
  request.set_have_version(-1);
  grpc::ClientContext first_context, second_context;
  for (grpc::ClientContext* c : {&first_context, &second_context}) {
    c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
  }
  auto first = stub->SubscribeWeights(&first_context, request);
  v1::Weights weights;
  ASSERT_TRUE(first->Read(&weights));  // the newest publication at once
  auto second = stub->SubscribeWeights(&second_context, request);
  EXPECT_FALSE(second->Read(&weights));
  EXPECT_EQ(second->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_EQ(capped->actors_connected(), 1);
  first_context.TryCancel();
  (void)first->Finish();
  // A request no actor sends is refused, not counted.
  for (const auto& [actor_id, have_version] : {std::pair{-1, -1L}, std::pair{0, -7L}}) {
    v1::WeightsRequest bad;
    bad.set_actor_id(actor_id);
    bad.set_have_version(have_version);
    grpc::ClientContext c;
    c.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    auto reader = stub->SubscribeWeights(&c, bad);
    EXPECT_FALSE(reader->Read(&weights));
    const grpc::Status s = reader->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("actor_id must be >= 0"), std::string::npos) << s.error_message();
  }
}

TEST_F(LearnerServiceTest, EpisodeReportsReachTheStatusAndBadOnesAreRefused) {
  using env::Outcome;
  ASSERT_TRUE(
      Report({{100.0, 120, Outcome::kTarget}, {50.0, 80, Outcome::kDetected}, {0.0, 500, Outcome::kTimeout}}, 700)
          .ok());
  v1::EpisodeReport bad;
  ToProto(3, 10, {{1.0, 10, Outcome::kTarget}}, &bad);
  bad.mutable_episodes(0)->set_outcome(v1::OUTCOME_UNSPECIFIED);
  grpc::ClientContext context;
  v1::ReportSummary summary;
  const grpc::Status refused = stub_->ReportEpisodes(&context, bad, &summary);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(refused.error_message().find("episode 0: outcome 0"), std::string::npos) << refused.error_message();
  EXPECT_EQ(Report({{1.0, 0, Outcome::kTarget}}, 1).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // Values no actor can report (ENV.md: length <= T = 500, return in [0, 125]),
  // each refused with its field named, the status untouched.
  const struct {
    std::vector<env::EpisodeRecord> episodes;
    int64_t env_steps;
    const char* named;
    int actor_id = 3;
  } hostile[] = {
      {{}, INT64_MAX, "env_steps must be in"},
      {{}, -5, "env_steps must be in"},
      {{{1.0, 10, Outcome::kTarget}, {1.0, 10, Outcome::kTarget}}, 1, "2 ended in 1 env_steps"},
      {{{1e300, 120, Outcome::kTarget}}, 200, "return 1e+300 is outside"},
      {{{-3.0, 120, Outcome::kTarget}}, 200, "return -3 is outside"},
      {{{100.0, 501, Outcome::kTimeout}}, 600, "length 501 is outside [1, 500]"},
      {{{100.0, 120, Outcome::kTarget}}, 200, "actor_id must be >= 0, got -1", -1},
      {{{100.0, 120, Outcome::kTarget}}, 600'000'001, "more than actor 3 can have taken since its last report"},
  };
  // Every status field but the clock's, exactly as before each refusal.
  const auto counters = [&] {
    v1::Status status = GetStatus();
    status.clear_uptime_seconds();
    status.clear_updates_per_second();
    status.clear_env_steps_per_second();
    status.clear_data_wait_share();
    return status.ShortDebugString();
  };
  for (const auto& h : hostile) {
    const std::string before = counters();
    v1::EpisodeReport r;
    ToProto(h.actor_id, h.env_steps, h.episodes, &r);
    grpc::ClientContext c;
    const grpc::Status st = stub_->ReportEpisodes(&c, r, &summary);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << h.named;
    EXPECT_NE(st.error_message().find(h.named), std::string::npos) << st.error_message();
    EXPECT_EQ(counters(), before) << h.named;
  }
  const v1::Status s = GetStatus();
  EXPECT_EQ(s.episodes(), 3);
  EXPECT_EQ(s.env_steps(), 700);
  EXPECT_DOUBLE_EQ(s.recent_return_mean(), 50.0);
  EXPECT_DOUBLE_EQ(s.recent_detection_rate(), 1.0 / 3.0);
  EXPECT_EQ(s.algo(), "desac");
  EXPECT_EQ(s.updates(), 0);
  EXPECT_EQ(s.total_updates(), 30);
  EXPECT_EQ(s.replay_capacity(), 1000);
  EXPECT_EQ(s.actors_connected(), 0);
  EXPECT_GT(s.uptime_seconds(), 0.0);
  EXPECT_FLOAT_EQ(s.alpha(), 0.1);  // the initial temperature, before any update
}

// A RemoteActor against a running replay and this learner: it applies the
// learner's weights, every transition it counts as sent is in the replay,
// and Stop() ends its run with OK; a replay that refuses its token ends the
// run with the server's code and says so.
TEST_F(LearnerServiceTest, ARemoteActorStreamsWhatItCountsAndAReplayRefusingItsTokenEndsItsRun) {
  ReplayServerOptions r = testing::UnlimitedReplay(100'000);
  r.security.token = "right";
  std::unique_ptr<ReplayServer> replay;
  const int replay_port = *testing::StartInto(&replay, r);

  RemoteActorOptions o = ActorOptions(fmt::format("127.0.0.1:{}", replay_port));
  o.security.token = "right";
  RemoteActor actor(o);
  absl::Status run;
  std::thread t([&] { run = actor.Run(); });
  SentAtLeast(actor, 1'024);
  actor.Stop();
  t.join();
  EXPECT_TRUE(run.ok()) << run;
  const int64_t sent = actor.counters().transitions_sent.load();
  EXPECT_GE(sent, 1'024);
  EXPECT_EQ(sent % 64, 0);  // whole chunks of 16 steps of 4 environments
  EXPECT_GE(replay->Info().inserted, sent);
  EXPECT_EQ(actor.counters().policy_version.load(), trainer_->Status().policy_version);

  o.security.token = "wrong";
  o.core.id = 1;  // the first actor's stream may still be closing on the learner
  RemoteActor refused(o);
  const absl::Status s = refused.Run();
  EXPECT_EQ(s.code(), absl::StatusCode::kUnauthenticated) << s;
  EXPECT_NE(s.message().find("replay 127.0.0.1:"), std::string::npos) << s;
  EXPECT_EQ(refused.counters().transitions_sent.load(), 0);
}

// A replay with a checkpoint folder acknowledges only what a checkpoint
// holds; stopped and restarted on its port, it restores them, the actor
// reconnects and resends what was not acknowledged, and nothing is stored
// twice: the replay holds at least what the actor counts as sent and at most
// that plus what still awaits acknowledgement.
TEST_F(LearnerServiceTest, ARemoteActorResendsWhatARestartedReplayDidNotAcknowledgeAndNothingTwice) {
  ReplayServerOptions r = testing::UnlimitedReplay(1'000'000);
  r.checkpoint.dir = dir_ + "-replay";
  r.checkpoint.every_seconds = 0.2;
  std::filesystem::remove_all(r.checkpoint.dir);
  std::filesystem::create_directories(r.checkpoint.dir);
  std::unique_ptr<ReplayServer> replay;
  const int port = *testing::StartInto(&replay, r);
  r.listen = fmt::format("127.0.0.1:{}", port);

  RemoteActorOptions o = ActorOptions(r.listen);
  o.first_backoff_ms = 20;
  o.max_backoff_ms = 100;
  RemoteActor actor(o);
  absl::Status run;
  std::thread t([&] { run = actor.Run(); });
  const bool started = SentAtLeast(actor, 512);
  replay->Stop();  // its final checkpoint holds what it stored; some acknowledgements never leave
  replay.reset();
  const int64_t before = actor.counters().transitions_sent.load();
  const absl::StatusOr<int> restarted = testing::StartInto(&replay, r);
  const bool went_on = restarted.ok() && SentAtLeast(actor, before + 512);
  actor.Stop();
  t.join();
  ASSERT_TRUE(started && restarted.ok() && went_on) << restarted.status() << " " << before;
  EXPECT_TRUE(run.ok()) << run;
  const int64_t sent = actor.counters().transitions_sent.load();
  const int64_t waiting = actor.counters().transitions_unacknowledged.load();
  const int64_t stored = replay->Info().inserted;
  EXPECT_GE(stored, sent);
  EXPECT_LE(stored, sent + waiting);
  // With every checkpoint failing from here, the replay still stops: streams
  // that waited for a checkpoint's acknowledgement end when cancelled.
  std::filesystem::remove_all(r.checkpoint.dir);
  auto stopped = std::async(std::launch::async, [&] { replay.reset(); });
  EXPECT_EQ(stopped.wait_for(std::chrono::seconds(20)), std::future_status::ready);
}

TEST(StatusMessage, HasEveryFieldOfArchitectureMd) {
  const google::protobuf::Descriptor* d = v1::Status::descriptor();
  for (const char* name : {"algo",
                           "updates",
                           "env_steps",
                           "policy_version",
                           "updates_per_second",
                           "env_steps_per_second",
                           "actors_connected",
                           "replay_size",
                           "replay_capacity",
                           "detection_scale",
                           "curriculum_stage",
                           "alpha",
                           "critic_loss",
                           "actor_loss",
                           "epistemic_mean",
                           "aleatoric_mean",
                           "episodes",
                           "recent_return_mean",
                           "recent_detection_rate",
                           "uptime_seconds"}) {
    EXPECT_NE(d->FindFieldByName(name), nullptr) << name;
  }
}

TEST(Convert, WeightsRoundTripAndBadTensorsAreRefused) {
  actor::Policy p;
  auto snapshot = std::make_shared<model::WeightsSnapshot>();
  snapshot->version = 42;
  snapshot->tensors.push_back({"trunk.0.weight", {2, 3}, {1, -2, 3.5f, 0, 1e-30f, -7}});
  p.weights = snapshot;
  p.env_parameters = {{"detection_scale", 4.0f}};
  model::NetworkOptions network;
  network.observation_size = 3;
  network.action_size = 2;
  network.hidden = 7;
  v1::Weights w;
  ToProto(p, network, &w);
  ASSERT_EQ(w.env_parameters().size(), 1u);
  EXPECT_EQ(w.env_parameters().at("detection_scale"), 4.0f);
  absl::StatusOr<model::NetworkOptions> shape_back = NetworkFromProto(w.network());
  ASSERT_TRUE(shape_back.ok()) << shape_back.status();
  EXPECT_EQ(shape_back->observation_size, 3);
  EXPECT_EQ(shape_back->action_size, 2);
  EXPECT_EQ(shape_back->hidden, 7);
  EXPECT_EQ(w.tensors(0).data().size(), 6 * sizeof(float));
  absl::StatusOr<model::WeightsSnapshot> back = WeightsFromProto(w);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->version, 42);
  EXPECT_EQ(back->tensors[0].values, snapshot->tensors[0].values);
  EXPECT_EQ(back->tensors[0].shape, (std::vector<int64_t>{2, 3}));
  v1::Weights short_data = w;
  short_data.mutable_tensors(0)->mutable_data()->pop_back();
  EXPECT_NE(WeightsFromProto(short_data).status().message().find("tensor 'trunk.0.weight': 23 bytes for 6 float32"),
            std::string::npos);
  v1::Weights wrong_type = w;
  wrong_type.mutable_tensors(0)->set_dtype("float64");
  EXPECT_EQ(WeightsFromProto(wrong_type).status().code(), absl::StatusCode::kInvalidArgument);
  v1::NetworkShape shape = w.network();
  shape.set_algo("ppo");
  EXPECT_EQ(NetworkFromProto(shape).status().code(), absl::StatusCode::kInvalidArgument);
  shape = w.network();
  shape.set_observation_size(0);  // a learner from before the sizes travelled, or a broken one
  EXPECT_EQ(NetworkFromProto(shape).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(RemoteSampler, PrefetchesBatchesFromAReplayServerAndCloseWakesIt) {
  std::unique_ptr<ReplayServer> server;
  ReplayServerOptions o;
  o.buffer.spec = testing::TestSpec();
  o.buffer.capacity = 1000;
  o.buffer.limiter.samples_per_insert = 0;
  o.buffer.limiter.min_size_to_sample = 8;
  const int port = *testing::StartInto(&server, o);
  auto stub = v1::ReplayService::NewStub(
      grpc::CreateChannel(fmt::format("127.0.0.1:{}", port), grpc::InsecureChannelCredentials()));
  {
    v1::TransitionChunk chunk;
    replay::Transitions t = testing::RandomTransitions(64, 7);
    for (int64_t i = 0; i < t.size(); ++i) t.rewards[i] = static_cast<float>(i);  // traceable rows
    ToProto(t, &chunk);
    ASSERT_TRUE(testing::InsertAll(*stub, {chunk}).ok());
  }
  RemoteSamplerOptions so;
  so.replay = fmt::format("127.0.0.1:{}", port);
  so.batch_size = 8;
  so.info_every_ms = 20;
  std::unique_ptr<RemoteSampler> sampler = *RemoteSampler::Create(so);
  replay::Transitions batch;
  ASSERT_TRUE(sampler->Sample(8, &batch, Clock::now() + std::chrono::seconds(10)).ok());
  ASSERT_EQ(batch.size(), 8);
  for (float r : batch.rewards) {
    EXPECT_EQ(r, std::floor(r));
    EXPECT_TRUE(r >= 0 && r < 64);
  }
  EXPECT_EQ(sampler->Sample(4, &batch, Clock::now()).code(), absl::StatusCode::kInvalidArgument);
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  while (sampler->Info().size != 64 && Clock::now() < deadline) std::this_thread::yield();
  EXPECT_EQ(sampler->Info().size, 64);
  EXPECT_EQ(sampler->Info().capacity, 1000);
  sampler->Close();
  EXPECT_EQ(sampler->Sample(8, &batch, Clock::now() + std::chrono::seconds(10)).code(), absl::StatusCode::kCancelled);
}

TEST(RemoteSampler, AnUnreachableReplayIsADeadlineNotAnError) {
  RemoteSamplerOptions so;
  so.replay = "127.0.0.1:1";  // nothing listens on port 1
  so.batch_size = 8;
  std::unique_ptr<RemoteSampler> sampler = *RemoteSampler::Create(so);
  replay::Transitions batch;
  EXPECT_EQ(sampler->Sample(8, &batch, Clock::now() + std::chrono::milliseconds(300)).code(),
            absl::StatusCode::kDeadlineExceeded);
}

TEST(ActorIdFromHostname, TakesAStatefulSetOrdinalElseAStableHash) {
  EXPECT_EQ(ActorIdFromHostname("desac-actor-0"), 0);
  EXPECT_EQ(ActorIdFromHostname("desac-actor-7"), 7);
  EXPECT_EQ(ActorIdFromHostname("desac-actor-123"), 123);
  // FNV-1a 64 of the name, modulo 2^31 - 1 (computed by hand in Python).
  EXPECT_EQ(ActorIdFromHostname("3f2a9c1b0d4e"), 202515413);
  EXPECT_EQ(ActorIdFromHostname("desac-actor-12x"), 31014270);
  EXPECT_EQ(ActorIdFromHostname("desac-actor-1234567890"), 734336123);  // too long for an ordinal
}

// A replay that answers every sample with a batch one reward short.
class MismatchedReplay final : public v1::ReplayService::Service {
 public:
  grpc::Status SampleStream(grpc::ServerContext* context, const v1::SampleRequest* request,
                            grpc::ServerWriter<v1::TransitionChunk>* writer) override {
    v1::TransitionChunk batch;
    ToProto(testing::RandomTransitions(request->batch_size(), 1), &batch);
    batch.mutable_rewards()->RemoveLast();
    while (!context->IsCancelled() && writer->Write(batch)) {
    }
    return grpc::Status::OK;
  }
  grpc::Status Info(grpc::ServerContext*, const v1::InfoRequest*, v1::ReplayInfo*) override { return grpc::Status::OK; }
};

// A learner fed by a fake replay whose batches' fields disagree refuses each
// before it becomes a tensor and ends with an error saying so, not a crash.
TEST(RemoteLearner, AFakeReplaySendingMismatchedFieldsGetsAnErrorNotACrash) {
  MismatchedReplay fake;
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&fake);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  ASSERT_GT(port, 0);
  job::TrainOptions o = Tiny();
  o.max_skipped_in_a_row = 3;
  RemoteSamplerOptions s;
  s.replay = fmt::format("127.0.0.1:{}", port);
  s.batch_size = o.learner.batch_size;
  absl::StatusOr<std::unique_ptr<RemoteSampler>> sampler = RemoteSampler::Create(s);
  ASSERT_TRUE(sampler.ok()) << sampler.status();
  const std::string dir = ::testing::TempDir() + "learner_service_test_mismatched";
  std::filesystem::remove_all(dir);
  std::unique_ptr<job::Trainer> trainer = *job::Trainer::Create(o, dir, false, std::move(*sampler));
  const absl::Status run = trainer->Run(nullptr);
  EXPECT_EQ(run.code(), absl::StatusCode::kFailedPrecondition) << run;
  EXPECT_NE(run.message().find("batch from the replay refused: field sizes disagree"), std::string::npos) << run;
  EXPECT_EQ(trainer->Status().refused_batches, 3);
  EXPECT_EQ(trainer->Status().updates, 0);
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
}

}  // namespace
}  // namespace desac::rpc
