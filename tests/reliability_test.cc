// Crashes of real processes on 127.0.0.1 (label `reliability`): what survives
// a kill -9 of the replay server or of the learner.
#include <grpcpp/grpcpp.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "gtest/gtest.h"
#include "tests/support/fault_proxy.h"
#include "tests/support/services.h"

namespace desac {
namespace {

using std::chrono::seconds;
using testing::ChildProcess;
using testing::ReadFile;
using testing::WaitUntil;

v1::ReplayInfo Info(v1::ReplayService::Stub& stub) {
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + seconds(5));
  v1::ReplayInfo info;
  if (!stub.Info(&context, v1::InfoRequest{}, &info).ok()) info.set_size(-1);
  return info;
}

// The first integer captured by `pattern` in `text`, -1 if none.
int64_t Captured(const std::string& text, const std::string& pattern) {
  std::smatch m;
  return std::regex_search(text, m, std::regex(pattern)) ? std::stoll(m[1]) : -1;
}

// Waits for each actor to exit 0 after the learner's budget and returns the
// transitions they count as stored, checking each stored some and left
// none unacknowledged.
int64_t StoredByStoppedActors(const std::vector<std::unique_ptr<ChildProcess>>& actors, const std::string& dir) {
  int64_t stored_by_actors = 0;
  for (size_t id = 0; id < actors.size(); ++id) {
    EXPECT_EQ(actors[id]->Wait(seconds(30)), 0);
    const std::string log = ReadFile(fmt::format("{}/actor{}.log", dir, id));
    const int64_t stored = Captured(log, "stopped; [0-9]+ env steps, ([0-9]+) transitions stored by the replay");
    EXPECT_GT(stored, 0) << log;
    EXPECT_EQ(Captured(log, "([0-9]+) not acknowledged, "), 0) << log;
    stored_by_actors += stored;
  }
  return stored_by_actors;
}

// The count of the newest progress line in an actor's log; -1 before the first.
int64_t NewestStoredCount(const std::string& log_path) {
  const std::string log = ReadFile(log_path);
  static const std::regex line("([0-9]+) transitions stored by the replay");
  int64_t last = -1;
  for (auto it = std::sregex_iterator(log.begin(), log.end(), line); it != std::sregex_iterator(); ++it) {
    last = std::stoll((*it)[1]);
  }
  return last;
}

// The replay, checkpointing every 0.2 s, is killed (SIGKILL) mid-run and
// restarted from its checkpoint: it holds at least what its last checkpoint
// held, the actors resend what it had not acknowledged and go on, and in the
// end what the actors count as stored is exactly what the replay inserted:
// no transition lost, none stored twice.
TEST(Reliability, AKilledReplayComesBackFromItsCheckpointAndTheActorsLoseNothing) {
  const std::string dir = testing::Dir("reliability_replay");
  const std::string replay_address = fmt::format("127.0.0.1:{}", testing::FreePort());
  const std::string learner_address = fmt::format("127.0.0.1:{}", testing::FreePort());
  // No rate limiter: every chunk goes in as it comes, so the last ones are
  // acknowledged too when the learner is done.
  const std::vector<std::string> replay_args = {"replay",
                                                "--listen",
                                                replay_address,
                                                "--min-size",
                                                "256",
                                                "--capacity",
                                                "20000",
                                                "--samples-per-insert",
                                                "0",
                                                "--checkpoint-dir",
                                                dir + "/replay-checkpoint",
                                                "--checkpoint-every-s",
                                                "0.2"};
  auto replay = std::make_unique<ChildProcess>(DESAC_BINARY, replay_args, dir + "/replay1.log");
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", learner_address, "--replay", replay_address, "--config",
                        testing::TinyConfig(dir, 3000), "--out", dir + "/run"},
                       dir + "/learner.log");
  testing::ListeningAddress(dir + "/learner.log");  // so that no actor waits in a backoff
  std::vector<std::unique_ptr<ChildProcess>> actors;
  for (int id = 0; id < 2; ++id) {
    actors.push_back(std::make_unique<ChildProcess>(
        DESAC_BINARY,
        std::vector<std::string>{"actor", "--replay", replay_address, "--learner", learner_address, "--id",
                                 std::to_string(id), "--envs", "8", "--chunk", "64", "--log-every-ms", "300",
                                 // ~5,000 env steps/s each, not all a core can do
                                 "--env-step-cost-us", "200", "--env-step-cost-mode", "sleep"},
        fmt::format("{}/actor{}.log", dir, id)));
  }
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(replay_address, grpc::InsecureChannelCredentials()));
  int64_t checkpointed = 0;
  ASSERT_TRUE(WaitUntil(
      [&] {
        checkpointed = Info(*stub).checkpoint_size();
        return checkpointed >= 1024;
      },
      seconds(60)))
      << ReadFile(dir + "/replay1.log") << ReadFile(dir + "/learner.log");
  replay->Signal(SIGKILL);
  EXPECT_EQ(replay->Wait(seconds(10)), 128 + SIGKILL);

  replay = std::make_unique<ChildProcess>(DESAC_BINARY, replay_args, dir + "/replay2.log");
  ASSERT_TRUE(WaitUntil([&] { return Info(*stub).size() >= 0; }, seconds(30))) << ReadFile(dir + "/replay2.log");
  const std::string restarted = ReadFile(dir + "/replay2.log");
  const int64_t restored = Captured(restarted, "restored ([0-9]+) transitions");
  EXPECT_GE(restored, checkpointed) << restarted;

  // The actors reconnect and the run goes on to the learner's budget.
  EXPECT_EQ(learner.Wait(seconds(180)), 0) << ReadFile(dir + "/learner.log");
  const int64_t stored_by_actors = StoredByStoppedActors(actors, dir);
  const v1::ReplayInfo end = Info(*stub);
  EXPECT_GT(end.inserted(), restored);  // it went on after the restart
  EXPECT_EQ(end.inserted(), stored_by_actors);
  replay->Signal(SIGTERM);
  EXPECT_EQ(replay->Wait(seconds(30)), 0) << ReadFile(dir + "/replay2.log");
}

