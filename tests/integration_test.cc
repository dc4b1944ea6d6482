// The distributed service as users run it: real `desac replay`, `desac
// learner` and `desac actor` processes on 127.0.0.1, with deadlines, and every
// child reaped (ChildProcess kills what a failed test leaves).
#include <grpcpp/grpcpp.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <regex>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "desac.grpc.pb.h"
#include "fmt/format.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "rpc/convert.h"
#include "rpc/metrics.h"
#include "tests/support/child_process.h"
#include "tests/support/insert_all.h"
#include "tests/support/random_transitions.h"
#include "tests/support/scrape.h"
#include "tests/support/services.h"

namespace desac {
namespace {

using std::chrono::seconds;
using testing::ChildProcess;
using testing::Dir;
using testing::FreePort;
using testing::ListeningAddress;
using testing::LoggedVersion;
using testing::MetricsPort;
using testing::ReadFile;
using testing::Status;
using testing::StatusOutput;
using testing::TinyConfig;
using testing::Value;
using testing::WaitUntil;

// What a shell command prints on stdout, and its exit code.
std::pair<int, std::string> Shell(const std::string& command) {
  FILE* pipe = popen(command.c_str(), "r");
  std::string out;
  char buffer[4096];
  for (size_t n; (n = fread(buffer, 1, sizeof(buffer), pipe)) > 0;) out.append(buffer, n);
  const int status = pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, out};
}

TEST(Distributed, ReplayLearnerAndTwoActorsTrainSurviveAKilledActorAndStopCleanly) {
  const std::string dir = Dir("service");
  const std::string replay = fmt::format("127.0.0.1:{}", FreePort());
  const std::string learner_address = fmt::format("127.0.0.1:{}", FreePort());
  const auto actor = [&](int id) {
    return std::make_unique<ChildProcess>(
        DESAC_BINARY,
        std::vector<std::string>{"actor", "--replay", replay, "--learner", learner_address, "--id", std::to_string(id),
                                 "--envs", "8", "--log-every-ms", "300"},
        fmt::format("{}/actor{}.log", dir, id));
  };
  // Actor 0 starts before the servers exist: it waits and reconnects.
  std::unique_ptr<ChildProcess> actor0 = actor(0);
  ASSERT_TRUE(
      WaitUntil([&] { return ReadFile(dir + "/actor0.log").find("unavailable") != std::string::npos; }, seconds(30)))
      << ReadFile(dir + "/actor0.log");
  ChildProcess replay_process(
      DESAC_BINARY,
      {"replay", "--listen", replay, "--min-size", "256", "--samples-per-insert", "32", "--error-buffer", "2048"},
      dir + "/replay.log");
  ChildProcess learner(
      DESAC_BINARY,
      {"learner", "--listen", learner_address, "--replay", replay, "--config", TinyConfig(dir), "--out", dir + "/run"},
      dir + "/learner.log");
  std::unique_ptr<ChildProcess> actor1 = actor(1);

  nlohmann::json s;
  ASSERT_TRUE(WaitUntil(
      [&] {
        s = Status(learner_address);
        // Episode reports trail the data by up to a report interval (more on a
        // loaded machine), so env_steps is waited for too.
        return s.is_object() && s["updates"] > 150 && s["actors_connected"] == 2 && s["env_steps"] > 256 &&
               LoggedVersion(dir + "/actor0.log") > 1 && LoggedVersion(dir + "/actor1.log") > 1;
      },
      seconds(120)))
      << s.dump() << "\n"
      << ReadFile(dir + "/learner.log") << ReadFile(dir + "/actor1.log");
  EXPECT_EQ(s["algo"], "desac");
  EXPECT_GT(s["env_steps"].get<int64_t>(), 256);
  EXPECT_GT(s["policy_version"].get<int64_t>(), 1);
  EXPECT_GT(s["replay_size"].get<int64_t>(), 256);
  EXPECT_EQ(s["curriculum_stage"], 2);
  EXPECT_EQ(s["detection_scale"], 9.0);
  {  // the text form has a "  name  value" line for every JSON key, of the learner and of the
     // replay
    const std::string both = fmt::format("--learner {} --replay {}", learner_address, replay);
    const nlohmann::json j = nlohmann::json::parse(StatusOutput(both + " --json"), nullptr, false);
    const std::string text = StatusOutput(both);
    ASSERT_TRUE(j.is_object() && j["learner"].size() == s.size() && j["replay"].size() > 10) << j.dump();
    for (const char* part : {"learner", "replay"}) {
      for (const auto& [key, value] : j[part].items()) {
        EXPECT_TRUE(std::regex_search(text, std::regex("\n  " + key + " +\\S+\n"))) << key << "\n" << text;
      }
    }
    EXPECT_TRUE(std::regex_search(text, std::regex("\n  algo +desac\n"))) << text;
    EXPECT_TRUE(std::regex_search(text, std::regex("\n  detection_scale +9\n"))) << text;
  }
  EXPECT_NE(ReadFile(dir + "/actor0.log").find("reachable again"), std::string::npos);
  for (int id : {0, 1}) {  // the actors go through the curriculum with the weights (at their next step)
    const std::string path = fmt::format("{}/actor{}.log", dir, id);
    EXPECT_TRUE(WaitUntil(
        [&] { return ReadFile(path).find("environment detection_scale=9 (curriculum stage 2)") != std::string::npos; },
        seconds(60)))
        << ReadFile(path);
  }

  actor1->Signal(SIGKILL);
  EXPECT_EQ(actor1->Wait(seconds(10)), 128 + SIGKILL);
  const int64_t steps_after_kill = s["updates"].get<int64_t>();
  ASSERT_TRUE(WaitUntil(
      [&] {
        s = Status(learner_address);
        return s.is_object() && s["actors_connected"] == 1 && s["updates"] > steps_after_kill + 100;
      },
      seconds(60)))
      << s.dump();

  for (ChildProcess* p : {actor0.get(), &learner, &replay_process}) p->Signal(SIGTERM);
  EXPECT_EQ(actor0->Wait(seconds(30)), 0) << ReadFile(dir + "/actor0.log");
  EXPECT_EQ(learner.Wait(seconds(30)), 0) << ReadFile(dir + "/learner.log");
  EXPECT_EQ(replay_process.Wait(seconds(30)), 0) << ReadFile(dir + "/replay.log");
  EXPECT_TRUE(std::filesystem::exists(dir + "/run/checkpoint.pt"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/run/metrics.jsonl"));
}

// What an operator's Prometheus sees: every process's /metrics, the status
// fields under their metric names, moving while training runs.
// A second experiment on a running replay and its actors: learner A trains
// and is stopped, learner B starts fresh at the same address; the replay's
// transitions carry A's versions (thousands), B's go on above them, B trains
// refusing none, and the actors, which ignore versions older than theirs,
// act with B's policy. Before, B refused 100 batches in a row and died.
TEST(Distributed, ASecondLearnerOnAReplayOfAnEarlierRunTrainsAndItsActorsFollowIt) {
  const std::string dir = Dir("shared_replay");
  ChildProcess replay_process(DESAC_BINARY,
                              {"replay", "--listen", "127.0.0.1:0", "--min-size", "256", "--samples-per-insert", "32",
                               "--error-buffer", "2048"},
                              dir + "/replay.log");
  const std::string replay = ListeningAddress(dir + "/replay.log");
  const std::string learner_address = fmt::format("127.0.0.1:{}", FreePort());
  const auto learner = [&](const std::string& name) {
    std::filesystem::create_directories(dir + "/" + name);
    return std::make_unique<ChildProcess>(
        DESAC_BINARY,
        std::vector<std::string>{"learner", "--listen", learner_address, "--replay", replay, "--config",
                                 TinyConfig(dir + "/" + name), "--out", dir + "/" + name + "/run"},
        dir + "/" + name + ".log");
  };
  const auto trained = [&](int64_t updates, int64_t above_version) {
    nlohmann::json s;
    const bool reached = WaitUntil(
        [&] {
          s = Status(learner_address);
          return s.is_object() && s["updates"] >= updates && s["policy_version"] > above_version &&
                 LoggedVersion(dir + "/actor.log") > above_version;
        },
        seconds(120));
    EXPECT_TRUE(reached) << s.dump() << ReadFile(dir + "/actor.log");
    return reached;
  };
  std::unique_ptr<ChildProcess> a = learner("a");
  ChildProcess actor(
      DESAC_BINARY, {"actor", "--replay", replay, "--learner", learner_address, "--envs", "8", "--log-every-ms", "300"},
      dir + "/actor.log");
  ASSERT_TRUE(trained(100, 0));
  // Until A's batches come mostly from its own policies, not from the
  // warm-up's version 0: a mean version above 2,000 (updates - policy_lag).
  nlohmann::json s;
  ASSERT_TRUE(WaitUntil(
      [&] {
        s = Status(learner_address);
        return s.is_object() && s["updates"].get<double>() - s["policy_lag"].get<double>() > 2000;
      },
      seconds(180)))
      << s.dump();
  a->Signal(SIGTERM);
  ASSERT_EQ(a->Wait(seconds(60)), 0) << ReadFile(dir + "/a.log");
  const int64_t a_version = std::stoll(ReadFile(dir + "/a/run/published_version"));
  ASSERT_GE(a_version, 100);

  std::unique_ptr<ChildProcess> b = learner("b");
  ASSERT_TRUE(trained(100, a_version)) << ReadFile(dir + "/b.log");
  const std::string b_log = ReadFile(dir + "/b.log");
  EXPECT_NE(b_log.find("newer than this learner's 0"), std::string::npos) << b_log;
  EXPECT_EQ(b_log.find("refused"), std::string::npos) << b_log;
  EXPECT_EQ(Status(learner_address)["refused_batches"], 0);
  for (ChildProcess* p : {b.get(), &actor, &replay_process}) {
    p->Signal(SIGTERM);
    EXPECT_EQ(p->Wait(seconds(60)), 0);
  }
}

TEST(Distributed, EveryProcessServesPrometheusMetricsThatMove) {
  const std::string dir = Dir("metrics");
  const std::vector<std::string> metrics = {"--metrics-listen", "127.0.0.1:0"};
  const auto with_metrics = [&](std::vector<std::string> args) {
    args.insert(args.end(), metrics.begin(), metrics.end());
    return args;
  };
  ChildProcess replay(DESAC_BINARY,
                      with_metrics({"replay", "--listen", "127.0.0.1:0", "--min-size", "256", "--samples-per-insert",
                                    "32", "--error-buffer", "2048", "--capacity", "50000"}),
                      dir + "/replay.log");
  const std::string replay_address = ListeningAddress(dir + "/replay.log");
  ChildProcess learner(DESAC_BINARY,
                       with_metrics({"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config",
                                     TinyConfig(dir), "--out", dir + "/run", "--stopped-exit-code", "75"}),
                       dir + "/learner.log");
  const std::string learner_address = ListeningAddress(dir + "/learner.log");
  ChildProcess actor(DESAC_BINARY,
                     with_metrics({"actor", "--replay", replay_address, "--learner", learner_address, "--envs", "8"}),
                     dir + "/actor.log");
  const int ports[] = {MetricsPort(dir + "/replay.log"), MetricsPort(dir + "/learner.log"),
                       MetricsPort(dir + "/actor.log")};
  ASSERT_TRUE(WaitUntil(
      [&] {
        const testing::Series s = testing::Scrape(ports[1]);
        return s.count("desac_learner_updates_total") > 0 && s.at("desac_learner_updates_total") >= 60;
      },
      seconds(120)))
      << ReadFile(dir + "/learner.log");
  testing::Series first[3], second[3];
  for (int i = 0; i < 3; ++i) first[i] = testing::Scrape(ports[i]);
  const std::vector<std::pair<int, const char*>> counters = {{0, "desac_replay_inserted_transitions_total"},
                                                             {0, "desac_replay_sampled_transitions_total"},
                                                             {1, "desac_learner_updates_total"},
                                                             {1, "desac_learner_env_steps_total"},
                                                             {1, "desac_learner_episodes_total"},
                                                             {2, "desac_actor_env_steps_total"},
                                                             {2, "desac_actor_transitions_sent_total"},
                                                             {2, "desac_actor_episodes_total"}};
  const auto moved = [&](int i, const char* name) {
    return second[i].count(name) > 0 && first[i].count(name) > 0 && second[i].at(name) > first[i].at(name);
  };
  EXPECT_TRUE(WaitUntil(
      [&] {
        for (int i = 0; i < 3; ++i) second[i] = testing::Scrape(ports[i]);
        return std::all_of(counters.begin(), counters.end(), [&](const auto& c) { return moved(c.first, c.second); });
      },
      seconds(120)));
  for (const auto& [i, name] : counters) EXPECT_TRUE(moved(i, name)) << name;
  EXPECT_EQ(Value(second[0], "desac_replay_capacity"), 50000);
  EXPECT_EQ(Value(second[0], "desac_replay_samples_per_insert"), 32);
  EXPECT_EQ(Value(second[1], "desac_learner_info", {{"algo", "desac"}}), 1);
  EXPECT_EQ(Value(second[1], "desac_learner_planned_updates"), 1e8);
  EXPECT_EQ(Value(second[1], "desac_learner_actors_connected"), 1);
  EXPECT_EQ(Value(second[1], "desac_learner_replay_capacity_transitions"), 50000);
  job::TrainStatus fields;
  job::ForEachStatusField(fields, [&](const char* field, const auto& value) {
    if constexpr (!std::is_same_v<std::decay_t<decltype(value)>, std::string>) {
      EXPECT_EQ(second[1].count(rpc::LearnerMetricName(field).name), 1u) << field;
    }
  });
  // The actor's episode reports, timed by the learner.
  EXPECT_GT(
      Value(second[1], "desac_grpc_server_handled_total",
            {{"grpc_service", "desac.v1.LearnerService"}, {"grpc_method", "ReportEpisodes"}, {"grpc_code", "OK"}}),
      0);
  EXPECT_EQ(Value(second[0], "desac_replay_refused_chunks_total", {{"reason", "invalid"}}), 0);
  // `desac status --replay` alone asks the replay only: its Info, the scrape's fields.
  const nlohmann::json info =
      nlohmann::json::parse(StatusOutput(fmt::format("--replay {} --json", replay_address)), nullptr, false);
  ASSERT_TRUE(info.is_object()) << info.dump();
  EXPECT_EQ(info.size(), 15u) << info.dump();
  EXPECT_EQ(info["capacity"], 50000);
  EXPECT_EQ(info["samples_per_insert"], 32.0);
  EXPECT_GE(info["inserted"].get<double>(), Value(second[0], "desac_replay_inserted_transitions_total"));

  for (ChildProcess* p : {&actor, &learner, &replay}) p->Signal(SIGTERM);
  EXPECT_EQ(actor.Wait(seconds(30)), 0) << ReadFile(dir + "/actor.log");
  // Stopped before its budget was spent: the code a Kubernetes Job restarts on.
  EXPECT_EQ(learner.Wait(seconds(30)), 75) << ReadFile(dir + "/learner.log");
  EXPECT_EQ(replay.Wait(seconds(30)), 0) << ReadFile(dir + "/replay.log");
}

// A replay, a learner with a budget of 200 updates and one actor (8 envs) run
// by `actor_binary` with `actor_args` first; `while_running` sees the actor
// once its log says it started. The rate limiter holds the actor back once the
// learner stops sampling; it must still notice that training is over, and
// every process must end cleanly.
void RunOneActorToTheLearnersEnd(const std::string& dir, const std::string& actor_binary,
                                 std::vector<std::string> actor_args,
                                 const std::function<void(const ChildProcess&)>& while_running) {
  ChildProcess replay(DESAC_BINARY,
                      {"replay", "--listen", "127.0.0.1:0", "--min-size", "256", "--samples-per-insert", "32",
                       "--error-buffer", "2048"},
                      dir + "/replay.log");
  const std::string replay_address = ListeningAddress(dir + "/replay.log");
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config", TinyConfig(dir),
                        "--updates", "200", "--eval-episodes", "20", "--out", dir + "/run"},
                       dir + "/learner.log");
  const std::string learner_address = ListeningAddress(dir + "/learner.log");
  for (const char* a : {"--replay", replay_address.c_str(), "--learner", learner_address.c_str(), "--envs", "8"}) {
    actor_args.push_back(a);
  }
  ChildProcess actor(actor_binary, actor_args, dir + "/actor.log");
  const auto deadline = std::chrono::steady_clock::now() + seconds(60);
  while (ReadFile(dir + "/actor.log").find("desac actor 0: 8 envs") == std::string::npos &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  while_running(actor);
  EXPECT_EQ(actor.Wait(seconds(120)), 0) << ReadFile(dir + "/actor.log");
  EXPECT_NE(ReadFile(dir + "/actor.log").find("the learner is done"), std::string::npos);
  EXPECT_EQ(learner.Wait(seconds(60)), 0) << ReadFile(dir + "/learner.log");
  EXPECT_TRUE(std::filesystem::exists(dir + "/run/eval.json"));
  replay.Signal(SIGTERM);
  EXPECT_EQ(replay.Wait(seconds(30)), 0);
}

TEST(Distributed, ActorsStopWhenTheLearnerHasSpentItsBudget) {
  RunOneActorToTheLearnersEnd(Dir("budget"), DESAC_BINARY, {"actor"}, [](const ChildProcess&) {});
}

// Pendulum-v1 through the service: replay, learner and actor all take
// --env pendulum; an actor of the radar that joins the training run is
// refused in one line.
TEST(Distributed, APendulumRunGoesThroughTheServiceAndARadarActorIsRefused) {
  const std::string dir = Dir("pendulum_service");
  ChildProcess replay(DESAC_BINARY, {"replay", "--listen", "127.0.0.1:0", "--env", "pendulum"}, dir + "/replay.log");
  const std::string replay_address = ListeningAddress(dir + "/replay.log");
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--env", "pendulum",
                        "--config", TinyConfig(dir, 3000, "none"), "--eval-episodes", "20", "--out", dir + "/run"},
                       dir + "/learner.log");
  const std::string learner_address = ListeningAddress(dir + "/learner.log");
  const auto actor = [&](const std::string& env, const std::string& id) {
    return ChildProcess(
        DESAC_BINARY,
        {"actor", "--replay", replay_address, "--learner", learner_address, "--envs", "8", "--env", env, "--id", id},
        dir + "/" + env + "_actor.log");
  };
  ChildProcess pendulum = actor("pendulum", "0");
  nlohmann::json s;
  ASSERT_TRUE(WaitUntil(
      [&] {
        s = Status(learner_address);
        return s.is_object() && s["updates"] > 0;
      },
      seconds(120)))
      << s.dump() << ReadFile(dir + "/learner.log");
  ChildProcess radar = actor("radar", "1");
  EXPECT_EQ(radar.Wait(seconds(60)), 1) << ReadFile(dir + "/radar_actor.log");
  const std::string refused = ReadFile(dir + "/radar_actor.log");
  EXPECT_NE(refused.find("error: environment shapes differ: 'radar' has observations of 5"), std::string::npos)
      << refused;
  EXPECT_EQ(pendulum.Wait(seconds(120)), 0) << ReadFile(dir + "/pendulum_actor.log");
  EXPECT_EQ(learner.Wait(seconds(60)), 0) << ReadFile(dir + "/learner.log");
  const nlohmann::json report = nlohmann::json::parse(ReadFile(dir + "/run/eval.json"));
  EXPECT_EQ(report["env"], "pendulum");
  EXPECT_EQ(report["length_mean"], 200.0);
  // The learner's evaluation is desac eval's of the run's checkpoint on its seed.
  ChildProcess eval("/bin/sh",
                    {"-c", std::string(DESAC_BINARY) + " eval --json --episodes 20 --checkpoint " + dir +
                               "/run/checkpoint.pt --seed " + report["seed"].dump() + " > " + dir + "/eval_again.json"},
                    dir + "/eval_again.log");
  ASSERT_EQ(eval.Wait(seconds(60)), 0) << ReadFile(dir + "/eval_again.log");
  const nlohmann::json again = nlohmann::json::parse(ReadFile(dir + "/eval_again.json"));
  for (const char* field : {"episodes", "return_mean", "return_min", "return_max", "return_variance"}) {
    EXPECT_EQ(again[field], report[field]) << field;
  }
  replay.Signal(SIGTERM);
  EXPECT_EQ(replay.Wait(seconds(30)), 0);
}

