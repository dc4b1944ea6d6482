// The dashboard's JSON endpoints against the files and the status they
// serve (tests/dashboard_browser_test.py loads the page in Chromium).
#include "rpc/dashboard.h"

#include <httplib.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "fmt/format.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"

namespace desac::rpc {
namespace {

namespace fs = std::filesystem;

// A folder of its own under the test's temporary directory.
std::string Fresh(const std::string& name) {
  const fs::path dir = fs::path(::testing::TempDir()) / ("dashboard_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

std::string TrainingRow(int update) {
  return fmt::format(R"({{"update":{},"critic_loss":{},"curriculum_stage":{}}})", update, 1.0 / update, update > 500);
}
std::string EvalRow(int update) {
  return fmt::format(R"({{"kind":"eval","update":{},"return_mean":{}}})", update, update / 10.0);
}

// 0:t100 .. 4:t500, 5:e500, 6:t600 .. 10:t1000, 11:e1000, and a row still being written.
std::vector<std::string> WriteRun(const std::string& dir) {
  std::vector<std::string> rows;
  for (int u = 100; u <= 500; u += 100) rows.push_back(TrainingRow(u));
  rows.push_back(EvalRow(500));
  for (int u = 600; u <= 1000; u += 100) rows.push_back(TrainingRow(u));
  rows.push_back(EvalRow(1000));
  std::ofstream out(fs::path(dir) / "metrics.jsonl");
  for (const std::string& r : rows) out << r << "\n";
  out << R"({"update":1100,"crit)";
  return rows;
}

std::vector<std::string> Rows(const std::string& json_array) {
  std::vector<std::string> rows;
  for (const nlohmann::json& r : nlohmann::json::parse(json_array)) rows.push_back(r.dump());
  return rows;
}

std::vector<std::string> Dumped(const std::vector<std::string>& rows, std::vector<int> indices) {
  std::vector<std::string> out;
  for (int i : indices) out.push_back(nlohmann::json::parse(rows[i]).dump());
  return out;
}

TEST(ReadMetricsPage, KeepsEveryStrideThTrainingRowEveryEvaluationAndTheLastRow) {
  const std::string dir = Fresh("page");
  const std::vector<std::string> rows = WriteRun(dir);
  const std::string file = dir + "/metrics.jsonl";
  absl::StatusOr<MetricsPage> all = ReadMetricsPage(file, 0, 0);
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->total, 12);  // the half-written row is not one yet
  EXPECT_EQ(all->stride, 1);
  EXPECT_EQ(Rows(all->rows), Dumped(rows, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}));
  // 12 rows for 4 points: stride ceil(12 / 4) = 3 over the training rows (t100, t400, t700, t1000).
  absl::StatusOr<MetricsPage> thinned = ReadMetricsPage(file, 0, 4);
  EXPECT_EQ(thinned->stride, 3);
  EXPECT_EQ(Rows(thinned->rows), Dumped(rows, {0, 3, 5, 7, 10, 11}));
  absl::StatusOr<MetricsPage> tail = ReadMetricsPage(file, 7, 2000);
  EXPECT_EQ(tail->total, 12);
  EXPECT_EQ(Rows(tail->rows), Dumped(rows, {7, 8, 9, 10, 11}));
  EXPECT_EQ(ReadMetricsPage(file, 12, 2000)->rows, "[]");
  EXPECT_EQ(ReadMetricsPage(file, 99, 2000)->rows, "[]");
  EXPECT_EQ(ReadMetricsPage(dir + "/none.jsonl", 0, 10).status().code(), absl::StatusCode::kNotFound);
}

class DashboardTest : public ::testing::Test {
 protected:
  void SetUp() override {
    live_dir_ = Fresh("live");
    rows_ = WriteRun(live_dir_);
    runs_dir_ = Fresh("runs");
    for (const char* seed : {"seed2", "seed1"}) {
      fs::create_directories(fs::path(runs_dir_) / seed);
      std::ofstream(fs::path(runs_dir_) / seed / "metrics.jsonl") << TrainingRow(7) << "\n";
    }
    fs::create_directories(fs::path(runs_dir_) / "not-a-run");
    // Each field its own value, exact in binary, so a field served from another reads wrong.
    status_.algo = "desac";
    status_.updates = 1234;
    status_.total_updates = 50'000;
    status_.env_steps = 98'765;
    status_.policy_version = 41;
    status_.updates_per_second = 55.5;
    status_.env_steps_per_second = 1280.25;
    status_.actors_connected = 2;
    status_.replay_size = 45'000;
    status_.replay_capacity = 150'000;
    status_.detection_scale = 0.75f;
    status_.curriculum_stage = 3;
    status_.alpha = 0.0625;
    status_.critic_loss = 1.5;
    status_.actor_loss = -2.25;
    status_.epistemic_mean = 0.375;
    status_.aleatoric_mean = 0.875;
    status_.episodes = 321;
    status_.recent_return_mean = 88.5;
    status_.recent_detection_rate = 0.125;
    status_.uptime_seconds = 360.5;
    status_.data_wait_share = 0.03125;
    status_.policy_lag = 4.5;
    status_.skipped_updates = 6;
    status_.refused_batches = 7;
    status_.done = true;
    info_.capacity = 150'000;
    info_.limiter_diff = 17.5;
    actors_ = {{0, 1200, 640.5, 0.25}, {3, 16, 0, 12.0}};
  }