// The learner is killed (SIGKILL) between checkpoints and restarted on its
// run folder, as compose and k8s restart it (--resume-if-exists): it goes on
// from its checkpoint, publishes versions above every one it published
// before (no actor sees one go back), and its metrics keep one row per update.
TEST(Reliability, AKilledLearnerResumesWithNewerVersionsAndNoDuplicateRows) {
  const std::string dir = testing::Dir("reliability_learner");
  const std::string learner_address = fmt::format("127.0.0.1:{}", testing::FreePort());
  ChildProcess replay(DESAC_BINARY,
                      {"replay", "--listen", "127.0.0.1:0", "--min-size", "256", "--samples-per-insert", "0"},
                      dir + "/replay.log");
  const std::string replay_address = testing::ListeningAddress(dir + "/replay.log");
  const std::string config = dir + "/config.json";
  std::ofstream(config) << R"({"updates": 100000000, "warmup_steps": 256, "log_every": 50, "push_every": 10,
      "checkpoint_every": 200, "eval_every": 0,
      "learner": {"batch_size": 32, "quantiles": 8, "target_quantiles": 8, "hidden": 16, "workers": 1}})";
  const std::vector<std::string> learner_args = {"learner",      "--listen",          learner_address, "--replay",
                                                 replay_address, "--config",          config,          "--out",
                                                 dir + "/run",   "--resume-if-exists"};
  auto learner = std::make_unique<ChildProcess>(DESAC_BINARY, learner_args, dir + "/learner1.log");
  ChildProcess actor(DESAC_BINARY,
                     {"actor", "--replay", replay_address, "--learner", learner_address, "--envs", "8", "--chunk", "64",
                      "--log-every-ms", "300", "--env-step-cost-us", "200", "--env-step-cost-mode", "sleep"},
                     dir + "/actor.log");
  int64_t before = -1;
  ASSERT_TRUE(WaitUntil(
      [&] {
        const nlohmann::json s = testing::Status(learner_address);
        if (!s.is_object() || s["updates"].get<int64_t>() < 500) return false;
        before = s["policy_version"].get<int64_t>();
        return true;
      },
      seconds(120)))
      << ReadFile(dir + "/learner1.log");
  // Versions published after the status was read are newer still: wait for
  // the actor to hold one, so that "never older than what it holds" is tested.
  ASSERT_TRUE(WaitUntil([&] { return testing::LoggedVersion(dir + "/actor.log") >= before; }, seconds(30)));
  learner->Signal(SIGKILL);
  EXPECT_EQ(learner->Wait(seconds(10)), 128 + SIGKILL);
  const int64_t held = testing::LoggedVersion(dir + "/actor.log");

  learner = std::make_unique<ChildProcess>(DESAC_BINARY, learner_args, dir + "/learner2.log");
  int64_t after = -1, steps_after = -1;
  ASSERT_TRUE(WaitUntil(
      [&] {
        const nlohmann::json s = testing::Status(learner_address);
        if (!s.is_object()) return false;
        after = s["policy_version"].get<int64_t>();
        steps_after = s["updates"].get<int64_t>();
        return true;
      },
      seconds(60)))
      << ReadFile(dir + "/learner2.log");
  EXPECT_GT(after, held);
  EXPECT_GE(steps_after, 200);  // from its checkpoint, not from scratch
  // The actor goes on with the new learner's versions, all above the old ones.
  ASSERT_TRUE(WaitUntil([&] { return testing::LoggedVersion(dir + "/actor.log") > held; }, seconds(60)))
      << ReadFile(dir + "/actor.log");
  EXPECT_EQ(ReadFile(dir + "/actor.log").find("ignoring weights version"), std::string::npos);
  EXPECT_NE(ReadFile(dir + "/learner2.log").find("(resumed)"), std::string::npos) << ReadFile(dir + "/learner2.log");
  // Two metrics rows past the restart, however loaded the machine is.
  ASSERT_TRUE(WaitUntil(
      [&] {
        const nlohmann::json s = testing::Status(learner_address);
        return s.is_object() && s["updates"].get<int64_t>() >= steps_after + 100;
      },
      seconds(120)))
      << ReadFile(dir + "/learner2.log");

  learner->Signal(SIGTERM);
  EXPECT_EQ(learner->Wait(seconds(60)), 0) << ReadFile(dir + "/learner2.log");
  actor.Signal(SIGTERM);
  EXPECT_EQ(actor.Wait(seconds(30)), 0);
  std::set<int64_t> updates;
  std::ifstream metrics(dir + "/run/metrics.jsonl");
  int rows = 0;
  for (std::string line; std::getline(metrics, line);) {
    const nlohmann::json row = nlohmann::json::parse(line);
    if (!row.contains("critic_loss")) continue;
    ++rows;
    EXPECT_TRUE(updates.insert(row["update"].get<int64_t>()).second) << "update " << row["update"] << " twice";
  }
  // One row every log_every = 50 updates from the first to the last: none
  // twice (above), none missing across the restart.
  ASSERT_FALSE(updates.empty());
  EXPECT_EQ(*updates.begin(), 50);
  EXPECT_GE(*updates.rbegin(), steps_after + 100);
  EXPECT_EQ(rows, *updates.rbegin() / 50);
  replay.Signal(SIGTERM);
  EXPECT_EQ(replay.Wait(seconds(30)), 0);
}