// desac-actor is `desac actor` without LibTorch: the same flags (no
// subcommand), the same service, and no LibTorch library in its memory map.
TEST(Distributed, TheTorchFreeActorBinaryServesTheLearnerAndLoadsNoLibTorch) {
  const std::string dir = Dir("torch_free_actor");
  RunOneActorToTheLearnersEnd(dir, DESAC_ACTOR_BINARY, {}, [&](const ChildProcess& actor) {
    const std::string maps = ReadFile(fmt::format("/proc/{}/maps", actor.pid()));
    EXPECT_NE(maps.find("libgrpc"), std::string::npos) << "the map was not read: " << ReadFile(dir + "/actor.log");
    EXPECT_EQ(maps.find("libtorch"), std::string::npos);
    EXPECT_EQ(maps.find("libc10"), std::string::npos);
  });
}

// The replay and the status command without LibTorch: desac-replay serves a
// learner and an actor as `desac replay` does, maps no LibTorch library, and
// desac-status reads both servers; neither binary needs LibTorch to load.
TEST(Distributed, TheTorchFreeReplayAndStatusBinariesServeAndLoadNoLibTorch) {
  const std::string dir = Dir("torch_free_replay");
  for (const char* binary : {DESAC_REPLAY_BINARY, DESAC_STATUS_BINARY}) {
    const auto [rc, loaded] = Shell(fmt::format("LD_TRACE_LOADED_OBJECTS=1 {}", binary));
    EXPECT_EQ(rc, 0) << loaded;
    EXPECT_NE(loaded.find("libgrpc"), std::string::npos) << loaded;
    EXPECT_EQ(loaded.find("libtorch"), std::string::npos) << binary;
    EXPECT_EQ(loaded.find("libc10"), std::string::npos) << binary;
  }
  ChildProcess replay(DESAC_REPLAY_BINARY,
                      {"--listen", "127.0.0.1:0", "--min-size", "256", "--samples-per-insert", "32"},
                      dir + "/replay.log");
  const std::string replay_address = ListeningAddress(dir + "/replay.log");
  const std::string maps = ReadFile(fmt::format("/proc/{}/maps", replay.pid()));
  EXPECT_NE(maps.find("libgrpc"), std::string::npos) << "the map was not read";
  EXPECT_EQ(maps.find("libtorch"), std::string::npos);
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config", TinyConfig(dir),
                        "--out", dir + "/run"},
                       dir + "/learner.log");
  const std::string learner_address = ListeningAddress(dir + "/learner.log");
  ChildProcess actor(DESAC_ACTOR_BINARY, {"--replay", replay_address, "--learner", learner_address, "--envs", "8"},
                     dir + "/actor.log");
  nlohmann::json s;
  ASSERT_TRUE(WaitUntil(
      [&] {
        const auto [rc, out] = Shell(
            fmt::format("{} --learner {} --replay {} --json", DESAC_STATUS_BINARY, learner_address, replay_address));
        s = nlohmann::json::parse(out, nullptr, false);
        return rc == 0 && s.is_object() && s["learner"]["updates"] > 50 && s["replay"]["inserted"] > 256;
      },
      seconds(120)))
      << s.dump() << ReadFile(dir + "/learner.log");
  EXPECT_EQ(s["learner"]["algo"], "desac");
  for (ChildProcess* p : {&actor, &learner, &replay}) {
    p->Signal(SIGTERM);
    EXPECT_EQ(p->Wait(seconds(30)), 0) << p->pid();
  }
}