  std::unique_ptr<Dashboard> Start(const std::string& token = "") {
    DashboardOptions o;
    o.runs_dir = runs_dir_;
    o.security.token = token;
    absl::StatusOr<std::unique_ptr<Dashboard>> d = Dashboard::Start(
        o, LiveRun{live_dir_ + "/", [this] { return status_; }, [this] { return info_; }, [this] { return actors_; }});
    EXPECT_TRUE(d.ok()) << d.status();
    return d.ok() ? std::move(*d) : nullptr;
  }

  // The answer's code and body.
  static std::pair<int, std::string> Get(int port, const std::string& path, const httplib::Headers& headers = {}) {
    httplib::Client client("127.0.0.1", port);
    client.set_read_timeout(10);
    const httplib::Result r = client.Get(path, headers);
    if (!r) return {-1, ""};
    return {r->status, r->body};
  }
  static nlohmann::json Json(int port, const std::string& path) {
    const auto [code, body] = Get(port, path);
    EXPECT_EQ(code, 200) << path << ": " << body;
    return code == 200 ? nlohmann::json::parse(body) : nlohmann::json();
  }

  std::string live_dir_, runs_dir_;
  std::vector<std::string> rows_;
  job::TrainStatus status_;
  replay::ReplayInfo info_;
  std::vector<job::ActorActivity> actors_;
};

TEST_F(DashboardTest, ServesThePageTheStatusFieldsAndTheRunsRows) {
  std::unique_ptr<Dashboard> d = Start();
  ASSERT_NE(d, nullptr);
  const auto [code, page] = Get(d->port(), "/");
  EXPECT_EQ(code, 200);
  EXPECT_NE(page.find("<title>DESAC training</title>"), std::string::npos);
  // Nothing loaded from elsewhere: no script or style files, no addresses but the SVG namespace.
  for (const char* outside : {"src=", "<link", "https://", "import "}) {
    EXPECT_EQ(page.find(outside), std::string::npos) << outside;
  }

  const nlohmann::json runs = Json(d->port(), "/api/runs");
  EXPECT_EQ(
      runs.dump(),
      R"({"runs":[{"live":true,"name":"dashboard_test_live"},{"live":false,"name":"seed1"},{"live":false,"name":"seed2"}]})");

  const nlohmann::json status = Json(d->port(), "/api/status");
  EXPECT_EQ(status["run"], "dashboard_test_live");
  EXPECT_EQ(status["live"], true);
  // Every status field with the fixture's value, in docs/ARCHITECTURE.md's order (as `desac status` prints them).
  const nlohmann::ordered_json in_order = nlohmann::ordered_json::parse(Get(d->port(), "/api/status").second);
  EXPECT_EQ(in_order["learner"].dump(),
            R"({"algo":"desac","updates":1234,"total_updates":50000,"env_steps":98765,"policy_version":41,)"
            R"("updates_per_second":55.5,"env_steps_per_second":1280.25,"actors_connected":2,"replay_size":45000,)"
            R"("replay_capacity":150000,"detection_scale":0.75,"curriculum_stage":3,"alpha":0.0625,"critic_loss":1.5,)"
            R"("actor_loss":-2.25,"epistemic_mean":0.375,"aleatoric_mean":0.875,"episodes":321,)"
            R"("recent_return_mean":88.5,"recent_detection_rate":0.125,"uptime_seconds":360.5,)"
            R"("data_wait_share":0.03125,"policy_lag":4.5,"skipped_updates":6,"refused_batches":7,"done":true})");
  EXPECT_EQ(status["replay"]["limiter_diff"], 17.5);
  EXPECT_EQ(status["replay"]["capacity"], 150'000);
  EXPECT_EQ(in_order["actors"].dump(),
            R"([{"actor_id":0,"env_steps":1200,"env_steps_per_second":640.5,"seconds_since_report":0.25},)"
            R"({"actor_id":3,"env_steps":16,"env_steps_per_second":0.0,"seconds_since_report":12.0}])");

  const nlohmann::json metrics = Json(d->port(), "/api/metrics?after=0");
  EXPECT_EQ(metrics["total"], 12);
  EXPECT_EQ(metrics["stride"], 1);
  std::vector<std::string> served;
  for (const nlohmann::json& r : metrics["rows"]) served.push_back(r.dump());
  EXPECT_EQ(served, Dumped(rows_, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11}));
  EXPECT_EQ(Json(d->port(), "/api/metrics?after=10&max_points=1")["rows"].size(), 2u);

  const nlohmann::json finished = Json(d->port(), "/api/metrics?run=seed1");
  EXPECT_EQ(finished["run"], "seed1");
  EXPECT_EQ(finished["rows"][0]["update"], 7);
  EXPECT_EQ(Json(d->port(), "/api/status?run=seed2").dump(), R"({"live":false,"run":"seed2"})");
}

TEST_F(DashboardTest, RefusesUnknownRunsBadCountsAndCallsWithoutTheToken) {
  std::unique_ptr<Dashboard> d = Start("s3cret");
  ASSERT_NE(d, nullptr);
  const auto refused = [&](const std::string& path, int code, const std::string& says,
                           const httplib::Headers& headers = {{"Authorization", "Bearer s3cret"}}) {
    const auto [got, body] = Get(d->port(), path, headers);
    EXPECT_EQ(got, code) << path;
    EXPECT_NE(body.find(says), std::string::npos) << path << ": " << body;
  };
  for (const char* path : {"/", "/api/status", "/api/metrics", "/api/metrics?run=seed1", "/api/figures/eval",
                           "/api/figures/trajectories", "/api/runs"}) {
    refused(path, 401, "missing or wrong token", {});
    refused(path, 401, "missing or wrong token", {{"Authorization", "Bearer wrong"}});
    refused(std::string(path) + (std::string(path).find('?') == std::string::npos ? "?" : "&") + "token=wrong", 401,
            "missing or wrong token", {});
  }
  refused("/api/metrics?run=not-a-run", 404, "no run 'not-a-run' here");
  refused("/api/metrics?run=../live", 404, "no run '../live' here");
  refused("/api/metrics?after=-1", 400, "after must be a whole number >= 0, got '-1'");
  refused("/api/figures/eval", 404, "no eval.json");
  EXPECT_EQ(Get(d->port(), "/api/runs", {{"Authorization", "Bearer s3cret"}}).first, 200);
  EXPECT_EQ(Get(d->port(), "/?token=s3cret").first, 200);

  DashboardOptions open;
  open.listen = "0.0.0.0:0";
  EXPECT_EQ(Dashboard::Start(open, std::nullopt).status().code(), absl::StatusCode::kFailedPrecondition);
  open.listen = "127.0.0.1:0";
  open.runs_dir = live_dir_ + "/metrics.jsonl";
  EXPECT_EQ(Dashboard::Start(open, std::nullopt).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace desac::rpc