// How many times `needle` occurs in `text`.
int64_t Occurrences(const std::string& text, const std::string& needle) {
  int64_t n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + needle.size())) ++n;
  return n;
}

// Actors and the learner reach the replay through fault proxies, each way
// delayed 50 ms, and every connection through them is reset three times
// while the run trains: in the end what the actors count as stored is
// exactly what the replay inserted (nothing lost, nothing twice), and each
// process logs each reset once as an outage and once as over.
TEST(Reliability, UnderDelayAndResetsNothingIsLostOrStoredTwiceAndEachOutageIsOneLine) {
  const std::string dir = testing::Dir("reliability_proxy");
  // No rate limiter: every chunk goes in as it comes, so the last ones are
  // acknowledged too when the learner is done.
  ChildProcess replay(
      DESAC_BINARY,
      {"replay", "--listen", "127.0.0.1:0", "--min-size", "256", "--capacity", "50000", "--samples-per-insert", "0"},
      dir + "/replay.log");
  const std::string replay_address = testing::ListeningAddress(dir + "/replay.log");
  testing::FaultProxy for_actors(replay_address), for_learner(replay_address);
  for (testing::FaultProxy* p : {&for_actors, &for_learner}) p->SetDelay(std::chrono::milliseconds(50));
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", for_learner.address(), "--config",
                        testing::TinyConfig(dir, 2000), "--out", dir + "/run"},
                       dir + "/learner.log");
  const std::string learner_address = testing::ListeningAddress(dir + "/learner.log");
  std::vector<std::unique_ptr<ChildProcess>> actors;
  for (int id = 0; id < 2; ++id) {
    actors.push_back(std::make_unique<ChildProcess>(
        DESAC_BINARY,
        std::vector<std::string>{"actor", "--replay", for_actors.address(), "--learner", learner_address, "--id",
                                 std::to_string(id), "--envs", "8", "--chunk", "64", "--env-step-cost-us", "200",
                                 "--env-step-cost-mode", "sleep"},
        fmt::format("{}/actor{}.log", dir, id)));
  }
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(replay_address, grpc::InsecureChannelCredentials()));
  const auto updates = [&] {
    const nlohmann::json s = testing::Status(learner_address);
    return s.is_object() ? s["updates"].get<int64_t>() : -1;
  };
  constexpr int kResets = 3;
  for (int reset = 0; reset < kResets; ++reset) {
    // Each reset comes once both the actors' inserts and the learner's batches flow again.
    const int64_t inserted = Info(*stub).inserted(), done = updates();
    ASSERT_TRUE(
        WaitUntil([&] { return Info(*stub).inserted() >= inserted + 512 && updates() >= done + 50; }, seconds(90)))
        << "reset " << reset << "\n"
        << ReadFile(dir + "/learner.log") << ReadFile(dir + "/actor0.log");
    for (testing::FaultProxy* p : {&for_actors, &for_learner}) p->ResetAll();
  }
  EXPECT_EQ(learner.Wait(seconds(240)), 0) << ReadFile(dir + "/learner.log");
  const int64_t stored_by_actors = StoredByStoppedActors(actors, dir);
  for (size_t id = 0; id < actors.size(); ++id) {
    const std::string log = ReadFile(fmt::format("{}/actor{}.log", dir, id));
    const std::string replay_name = "replay " + for_actors.address();
    EXPECT_EQ(Occurrences(log, replay_name + " unavailable"), kResets) << log;
    EXPECT_EQ(Occurrences(log, replay_name + " reachable again"), kResets) << log;
  }
  EXPECT_EQ(Info(*stub).inserted(), stored_by_actors);
  const std::string learner_log = ReadFile(dir + "/learner.log");
  const std::string sampling = "replay " + for_learner.address() + " (sampling)";
  EXPECT_EQ(Occurrences(learner_log, sampling + " unavailable"), kResets) << learner_log;
  EXPECT_EQ(Occurrences(learner_log, sampling + " reachable again"), kResets) << learner_log;
  // Each outage was the reset itself, not a silent connection its keepalive found later.
  EXPECT_EQ(Occurrences(learner_log, "keepalive watchdog timeout"), 0) << learner_log;
  replay.Signal(SIGTERM);
  EXPECT_EQ(replay.Wait(seconds(30)), 0) << ReadFile(dir + "/replay.log");
}