// A refusal that no retry can change ends the actor at once, saying what to
// change; only a server that is away or slow is retried.
// A replay server and a tiny learner (TinyConfig) on free loopback ports,
// logging to DIR/replay.log and DIR/learner.log; Stop ends both with SIGTERM
// and expects them to exit 0.
struct ReplayAndLearner {
  ReplayAndLearner(const std::string& dir, const std::vector<std::string>& replay_flags = {})
      : dir(dir),
        replay(DESAC_BINARY, Concat({"replay", "--listen", "127.0.0.1:0"}, replay_flags), dir + "/replay.log"),
        replay_address(ListeningAddress(dir + "/replay.log")),
        learner(DESAC_BINARY,
                {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config", TinyConfig(dir), "--out",
                 dir + "/run"},
                dir + "/learner.log"),
        learner_address(ListeningAddress(dir + "/learner.log")) {}

  static std::vector<std::string> Concat(std::vector<std::string> a, const std::vector<std::string>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  }
  void Stop() {
    for (ChildProcess* p : {&learner, &replay}) p->Signal(SIGTERM);
    EXPECT_EQ(learner.Wait(seconds(30)), 0) << ReadFile(dir + "/learner.log");
    EXPECT_EQ(replay.Wait(seconds(30)), 0) << ReadFile(dir + "/replay.log");
  }

  const std::string dir;
  ChildProcess replay;
  const std::string replay_address;
  ChildProcess learner;
  const std::string learner_address;
};

TEST(Distributed, AnActorEndsOnAChunkOverTheReplaysCap) {
  const std::string dir = Dir("oversize");
  ReplayAndLearner service(dir, {"--max-message-bytes", "4096"});
  ChildProcess actor(DESAC_BINARY,
                     {"actor", "--replay", service.replay_address, "--learner", service.learner_address, "--envs", "8",
                      "--chunk", "256", "--max-message-bytes", "1048576"},
                     dir + "/actor.log");
  EXPECT_EQ(actor.Wait(seconds(60)), 1) << ReadFile(dir + "/actor.log");
  const std::string log = ReadFile(dir + "/actor.log");
  EXPECT_NE(log.find("refused a chunk of 256 transitions"), std::string::npos) << log;
  EXPECT_NE(log.find("lower --chunk below the replay's --max-message-bytes"), std::string::npos) << log;
  service.Stop();
}

// A learner whose token the replay refuses (a wrong one, or none) stops
// within seconds with one line naming the token flag, and writes no run
// directory, so the rerun with the right token starts the run afresh; an
// actor whose token the learner refuses stops the same way.
TEST(Distributed, ALearnerOrActorWithARefusedTokenStopsAtOnceAndTheLearnerWritesNothing) {
  const std::string dir = Dir("refused_token");
  std::ofstream(dir + "/right") << "the-right-token\n";
  std::ofstream(dir + "/wrong") << "a-wrong-token\n";
  ChildProcess replay(DESAC_BINARY, {"replay", "--listen", "127.0.0.1:0", "--token-file", dir + "/right"},
                      dir + "/replay.log");
  const std::string replay_address = ListeningAddress(dir + "/replay.log");
  const std::vector<std::vector<std::string>> identities = {{"--token-file", dir + "/wrong"}, {}};
  for (size_t i = 0; i < identities.size(); ++i) {
    std::vector<std::string> args = {"learner",  "--listen",      "127.0.0.1:0", "--replay",  replay_address,
                                     "--config", TinyConfig(dir), "--out",       dir + "/run"};
    args.insert(args.end(), identities[i].begin(), identities[i].end());
    const std::string log = fmt::format("{}/learner{}.log", dir, i);
    ChildProcess learner(DESAC_BINARY, args, log);
    EXPECT_EQ(learner.Wait(seconds(20)), 1) << ReadFile(log);
    const std::string text = ReadFile(log);
    EXPECT_NE(text.find("desac learner: error: replay " + replay_address + " refused"), std::string::npos) << text;
    EXPECT_NE(text.find("--token-file"), std::string::npos) << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << text;
    EXPECT_FALSE(std::filesystem::exists(dir + "/run")) << text;
  }
  ChildProcess learner(DESAC_BINARY,
                       {"learner", "--listen", "127.0.0.1:0", "--replay", replay_address, "--config", TinyConfig(dir),
                        "--out", dir + "/run", "--token-file", dir + "/right"},
                       dir + "/learner.log");
  const std::string learner_address = ListeningAddress(dir + "/learner.log");
  EXPECT_TRUE(std::filesystem::exists(dir + "/run"));
  // An actor with the wrong token stops the same way, naming the flag.
  ChildProcess actor(
      DESAC_BINARY, {"actor", "--replay", replay_address, "--learner", learner_address, "--token-file", dir + "/wrong"},
      dir + "/actor.log");
  EXPECT_EQ(actor.Wait(seconds(20)), 1) << ReadFile(dir + "/actor.log");
  const std::string actor_log = ReadFile(dir + "/actor.log");
  EXPECT_NE(actor_log.find("refused the weights stream (16: "), std::string::npos) << actor_log;
  EXPECT_NE(actor_log.find("--token-file"), std::string::npos) << actor_log;
  for (ChildProcess* p : {&learner, &replay}) p->Signal(SIGTERM);
  EXPECT_EQ(learner.Wait(seconds(30)), 0) << ReadFile(dir + "/learner.log");
  EXPECT_EQ(replay.Wait(seconds(30)), 0);
}