// A partition between an actor and its replay (the proxy holds every byte,
// both connections stay open): the actor keeps its progress line, says every
// 5 s what it waits for and on whom, and logs the outage when its keepalive
// finds the replay silent, while the partition lasts; when it heals the
// actor goes on. The same for a replay frozen by SIGSTOP with the default
// unacknowledged cap (a write held by flow control, not by the cap).
TEST(Reliability, AnActorBehindAPartitionOrBeforeAFrozenReplaySaysWhatItWaitsFor) {
  const std::string dir = testing::Dir("reliability_partition");
  ChildProcess replay(DESAC_BINARY, {"replay", "--listen", "127.0.0.1:0", "--samples-per-insert", "0"},
                      dir + "/replay.log");
  const std::string replay_address = testing::ListeningAddress(dir + "/replay.log");
  testing::FaultProxy proxy(replay_address);
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config",
                        testing::TinyConfig(dir), "--out", dir + "/run"},
                       dir + "/learner.log");
  const std::string learner_address = testing::ListeningAddress(dir + "/learner.log");
  ChildProcess actor(
      DESAC_BINARY,
      {"actor", "--replay", proxy.address(), "--learner", learner_address, "--envs", "8", "--log-every-ms", "1000"},
      dir + "/actor.log");
  const std::string log_path = dir + "/actor.log";
  const auto stored = [&] { return NewestStoredCount(log_path); };
  const auto progress_lines = [&] { return Occurrences(ReadFile(log_path), "transitions stored by the replay"); };
  ASSERT_TRUE(WaitUntil([&] { return stored() > 0; }, seconds(60))) << ReadFile(log_path);

  proxy.SetBlackhole(true);
  const int64_t lines_before = progress_lines();
  const std::string who = "replay " + proxy.address();
  // Keepalive: a ping after 5 s without an answer and as long again for it.
  EXPECT_TRUE(
      WaitUntil([&] { return ReadFile(log_path).find(who + " unavailable") != std::string::npos; }, seconds(40)))
      << ReadFile(log_path);
  std::string log = ReadFile(log_path);
  EXPECT_TRUE(std::regex_search(
      log, std::regex("actor 0: waiting [0-9]+ s for " + std::regex_replace(who, std::regex("\\."), "\\.") + " to ")))
      << log;
  EXPECT_GE(progress_lines(), lines_before + 5) << log;  // a line a second went on
  proxy.SetBlackhole(false);
  const int64_t before_heal = stored();
  EXPECT_TRUE(WaitUntil([&] { return stored() > before_heal; }, seconds(60))) << ReadFile(log_path);

  // A frozen replay with the default --max-unacknowledged-bytes: the actor's
  // write is held by flow control; its progress line and its wait go on.
  replay.Signal(SIGSTOP);
  const int64_t lines_frozen = progress_lines();
  EXPECT_TRUE(WaitUntil([&] { return progress_lines() >= lines_frozen + 8; }, seconds(30))) << ReadFile(log_path);
  log = ReadFile(log_path);
  const size_t frozen_at = log.find(who + " reachable again");
  EXPECT_NE(log.find("actor 0: waiting", frozen_at), std::string::npos) << log;
  replay.Signal(SIGCONT);
  const int64_t before_thaw = stored();
  EXPECT_TRUE(WaitUntil([&] { return stored() > before_thaw; }, seconds(60))) << ReadFile(log_path);
  for (ChildProcess* p : {&actor, &learner, &replay}) {
    p->Signal(SIGTERM);
    EXPECT_EQ(p->Wait(seconds(30)), 0) << p->pid();
  }
}