// Two live actors with one id would feed the replay the same transitions:
// the second is refused with one line naming the id and the first's peer,
// and the first goes on.
TEST(Distributed, ASecondActorWithALiveIdIsRefusedAndTheFirstGoesOn) {
  const std::string dir = Dir("twin_actor");
  ReplayAndLearner service(dir);
  const std::vector<std::string> actor_args = {
      "actor", "--replay", service.replay_address, "--learner", service.learner_address, "--id", "3", "--envs", "4"};
  ChildProcess first(DESAC_BINARY, actor_args, dir + "/first.log");
  ASSERT_TRUE(WaitUntil([&] { return LoggedVersion(dir + "/first.log") >= 0; }, seconds(60)))
      << ReadFile(dir + "/first.log");
  ChildProcess twin(DESAC_BINARY, actor_args, dir + "/twin.log");
  EXPECT_EQ(twin.Wait(seconds(30)), 1) << ReadFile(dir + "/twin.log");
  const std::string log = ReadFile(dir + "/twin.log");
  EXPECT_TRUE(std::regex_search(
      log, std::regex("desac actor 3: error: learner 127\\.0\\.0\\.1:[0-9]+ refused the weights "
                      "stream \\(6: actor id 3 is already connected from ipv4:127\\.0\\.0\\.1:[0-9]+")))
      << log;
  const int64_t before = LoggedVersion(dir + "/first.log");
  EXPECT_TRUE(WaitUntil([&] { return LoggedVersion(dir + "/first.log") > before; }, seconds(60)))
      << ReadFile(dir + "/first.log");
  first.Signal(SIGTERM);
  EXPECT_EQ(first.Wait(seconds(30)), 0) << ReadFile(dir + "/first.log");
  service.Stop();
}

// A frozen replay (SIGSTOP) shows in the logs: the learner waiting for a
// batch and the actor waiting for acknowledgements each say so, naming the
// replay and how long; both go on when it resumes.
TEST(Distributed, WaitsForAFrozenReplayAreLogged) {
  const std::string dir = Dir("frozen_replay");
  ReplayAndLearner service(dir);
  const std::string& replay_address = service.replay_address;
  ChildProcess actor(DESAC_BINARY,
                     {"actor", "--replay", replay_address, "--learner", service.learner_address, "--envs", "4",
                      "--max-unacknowledged-bytes", "65536"},
                     dir + "/actor.log");
  ASSERT_TRUE(WaitUntil([&] { return LoggedVersion(dir + "/actor.log") > 0; }, seconds(60)))
      << ReadFile(dir + "/actor.log");
  service.replay.Signal(SIGSTOP);
  const std::regex learner_wait("learner: waiting [0-9]+ s for a batch from replay " +
                                std::regex_replace(replay_address, std::regex("\\."), "\\."));
  const std::regex actor_wait("actor 0: waiting [0-9]+ s for replay " +
                              std::regex_replace(replay_address, std::regex("\\."), "\\.") + " to acknowledge");
  EXPECT_TRUE(WaitUntil([&] { return std::regex_search(ReadFile(dir + "/learner.log"), learner_wait); }, seconds(30)))
      << ReadFile(dir + "/learner.log");
  EXPECT_TRUE(WaitUntil([&] { return std::regex_search(ReadFile(dir + "/actor.log"), actor_wait); }, seconds(30)))
      << ReadFile(dir + "/actor.log");
  service.replay.Signal(SIGCONT);
  const int64_t before = LoggedVersion(dir + "/actor.log");
  EXPECT_TRUE(WaitUntil([&] { return LoggedVersion(dir + "/actor.log") > before; }, seconds(60)))
      << ReadFile(dir + "/actor.log");
  actor.Signal(SIGTERM);
  EXPECT_EQ(actor.Wait(seconds(30)), 0) << ReadFile(dir + "/actor.log");
  service.Stop();
}