// The replay's checkpoints fail (a directory where the temporary goes: what a
// full disk does to the write, without needing one): the warning says how much
// room a checkpoint needs and what waits; acknowledgements stop, since they
// promise a checkpoint holds the rows. Once the obstacle goes, the next
// checkpoint is written and acknowledgements resume; a final checkpoint that
// fails says how many transitions it leaves unacknowledged.
TEST(Reliability, AReplayWhoseCheckpointsFailRecoversWhenOneCanBeWrittenAgain) {
  const std::string dir = testing::Dir("reliability_full_disk");
  ChildProcess replay(DESAC_BINARY,
                      {"replay", "--listen", "127.0.0.1:0", "--samples-per-insert", "0", "--min-size", "256",
                       "--checkpoint-dir", dir + "/ck", "--checkpoint-every-s", "0.2"},
                      dir + "/replay.log");
  const std::string replay_address = testing::ListeningAddress(dir + "/replay.log");
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config",
                        testing::TinyConfig(dir), "--out", dir + "/run"},
                       dir + "/learner.log");
  const std::string learner_address = testing::ListeningAddress(dir + "/learner.log");
  ChildProcess actor(DESAC_BINARY,
                     {"actor", "--replay", replay_address, "--learner", learner_address, "--envs", "8",
                      "--log-every-ms", "300", "--env-step-cost-us", "200", "--env-step-cost-mode", "sleep"},
                     dir + "/actor.log");
  const auto stored = [&] { return NewestStoredCount(dir + "/actor.log"); };
  ASSERT_TRUE(WaitUntil([&] { return stored() > 0; }, seconds(60))) << ReadFile(dir + "/actor.log");

  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(replay_address, grpc::InsecureChannelCredentials()));
  const std::string blocker = dir + "/ck/replay.snapshot.tmp";
  std::filesystem::create_directories(blocker + "/x");
  EXPECT_TRUE(WaitUntil(
      [&] {
        return ReadFile(dir + "/replay.log").find("needs room for this one") != std::string::npos &&
               Info(*stub).checkpoint_age_seconds() > 1.0;
      },
      seconds(30)))
      << ReadFile(dir + "/replay.log");
  const int64_t stored_while_blocked = stored();
  std::filesystem::remove_all(blocker);
  EXPECT_TRUE(WaitUntil([&] { return Info(*stub).checkpoint_age_seconds() < 0.5; }, seconds(30)));
  EXPECT_TRUE(WaitUntil([&] { return stored() > stored_while_blocked; }, seconds(30))) << ReadFile(dir + "/actor.log");

  const int64_t failures = Occurrences(ReadFile(dir + "/replay.log"), "checkpoint not written");
  std::filesystem::create_directories(blocker + "/x");
  // A periodic checkpoint fails again and rows come in after it, so the final one has some to leave unacknowledged.
  ASSERT_TRUE(WaitUntil([&] { return Occurrences(ReadFile(dir + "/replay.log"), "checkpoint not written") > failures; },
                        seconds(30)));
  const int64_t inserted_after_failure = Info(*stub).inserted();
  ASSERT_TRUE(WaitUntil([&] { return Info(*stub).inserted() > inserted_after_failure; }, seconds(30)));
  replay.Signal(SIGTERM);
  EXPECT_EQ(replay.Wait(seconds(30)), 0) << ReadFile(dir + "/replay.log");
  const std::string log = ReadFile(dir + "/replay.log");
  EXPECT_TRUE(std::regex_search(log, std::regex("final checkpoint not written: .*; the [1-9][0-9]* transitions "
                                                "inserted since the previous one are not acknowledged")))
      << log;
  for (ChildProcess* p : {&actor, &learner}) {
    p->Signal(SIGTERM);
    EXPECT_EQ(p->Wait(seconds(30)), 0) << p->pid();
  }
}