TEST(Distributed, TheReplayRefusesMalformedChunksAndKeepsItsSize) {
  const std::string dir = Dir("malformed");
  ChildProcess replay(DESAC_BINARY, {"replay", "--listen", "127.0.0.1:0", "--samples-per-insert", "0"},
                      dir + "/replay.log");
  const std::string address = ListeningAddress(dir + "/replay.log");
  auto stub = v1::ReplayService::NewStub(grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
  std::vector<v1::InsertAck> acks;
  const auto insert = [&](const v1::TransitionChunk& chunk) {
    acks.clear();
    return testing::InsertAll(*stub, {chunk}, &acks);
  };
  const auto info = [&] {
    grpc::ClientContext context;
    v1::ReplayInfo i;
    EXPECT_TRUE(stub->Info(&context, v1::InfoRequest{}, &i).ok());
    return i;
  };
  v1::TransitionChunk good;
  rpc::ToProto(testing::RandomTransitions(10, 1), &good);
  ASSERT_TRUE(insert(good).ok());
  ASSERT_EQ(info().size(), 10);
  ASSERT_EQ(acks.size(), 1u);
  EXPECT_EQ(acks[0].sequence(), 1);  // no writer id: the chunk's place in its call
  EXPECT_EQ(acks[0].rows(), 10);
  v1::TransitionChunk size = good, nan = good, action = good;
  size.add_rewards(0.0f);
  nan.set_next_observations(12, NAN);
  action.set_actions(4, 3.0f);
  for (const auto& [chunk, reason] :
       {std::pair{size, "field sizes disagree"}, std::pair{nan, "transition 2: next observation is not finite"},
        std::pair{action, "transition 4: action is outside [-1, 1]"}}) {
    const grpc::Status status = insert(chunk);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << reason;
    EXPECT_NE(status.error_message().find(reason), std::string::npos) << status.error_message();
  }
  EXPECT_EQ(info().size(), 10);
  EXPECT_EQ(info().rejected_chunks(), 3);
  replay.Signal(SIGTERM);
  EXPECT_EQ(replay.Wait(seconds(30)), 0);
}

// `up --tls` (a throwaway CA; every process shows a certificate) to `down`:
// the run trains and reports, and a call without the token, without a
// certificate or in plaintext is refused.
TEST(Deploy, LocalShStartsReportsAndStopsEverything) {
  const std::string dir = Dir("local_sh");
  const std::string prefix = fmt::format("DESAC={} {}/deploy/local.sh", DESAC_BINARY, DESAC_SOURCE_DIR);
  const auto [up_rc, up] = Shell(fmt::format("{} up --actors 2 --tls --run-dir {}/run -- --config {} --eval-episodes 0",
                                             prefix, dir, TinyConfig(dir)));
  ASSERT_EQ(up_rc, 0) << up;
  EXPECT_TRUE(std::regex_search(up, std::regex("replay  127\\.0\\.0\\.1:[0-9]+"))) << up;
  std::smatch learner;
  ASSERT_TRUE(std::regex_search(up, learner, std::regex("learner (127\\.0\\.0\\.1:[0-9]+)"))) << up;
  // A token and a private key only the user can read; a status without the
  // token, without a certificate, or in plaintext is refused.
  for (const char* secret : {"token", "tls/key.pem"}) {
    const auto permissions = std::filesystem::status(fmt::format("{}/run/{}", dir, secret)).permissions();
    EXPECT_EQ(permissions & (std::filesystem::perms::group_all | std::filesystem::perms::others_all),
              std::filesystem::perms::none)
        << secret;
  }
  const std::string status = fmt::format("{} status --learner {} --timeout-ms 5000", DESAC_BINARY, learner[1].str());
  const std::string tls = fmt::format(
      "--tls-ca {0}/run/tls/ca.pem --tls-cert {0}/run/tls/cert.pem "
      "--tls-key {0}/run/tls/key.pem",
      dir);
  const auto [anonymous_rc, anonymous] = Shell(fmt::format("{} {} 2>&1", status, tls));
  EXPECT_EQ(anonymous_rc, 1) << anonymous;
  EXPECT_NE(anonymous.find("missing or wrong token"), std::string::npos) << anonymous;
  for (const std::string& refused : {fmt::format("--token-file {}/run/token", dir),
                                     fmt::format("--token-file {0}/run/token --tls-ca {0}/run/tls/ca.pem", dir)}) {
    const auto [rc, out] = Shell(fmt::format("{} {} 2>&1", status, refused));
    EXPECT_EQ(rc, 1) << refused << ": " << out;
    EXPECT_NE(out.find("UNAVAILABLE"), std::string::npos) << refused << ": " << out;
  }
  std::vector<int> pids;
  for (const char* name : {"replay", "learner", "actor0", "actor1"}) {
    pids.push_back(std::stoi(ReadFile(fmt::format("{}/run/pids/{}.pid", dir, name))));
  }
  nlohmann::json first, s;
  ASSERT_TRUE(WaitUntil(
      [&] {
        const auto [rc, out] = Shell(fmt::format("{} status --json --run-dir {}/run", prefix, dir));
        s = nlohmann::json::parse(out, nullptr, false);
        if (rc != 0 || !s.is_object() || s["updates"] == 0) return false;
        if (first.is_null()) first = s;
        return s["policy_version"] > 1 && s["updates"] > first["updates"] && s["env_steps"] > first["env_steps"] &&
               s["actors_connected"] == 2;
      },
      seconds(120)))
      << s.dump() << ReadFile(dir + "/run/logs/learner.log");
  const auto [down_rc, down] = Shell(fmt::format("{} down --run-dir {}/run", prefix, dir));
  EXPECT_EQ(down_rc, 0) << down;
  for (int pid : pids) {  // gone, or a zombie of an init that does not reap
    const std::string stat = ReadFile(fmt::format("/proc/{}/stat", pid));
    EXPECT_TRUE(stat.empty() || stat.find(") Z ") != std::string::npos) << "pid " << pid << " still runs: " << stat;
  }
  EXPECT_NE(ReadFile(dir + "/run/logs/learner.log").find("desac learner: stopped by signal"), std::string::npos);
}

// 16 actors (each sleeping 500 us per env step, as scripts/bench-actors.sh
// runs them) stop within the grace period: `down` exits 0, sends no SIGKILL
// and leaves no process.
TEST(Deploy, LocalShStopsSixteenActorsCleanly) {
  const std::string dir = Dir("local_sh_16");
  const std::string prefix = fmt::format("DESAC={} {}/deploy/local.sh", DESAC_BINARY, DESAC_SOURCE_DIR);
  const auto [up_rc, up] =
      Shell(fmt::format("{} up --actors 16 --envs 4 --run-dir {}/run --actor-arg "
                        "--env-step-cost-us --actor-arg 500 --actor-arg "
                        "--env-step-cost-mode --actor-arg sleep -- --config {} --eval-episodes 0",
                        prefix, dir, TinyConfig(dir)));
  ASSERT_EQ(up_rc, 0) << up;
  std::vector<int> pids;
  for (const auto& entry : std::filesystem::directory_iterator(dir + "/run/pids")) {
    pids.push_back(std::stoi(ReadFile(entry.path().string())));
  }
  EXPECT_EQ(pids.size(), 18u);
  nlohmann::json s;
  ASSERT_TRUE(WaitUntil(
      [&] {
        const auto [rc, out] = Shell(fmt::format("{} status --json --run-dir {}/run", prefix, dir));
        s = nlohmann::json::parse(out, nullptr, false);
        return rc == 0 && s.is_object() && s["actors_connected"] == 16 && s["updates"] > 0;
      },
      seconds(180)))
      << s.dump() << ReadFile(dir + "/run/logs/learner.log");
  const auto [down_rc, down] = Shell(fmt::format("{} down --run-dir {}/run 2>&1", prefix, dir));
  EXPECT_EQ(down_rc, 0) << down;
  EXPECT_EQ(down.find("SIGKILL"), std::string::npos) << down;
  for (int pid : pids) {
    const std::string stat = ReadFile(fmt::format("/proc/{}/stat", pid));
    EXPECT_TRUE(stat.empty() || stat.find(") Z ") != std::string::npos) << "pid " << pid << " still runs: " << stat;
  }
}

// What the image and the manifests promise, checked in their text (no
// container tools needed): a non-root user and no sudo; every pod non-root
// with a read-only root filesystem, no privilege escalation and resource
// limits; a NetworkPolicy per role; every process given the token and TLS
// files, every server requiring client certificates.
TEST(Deploy, ImageAndManifestsRunUnprivilegedAuthenticatedAndEncrypted) {
  const std::string deploy = std::string(DESAC_SOURCE_DIR) + "/deploy";
  const std::string dockerfile = ReadFile(deploy + "/Dockerfile");
  EXPECT_NE(dockerfile.find("\nUSER 10001"), std::string::npos);
  EXPECT_EQ(dockerfile.find("sudo"), std::string::npos);
  // Actors and the replay run the binaries without LibTorch, in the image and in both manifests.
  EXPECT_NE(dockerfile.find("cp build/bin/desac build/bin/desac-actor build/bin/desac-replay build/bin/desac-status "
                            "/opt/desac/bin/"),
            std::string::npos);
  for (const char* binary : {"desac-actor", "desac-replay"}) {
    const std::string role = std::string(binary).substr(6);
    EXPECT_NE(
        ReadFile(deploy + "/k8s/" + role + ".yaml").find(fmt::format(R"(command: ["/opt/desac/bin/{}"])", binary)),
        std::string::npos)
        << binary;
    EXPECT_NE(
        ReadFile(deploy + "/docker-compose.yml").find(fmt::format(R"(entrypoint: ["/opt/desac/bin/{}"])", binary)),
        std::string::npos)
        << binary;
  }
  for (const char* file : {"replay.yaml", "learner.yaml", "actor.yaml"}) {
    const std::string text = ReadFile(deploy + "/k8s/" + file);
    for (const char* must : {"runAsNonRoot: true", "readOnlyRootFilesystem: true", "allowPrivilegeEscalation: false",
                             "limits:", "--token-file", "secretName: desac-token", "--tls-ca", "--tls-cert",
                             "--tls-key", "secretName: desac-tls"}) {
      EXPECT_NE(text.find(must), std::string::npos) << file << " lacks " << must;
    }
    EXPECT_EQ(text.find("--mtls") != std::string::npos, std::string(file) != "actor.yaml") << file;
  }
  const std::string policies = ReadFile(deploy + "/k8s/network-policy.yaml");
  for (const char* name : {"name: desac-replay", "name: desac-learner", "name: desac-actor"}) {
    EXPECT_NE(policies.find(name), std::string::npos) << name;
  }
  EXPECT_NE(ReadFile(deploy + "/k8s/kustomization.yaml").find("network-policy.yaml"), std::string::npos);
  const std::string compose = ReadFile(deploy + "/docker-compose.yml");
  const auto count = [&](const std::string& flag) {
    size_t n = 0;
    for (size_t at = compose.find(flag); at != std::string::npos; at = compose.find(flag, at + 1)) ++n;
    return n;
  };
  EXPECT_EQ(count(R"("--token-file", "/run/secrets/desac_token")"), 3u);  // replay, learner, actor
  EXPECT_EQ(count(R"("--tls-ca", "/run/secrets/desac_tls_ca")"), 3u);
  EXPECT_EQ(count(R"("--mtls")"), 2u);  // the servers
}

// Validated by the tools themselves, without an engine or a cluster
// (scripts/install-deps.sh --test-tools installs them).
TEST(Deploy, ComposeAndKubernetesFilesAreValid) {
  const std::string root = DESAC_SOURCE_DIR;
  const std::string deploy = root + "/deploy";
  const auto count = [](const std::string& text, const std::string& what) {
    size_t n = 0;
    for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
    return n;
  };
  ASSERT_EQ(Shell("docker-compose version >/dev/null 2>&1").first, 0)
      << "docker-compose is missing: scripts/install-deps.sh --test-tools";
  {
    const auto [rc, out] = Shell(fmt::format("docker-compose -f {}/docker-compose.yml config 2>&1", deploy));
    EXPECT_EQ(rc, 0) << out;
    for (const char* service : {"replay:", "learner:", "actor:"}) EXPECT_NE(out.find(service), std::string::npos);
    // Output lands in the repository's ignored runs/, not in deploy/.
    EXPECT_EQ(count(out, root + "/runs/compose:/runs"), 2u) << out;
    EXPECT_EQ(count(out, "- --metrics-listen"), 3u) << out;
  }
  ASSERT_EQ(Shell("kubectl version --client >/dev/null 2>&1").first, 0)
      << "kubectl is missing: scripts/install-deps.sh --test-tools";
  const auto [rc, out] = Shell(fmt::format("kubectl kustomize {}/k8s 2>&1", deploy));
  EXPECT_EQ(rc, 0) << out;
  for (const char* name :
       {"name: desac-replay", "name: desac-learner", "name: desac-actor", "tcpSocket:", "secretName: desac-tls"}) {
    EXPECT_NE(out.find(name), std::string::npos) << name;
  }
  // The learner ends when training does, and is run again if stopped mid-run.
  EXPECT_EQ(count(out, "kind: Job"), 1u);
  EXPECT_EQ(count(out, "kind: Deployment"), 1u);  // the replay
  EXPECT_NE(out.find("restartPolicy: OnFailure"), std::string::npos);
  EXPECT_EQ(count(out, "--stopped-exit-code"), 1u) << out;
  // A loaded image, scraped metrics.
  EXPECT_EQ(count(out, "imagePullPolicy: IfNotPresent"), 3u);
  EXPECT_EQ(count(out, "prometheus.io/scrape: \"true\""), 3u);
  EXPECT_EQ(count(out, "containerPort: 9100"), 3u);
  EXPECT_EQ(count(out, "- port: 9100"), 3u);  // a NetworkPolicy rule per role
}

}  // namespace
}  // namespace desac