// An actor started before its servers, once it has retried for 5 s (its
// backoff at its largest): from the moment both servers listen to its first
// chunk stored takes about a second (1.4-1.6 s measured; 5.6-6.6 s while gRPC's
// backup poller drove the connection attempts, every 5 s). The bound leaves
// room for a loaded machine and stays below what the old channels needed.
TEST(Reliability, AnActorStartedBeforeItsServersStoresItsFirstChunkSoonAfterTheyListen) {
  const std::string dir = testing::Dir("reliability_early_actor");
  const std::string replay_address = fmt::format("127.0.0.1:{}", testing::FreePort());
  const std::string learner_address = fmt::format("127.0.0.1:{}", testing::FreePort());
  ChildProcess actor(DESAC_BINARY, {"actor", "--replay", replay_address, "--learner", learner_address, "--envs", "4"},
                     dir + "/actor.log");
  ASSERT_TRUE(
      WaitUntil([&] { return ReadFile(dir + "/actor.log").find("unavailable") != std::string::npos; }, seconds(30)))
      << ReadFile(dir + "/actor.log");
  std::this_thread::sleep_for(seconds(5));  // the outage itself, not a wait for something
  ChildProcess replay(DESAC_BINARY, {"replay", "--listen", replay_address}, dir + "/replay.log");
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", learner_address, "--replay", replay_address, "--config",
                        testing::TinyConfig(dir), "--out", dir + "/run"},
                       dir + "/learner.log");
  testing::ListeningAddress(dir + "/replay.log");
  testing::ListeningAddress(dir + "/learner.log");
  const auto listening = std::chrono::steady_clock::now();
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(replay_address, grpc::InsecureChannelCredentials()));
  ASSERT_TRUE(WaitUntil([&] { return Info(*stub).inserted() > 0; }, seconds(60))) << ReadFile(dir + "/actor.log");
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - listening).count();
  RecordProperty("seconds_to_first_chunk", std::to_string(waited));
  EXPECT_LT(waited, 3.5) << ReadFile(dir + "/actor.log");
  for (ChildProcess* p : {&actor, &learner, &replay}) {
    p->Signal(SIGTERM);
    EXPECT_EQ(p->Wait(seconds(30)), 0) << p->pid();
  }
}

// An actor that goes silent (SIGSTOP: its connection stays open, nothing
// answers) is dropped by the learner's keepalive, so actors_connected does not
// go stale; resumed, the actor reconnects.
TEST(Reliability, AFrozenActorIsDroppedByTheKeepaliveAndComesBack) {
  const std::string dir = testing::Dir("reliability_keepalive");
  ChildProcess replay(DESAC_BINARY, {"replay", "--listen", "127.0.0.1:0", "--samples-per-insert", "0"},
                      dir + "/replay.log");
  const std::string replay_address = testing::ListeningAddress(dir + "/replay.log");
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config",
                        testing::TinyConfig(dir), "--out", dir + "/run", "--keepalive-ms", "500"},
                       dir + "/learner.log");
  const std::string learner_address = testing::ListeningAddress(dir + "/learner.log");
  ChildProcess actor(DESAC_BINARY,
                     {"actor", "--replay", replay_address, "--learner", learner_address, "--envs", "4",
                      "--env-step-cost-us", "500", "--env-step-cost-mode", "sleep"},
                     dir + "/actor.log");
  const auto connected = [&](int n) {
    const nlohmann::json s = testing::Status(learner_address);
    return s.is_object() && s["actors_connected"] == n;
  };
  ASSERT_TRUE(WaitUntil([&] { return connected(1); }, seconds(60))) << ReadFile(dir + "/learner.log");
  actor.Signal(SIGSTOP);
  EXPECT_TRUE(WaitUntil([&] { return connected(0); }, seconds(30))) << ReadFile(dir + "/learner.log");
  actor.Signal(SIGCONT);
  EXPECT_TRUE(WaitUntil([&] { return connected(1); }, seconds(30))) << ReadFile(dir + "/actor.log");
  for (ChildProcess* p : {&actor, &learner, &replay}) {
    p->Signal(SIGTERM);
    EXPECT_EQ(p->Wait(seconds(30)), 0);
  }
}

// A number from /proc/PID/status ("Threads", "VmRSS" in kB), -1 if absent.
int64_t ProcStatus(pid_t pid, const std::string& field) {
  return Captured(ReadFile(fmt::format("/proc/{}/status", pid)), field + ":\\s+([0-9]+)");
}

// A chunk of n zero transitions of the radar's sizes.
v1::TransitionChunk ZeroChunk(int n) {
  v1::TransitionChunk c;
  c.set_observation_size(5);
  c.set_action_size(1);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 5; ++k) {
      c.add_observations(0.0f);
      c.add_next_observations(0.0f);
    }
    c.add_actions(0.0f);
    c.add_rewards(0.0f);
    c.add_terminated(false);
    c.add_versions(0);
  }
  return c;
}

// More held-open calls than the caps allow, as the security review tried:
// inserts the rate limiter holds back (nothing samples) and sample streams
// that never get a batch. The replay holds what fits --max-in-flight-bytes
// and --max-calls and refuses the rest; its threads and memory stay within
// the stated bounds (threads +16, RSS + 3 x the in-flight cap + 64 MB), and
// everything it held goes when the callers do.
TEST(Reliability, CallsBeyondTheCapsAreRefusedAndThreadsAndMemoryStayBounded) {
  const std::string dir = testing::Dir("reliability_caps");
  const std::string address = fmt::format("127.0.0.1:{}", testing::FreePort());
  constexpr int64_t kInFlight = 32 << 20;
  constexpr int kMaxCalls = 48;
  ChildProcess replay(DESAC_BINARY,
                      // The limiter's band is [-3, 5] sampled-minus-inserted: a chunk waits after 5 rows,
                      // a batch of 1,000 never comes.
                      {"replay", "--listen", address, "--capacity", "100000", "--samples-per-insert", "1", "--min-size",
                       "1", "--error-buffer", "4", "--max-calls", std::to_string(kMaxCalls), "--max-in-flight-bytes",
                       std::to_string(kInFlight), "--max-message-bytes", std::to_string(4 << 20)},
                      dir + "/replay.log");
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  ASSERT_TRUE(WaitUntil([&] { return Info(*stub).size() >= 0; }, seconds(30))) << ReadFile(dir + "/replay.log");
  const int64_t threads_before = ProcStatus(replay.pid(), "Threads");
  const int64_t rss_before_kb = ProcStatus(replay.pid(), "VmRSS");
  ASSERT_GT(threads_before, 0);

  const v1::TransitionChunk chunk = ZeroChunk(40'000);
  const int64_t bytes = static_cast<int64_t>(chunk.ByteSizeLong());
  const int64_t fit = kInFlight / bytes;  // chunks the cap admits
  ASSERT_GE(fit, 4);
  ASSERT_LT(fit, kMaxCalls);
  // Each call on a thread of its own; all cancelled and joined on the way out.
  struct Callers {
    std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
    std::vector<std::thread> threads;
    std::atomic<int> inserts_ended{0};
    void CancelAndJoin() {
      for (auto& c : contexts) c->TryCancel();
      for (std::thread& t : threads) t.join();
      threads.clear();
    }
    ~Callers() { CancelAndJoin(); }
  } callers;
  const auto open = [&](bool insert) {
    callers.contexts.push_back(std::make_unique<grpc::ClientContext>());
    grpc::ClientContext* context = callers.contexts.back().get();
    context->set_deadline(std::chrono::system_clock::now() + seconds(120));
    callers.threads.emplace_back([&stub, &chunk, &callers, context, insert] {
      if (insert) {
        auto stream = stub->Insert(context);
        stream->Write(chunk);
        (void)stream->Finish();
        ++callers.inserts_ended;
      } else {
        v1::SampleRequest request;
        request.set_batch_size(1000);
        auto stream = stub->SampleStream(context, request);
        v1::TransitionChunk batch;
        while (stream->Read(&batch)) {
        }
        (void)stream->Finish();
      }
    });
  };
  for (int i = 0; i < 2 * fit; ++i) open(/*insert=*/true);
  v1::ReplayInfo info;
  ASSERT_TRUE(WaitUntil(
      [&] {
        info = Info(*stub);
        return info.blocked_inserts() == fit;
      },
      seconds(60)))
      << info.ShortDebugString();
  // The refused inserts give their call slots back as they end.
  ASSERT_TRUE(WaitUntil([&] { return callers.inserts_ended == fit; }, seconds(60))) << callers.inserts_ended;
  for (int i = 0; i < kMaxCalls; ++i) open(/*insert=*/false);
  ASSERT_TRUE(WaitUntil(
      [&] {
        info = Info(*stub);
        return info.blocked_inserts() + info.blocked_samples() == kMaxCalls;
      },
      seconds(60)))
      << info.ShortDebugString();
  // Beyond the caps nothing more is held, however long the callers wait.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  info = Info(*stub);
  EXPECT_EQ(info.blocked_inserts(), fit);
  EXPECT_EQ(info.blocked_samples(), kMaxCalls - fit);
  const int64_t threads = ProcStatus(replay.pid(), "Threads");
  const int64_t rss_growth_mb = (ProcStatus(replay.pid(), "VmRSS") - rss_before_kb) / 1024;
  EXPECT_LT(threads - threads_before, 16) << threads_before << " threads before, " << threads << " held";
  EXPECT_LT(rss_growth_mb, 3 * (kInFlight >> 20) + 64) << fit << " chunks of " << bytes << " bytes held";
  std::cout << fmt::format("held {} chunks of {} bytes and {} sample streams: threads {} -> {}, RSS +{} MB\n", fit,
                           bytes, kMaxCalls - fit, threads_before, threads, rss_growth_mb);

  callers.CancelAndJoin();
  ASSERT_TRUE(WaitUntil(
      [&] {
        info = Info(*stub);
        return info.blocked_inserts() == 0 && info.blocked_samples() == 0;
      },
      seconds(30)));
  replay.Signal(SIGTERM);
  EXPECT_EQ(replay.Wait(seconds(30)), 0) << ReadFile(dir + "/replay.log");
}

}  // namespace
}  // namespace desac
