// The `desac` binary as a user runs it: exit codes, one-line errors, JSON keys.
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>

#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "tests/exact_detection.h"
#include "tests/support/child_process.h"
#include "tests/support/read_file.h"
#include "tests/support/zip_entries.h"

namespace desac {
namespace {

struct Result {
  int exit_code;
  std::string out;  // stdout
  std::string err;  // stderr
};

// Runs the binary with `args` (a shell-quoted string), capturing both streams.
Result RunDesac(const std::string& args) {
  // One file per call: ctest runs these tests in parallel processes.
  std::string err_path = ::testing::TempDir() + "desac_cli_stderr_XXXXXX";
  close(mkstemp(err_path.data()));
  const std::string command = std::string(DESAC_BINARY) + " " + args + " 2>" + err_path;
  FILE* pipe = popen(command.c_str(), "r");
  EXPECT_NE(pipe, nullptr);
  Result r;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = fread(buffer.data(), 1, buffer.size(), pipe)) > 0) r.out.append(buffer.data(), n);
  const int status = pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (FILE* f = fopen(err_path.c_str(), "r")) {
    while ((n = fread(buffer.data(), 1, buffer.size(), f)) > 0) r.err.append(buffer.data(), n);
    fclose(f);
  }
  std::remove(err_path.c_str());
  return r;
}

int CountLines(const std::string& s) {
  int lines = 0;
  for (char c : s) lines += c == '\n';
  return lines;
}

TEST(DesacCli, HelpWorksForTheBinaryAndTheEnvCommand) {
  for (const char* args : {"--help", "env --help"}) {
    const Result r = RunDesac(args);
    EXPECT_EQ(r.exit_code, 0) << args;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << args;
  }
}

// The episode statistics of `desac env` and `desac eval` share their keys.
TEST(DesacCli, EnvJsonHasExactlyTheDocumentedKeys) {
  const Result r = RunDesac("env --episodes 50 --seed 3 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  std::set<std::string> keys;
  for (const auto& [key, value] : j.items()) keys.insert(key);
  EXPECT_EQ(keys, (std::set<std::string>{"episodes", "detected", "detection_probability", "detection_ci95",
                                         "target_rate", "timeout_rate", "return_mean", "return_variance", "return_min",
                                         "return_max", "length_mean", "closest_approach"}));
  EXPECT_EQ(j["episodes"], 50);
  EXPECT_DOUBLE_EQ(j["detection_probability"].get<double>(), j["detected"].get<double>() / 50.0);
  EXPECT_NEAR(
      j["detection_probability"].get<double>() + j["target_rate"].get<double>() + j["timeout_rate"].get<double>(), 1.0,
      1e-12);
}

// Two Markdown tables a renderer shows: header, separator, one row each, as
// many cells in each line as in its header.
TEST(DesacCli, EnvTableIsMarkdown) {
  const Result r = RunDesac("env --episodes 50 --seed 3");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<std::vector<std::string>> tables;
  std::istringstream lines(r.out);
  std::string heading;
  std::getline(lines, heading);
  EXPECT_EQ(heading, "50 episodes, detection scale 9, seed 3");
  for (std::string line; std::getline(lines, line);) {
    if (line.empty()) {
      tables.emplace_back();
    } else {
      ASSERT_FALSE(tables.empty()) << r.out;
      tables.back().push_back(line);
    }
  }
  ASSERT_EQ(tables.size(), 2u) << r.out;
  for (const auto& t : tables) {
    ASSERT_EQ(t.size(), 3u) << r.out;
    const auto cells = [](const std::string& line) { return std::count(line.begin(), line.end(), '|'); };
    EXPECT_EQ(t[0].front(), '|');
    EXPECT_EQ(cells(t[1]), cells(t[0])) << t[1];
    EXPECT_EQ(cells(t[2]), cells(t[0])) << t[2];
    EXPECT_EQ(t[1].find_first_not_of("|- "), std::string::npos) << t[1];
  }
}

TEST(DesacCli, IssueAcceptanceCommandMatchesTheExactDetectionProbability) {
  const Result r = RunDesac(
      "env --policy constant --action 0 --heading -76.1 --episodes 20000 --seed 1 "
      "--detection-scale 9 --threads 2 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const double exact = testing::ExactConstantFlight(-76.1 * M_PI / 180.0, 0.0, 9.0).detection_probability;
  EXPECT_NEAR(nlohmann::json::parse(r.out)["detection_probability"].get<double>(), exact,
              testing::FourSigma(exact, 20000));
}

TEST(DesacCli, WrongFlagsAndValuesGiveOneLineAndExitTwo) {
  for (const char* args : {"",
                           "env --episodes 0",
                           "env --episodes many",
                           "env --action 3",
                           "env --policy spiral",
                           "env --detection-scale -1",
                           "env --threads 0",
                           "env --bogus",
                           "nosuchcommand",
                           "env --policy random --action 0.5",
                           "actor --envs 0",
                           "actor --replay nocolon",
                           "learner --listen nocolon",
                           "learner --prefetch 0",
                           "status --timeout-ms 0",
                           "replay --capacity 0",
                           "actor --chunk 1048576",
                           "actor --chunk 4096 --max-message-bytes 4096",
                           "replay --tls-reload-s -1",
                           "status --tls-reload-s soon"}) {
    const Result r = RunDesac(args);
    EXPECT_EQ(r.exit_code, 2) << "'" << args << "'";
    EXPECT_EQ(CountLines(r.err), 1) << "'" << args << "': " << r.err;
    EXPECT_NE(r.err.find("error"), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
}

TEST(DesacCli, StatusOfAnUnreachableLearnerIsOneLineAndExitOne) {
  const Result r = RunDesac("status --learner 127.0.0.1:1 --timeout-ms 2000");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(CountLines(r.err), 1) << r.err;
  EXPECT_NE(r.err.find("desac status: error: learner 127.0.0.1:1 did not answer"), std::string::npos) << r.err;
}

TEST(DesacCli, TrainAndEvalRefuseBadInputWithOneLine) {
  const std::string junk = ::testing::TempDir() + "cli_junk_checkpoint.pt";
  std::ofstream(junk) << "junk";
  const std::string bad_config = ::testing::TempDir() + "cli_bad_config.json";
  std::ofstream(bad_config) << R"({"updatez": 5})";
  for (const std::string& args :
       {std::string("train --preset nope"), std::string("train --config /no/such/file.json"),
        std::string("train --algo ppo"), "train --config " + bad_config,
        std::string("eval --checkpoint /no/such/checkpoint.pt"), "eval --checkpoint " + junk, std::string("eval"),
        std::string("eval --checkpoint /dev/null"), std::string("export --checkpoint /dev/null --out /dev/null"),
        std::string("compare --arm A /no/such/checkpoint.pt --arm B /no/such/checkpoint.pt"),
        "compare --arm A " + junk + " --arm B " + junk, "compare --arm A " + junk,
        "compare --arm A " + junk + " --arm A " + junk,
        "compare --arm A " + junk + " --arm B " + junk + " --against C"}) {
    const Result r = RunDesac(args);
    EXPECT_EQ(r.exit_code, 2) << args << ": " << r.err;
    EXPECT_EQ(CountLines(r.err), 1) << args << ": " << r.err;
  }
  const Result r = RunDesac("train --config " + bad_config);
  EXPECT_NE(r.err.find("unknown train option 'updatez'"), std::string::npos) << r.err;
  EXPECT_NE(
      RunDesac("eval --checkpoint /dev/null").err.find("cannot use checkpoint '/dev/null': it is not a regular file"),
      std::string::npos);
  EXPECT_NE(RunDesac("eval --checkpoint " + junk).err.find("no zip end record"), std::string::npos);
  // Whole numbers: a fraction for an integer flag is refused, naming it.
  const Result fraction = RunDesac("train --updates 1.5 --print-config");
  EXPECT_EQ(fraction.exit_code, 2) << fraction.err;
  EXPECT_NE(fraction.err.find("--updates"), std::string::npos) << fraction.err;
}

// `desac endpoint` on a collected file of two arms, three seeds each, two
// checkpoints: the JSON carries the per-seed window means and the exact test
// (3 against 3: 20 splits, every a seed above every b seed: p = 2/20); a
// missing file, a malformed one and an unknown arm are one line, exit 2.
TEST(DesacCli, EndpointComparesTheArmsOfACollectedFile) {
  nlohmann::json runs = nlohmann::json::array();
  for (int seed = 1; seed <= 3; ++seed) {
    for (const auto& [arm, level] : {std::pair<std::string, double>{"a", 0.5}, {"b", 0.1}}) {
      nlohmann::json checkpoints = nlohmann::json::array();
      for (int k = 1; k <= 2; ++k) {
        const double detection = level + 0.01 * seed + (k == 2 ? 0.02 : 0.0);
        checkpoints.push_back({{"update", 1000 * k},
                               {"deterministic", {{"detection_probability", detection}}},
                               {"stochastic", {{"detection_probability", detection}}}});
      }
      runs.push_back({{"arm", arm}, {"seed", seed}, {"checkpoints", checkpoints}});
    }
  }
  const std::string file = ::testing::TempDir() + "cli_curves.json";
  std::ofstream(file) << runs.dump();
  const Result r = RunDesac("endpoint " + file + " --from 0 --to 2000 --against a --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["window_updates"], nlohmann::json({1000, 2000}));
  EXPECT_NEAR(j["arms"][0]["values"][0].get<double>(), 0.52, 1e-12);  // (0.51 + 0.53) / 2
  EXPECT_NEAR(j["comparisons"][0]["estimate"].get<double>(), 0.4, 1e-12);
  EXPECT_EQ(j["comparisons"][0]["splits"], 20);
  EXPECT_NEAR(j["comparisons"][0]["permutation_p"].get<double>(), 0.1, 1e-12);
  std::ofstream(::testing::TempDir() + "cli_curves_bad.json") << R"([{"arm": "a"}])";
  for (const std::string& args :
       {std::string("endpoint /no/such/curves.json"), "endpoint " + ::testing::TempDir() + "cli_curves_bad.json",
        "endpoint " + file, "endpoint " + file + " --policy greedy"}) {
    const Result bad = RunDesac(args);
    EXPECT_EQ(bad.exit_code, 2) << args << ": " << bad.err;
    EXPECT_EQ(CountLines(bad.err), 1) << args << ": " << bad.err;
  }
  EXPECT_NE(RunDesac("endpoint " + file).err.find("no arm 'desac' to compare with"), std::string::npos);
}

// `desac permutation` on known values: 3 against 3 with every A above every
// B has 20 splits, two as extreme (the observed and its mirror): p = 0.1.
// Against a third arm equal to A the difference is 0 and p = 1; Holm over the
// two keeps 0.2 and 1. Wrong values are one line, exit 2.
TEST(DesacCli, PermutationTestsKnownPerSeedValues) {
  const Result r = RunDesac("permutation --arm A 3 4 5 --arm B 0 1 2 --arm C 5 4 3 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["comparisons"].size(), 2u);
  EXPECT_EQ(j["comparisons"][0]["difference"], "A - B");
  EXPECT_NEAR(j["comparisons"][0]["estimate"].get<double>(), 3.0, 1e-12);
  EXPECT_EQ(j["comparisons"][0]["splits"], 20);
  EXPECT_NEAR(j["comparisons"][0]["permutation_p"].get<double>(), 0.1, 1e-12);
  EXPECT_NEAR(j["comparisons"][0]["holm_p"].get<double>(), 0.2, 1e-12);
  EXPECT_NEAR(j["comparisons"][1]["permutation_p"].get<double>(), 1.0, 1e-12);
  EXPECT_NEAR(j["arms"][0]["sd"].get<double>(), 1.0, 1e-12);
  const Result against = RunDesac("permutation --arm A 3 4 5 --arm B 0 1 2 --against B --json");
  ASSERT_EQ(against.exit_code, 0) << against.err;
  EXPECT_NEAR(nlohmann::json::parse(against.out)["comparisons"][0]["estimate"].get<double>(), -3.0, 1e-12);
  for (const char* args : {"permutation --arm A 1 2", "permutation --arm A 1 x --arm B 1 2",
                           "permutation --arm A 1 2 --arm A 3 4", "permutation --arm A 1 2 --arm B 3 4 --against C"}) {
    const Result bad = RunDesac(args);
    EXPECT_EQ(bad.exit_code, 2) << args << ": " << bad.err;
    EXPECT_EQ(CountLines(bad.err), 1) << args << ": " << bad.err;
  }
}

// A checkpoint whose options disagree with its tensors (the committed DESAC
// model with "hidden":64 made "hidden":32, CRCs fixed): every command that
// reads it says so in one line naming the tensor, never with LibTorch's stack
// frames, and exits 2.
TEST(DesacCli, ACheckpointWhoseSizesDisagreeWithItsTensorsIsOneLineAndExitTwo) {
  std::string bytes = testing::ReadFile(std::string(DESAC_SOURCE_DIR) + "/models/desac-fast-seed1.pt");
  ASSERT_EQ(testing::ReplaceInEntries(bytes, "\"hidden\":64", "\"hidden\":32"), 3);  // network, learner, extra
  const std::string forged = ::testing::TempDir() + "cli_forged_sizes.pt";
  std::ofstream(forged, std::ios::binary | std::ios::trunc) << bytes;
  for (const std::string& args :
       {"eval --episodes 5 --checkpoint " + forged,
        "export --checkpoint " + forged + " --out " + ::testing::TempDir() + "cli_forged.ts",
        "plot uncertainty --checkpoint " + forged + " --out " + ::testing::TempDir() + "u.png"}) {
    const Result r = RunDesac(args);
    EXPECT_EQ(r.exit_code, 2) << args << ": " << r.err;
    EXPECT_EQ(CountLines(r.err), 1) << args << ": " << r.err;
    EXPECT_NE(r.err.find("tensor actor.trunk.0.weight has shape [64, 5], its network options give [32, 5]"),
              std::string::npos)
        << args << ": " << r.err;
    EXPECT_EQ(r.err.find("Exception raised from"), std::string::npos) << r.err;
  }
}

// One flipped byte inside a stored weight of the committed model, its CRC
// left stale (LibTorch's reader checks none): eval and export refuse it in one
// line naming the file and the CRC.
TEST(DesacCli, ACheckpointWithAFlippedWeightByteIsRefusedNamingTheFile) {
  std::string bytes = testing::ReadFile(std::string(DESAC_SOURCE_DIR) + "/models/desac-fast-seed1.pt");
  const testing::ZipEntry weights = testing::ZipEntries(bytes)[3];  // checkpoint.pt/data/3, a [64, 64] weight
  ASSERT_TRUE(weights.stored);
  ASSERT_EQ(weights.size, 64u * 64 * sizeof(float));
  bytes[weights.data + 101] = static_cast<char>(bytes[weights.data + 101] ^ 0x01);
  const std::string flipped = ::testing::TempDir() + "cli_flipped.pt";
  std::ofstream(flipped, std::ios::binary | std::ios::trunc) << bytes;
  for (const std::string& args : {"eval --episodes 5 --checkpoint " + flipped,
                                  "export --checkpoint " + flipped + " --out " + ::testing::TempDir() + "f.ts"}) {
    const Result r = RunDesac(args);
    EXPECT_EQ(r.exit_code, 2) << args << ": " << r.err;
    EXPECT_EQ(CountLines(r.err), 1) << args << ": " << r.err;
    EXPECT_NE(r.err.find(flipped), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("CRC-32"), std::string::npos) << r.err;
  }
}

// A child `desac` process with its output in a log file.
class Child : public testing::ChildProcess {
 public:
  Child(const std::vector<std::string>& args, const std::string& log) : ChildProcess(DESAC_BINARY, args, log) {}
};

int MetricsRows(const std::string& path) {
  std::ifstream in(path);
  int rows = 0;
  for (std::string line; std::getline(in, line);) ++rows;
  return rows;
}

// Polls (bounded by a deadline) until the run has written `rows` metrics rows.
bool WaitForRows(const std::string& path, int rows, std::chrono::seconds limit) {
  return testing::WaitUntil([&] { return MetricsRows(path) >= rows; }, limit);
}

// --log-format json: every line one object a log collector parses, however
// odd the message (a quote in the run's path); --log-level warn: no info lines.
TEST(DesacCli, LogsAreJsonLinesOrFilteredByLevelOnRequest) {
  const std::string dir = ::testing::TempDir() + "desac_cli_logs";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string train = "train --updates 10 --eval-episodes 5 --eval-every 0 --threads 1 --out ";
  const Result json = RunDesac("--log-format json " + train + "'" + dir + "/a\"b'");
  ASSERT_EQ(json.exit_code, 0) << json.err;
  std::istringstream lines(json.out);
  int n = 0;
  bool quoted = false;
  for (std::string line; std::getline(lines, line); ++n) {
    const nlohmann::json j = nlohmann::json::parse(line, nullptr, false);
    ASSERT_TRUE(j.is_object()) << line;
    EXPECT_EQ(j.size(), 3u) << line;
    EXPECT_EQ(j["level"], "info") << line;
    EXPECT_EQ(j["time"].get<std::string>().back(), 'Z') << line;
    quoted = quoted || j["message"].get<std::string>().find(dir + "/a\"b") != std::string::npos;
  }
  EXPECT_GE(n, 3);  // the start, a progress line, the end
  EXPECT_TRUE(quoted) << json.out;
  const Result quiet = RunDesac(train + dir + "/quiet --log-level warn");
  ASSERT_EQ(quiet.exit_code, 0) << quiet.err;
  EXPECT_EQ(quiet.out, "");
  const Result wrong = RunDesac("--log-format xml env --episodes 1");
  EXPECT_EQ(wrong.exit_code, 2);
  EXPECT_EQ(CountLines(wrong.err), 1) << wrong.err;
}

// Runs with one label are seeds of one method: their mean and min-max band,
// over the updates all of them logged; a run alone is its own band.
TEST(DesacCli, PlotCurvesDrawsSeedsOfOneLabelAsMeanAndBand) {
  const std::string dir = ::testing::TempDir() + "desac_cli_curves";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  // Two DESAC seeds ("seeds") and one SAC run ("alone": no uncertainty).
  const auto run = [&](const std::string& name, double return_mean, bool extra_row) {
    const bool desac = name != "c.jsonl";
    std::ofstream out(dir + "/" + name);
    for (int64_t update : {100, 200}) {
      out << nlohmann::json({{"update", update},
                             {"recent_return_mean", return_mean + update / 100},
                             {"recent_detection_rate", 0.1},
                             {"alpha", 0.5},
                             {"critic_loss", 1.0},
                             {"actor_loss", -1.0},
                             {"epistemic_mean", desac ? 0.2 : 0.0},
                             {"aleatoric_mean", desac ? 3.0 : 0.0},
                             {"detection_scale", 1.0}})
                 .dump()
          << "\n";
    }
    if (extra_row) out << nlohmann::json({{"update", 300}, {"recent_return_mean", 99.0}}).dump() << "\n";
    return dir + "/" + name;
  };
  const Result r = RunDesac("plot curves --metrics " + run("a.jsonl", 10, true) + " --metrics " +
                            run("b.jsonl", 30, false) + " --metrics " + run("c.jsonl", 50, false) +
                            " --label seeds --label seeds --label alone --out " + dir + "/curves.png");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(std::filesystem::file_size(dir + "/curves.png") > 10000);
  std::ifstream seeds(dir + "/curves.png.0.dat"), alone(dir + "/curves.png.1.dat");
  std::vector<std::vector<double>> rows;
  for (std::string line; std::getline(seeds, line);) {
    std::istringstream in(line);
    rows.emplace_back(std::istream_iterator<double>(in), std::istream_iterator<double>());
  }
  ASSERT_EQ(rows.size(), 2u);  // update 300 is a's alone
  EXPECT_EQ(rows[0].size(), 1u + 3 * 7);
  EXPECT_EQ(std::vector<double>(rows[0].begin(), rows[0].begin() + 4), (std::vector<double>{100, 21, 11, 31}));
  EXPECT_EQ(std::vector<double>(rows[1].begin(), rows[1].begin() + 4), (std::vector<double>{200, 22, 12, 32}));
  EXPECT_EQ(std::vector<double>(rows[1].begin() + 4, rows[1].begin() + 7), (std::vector<double>{0.1, 0.1, 0.1}));
  std::string first;
  std::getline(alone, first);
  EXPECT_EQ(first.substr(0, 13), "100 51 51 51 ");
  const std::string script = [&] {
    std::ifstream in(dir + "/curves.png.gp");
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }();
  EXPECT_NE(script.find("title 'seeds (mean of 2; band: min-max)'"), std::string::npos) << script;
  EXPECT_NE(script.find("title 'alone'"), std::string::npos);
  // Critic losses (value column 4: mean in file column 11): DESAC's quantile
  // loss on the right-hand axis, SAC's squared error on the left.
  EXPECT_NE(script.find("curves.png.0.dat' using 1:11 axes x1y2"), std::string::npos) << script;
  EXPECT_NE(script.find("curves.png.1.dat' using 1:11 axes x1y1"), std::string::npos) << script;
  // u_e and u_a (file columns 17 and 20) only for the runs that have them.
  EXPECT_NE(script.find("curves.png.0.dat' using 1:17 "), std::string::npos);
  EXPECT_EQ(script.find("curves.png.1.dat' using 1:17 "), std::string::npos);
  EXPECT_EQ(script.find("curves.png.1.dat' using 1:20 "), std::string::npos);
}

// Everything but wall-clock and where the run lives, recursively.
nlohmann::json WithoutTimesAndPaths(nlohmann::json j) {
  if (j.is_object()) {
    for (const char* key :
         {"seconds", "updates_per_second", "env_steps_per_second", "update_ms", "eta_seconds", "checkpoint"}) {
      j.erase(key);
    }
    for (auto& [key, value] : j.items()) value = WithoutTimesAndPaths(value);
  } else if (j.is_array()) {
    for (auto& value : j) value = WithoutTimesAndPaths(value);
  }
  return j;
}

std::vector<nlohmann::json> ComparableRows(const std::string& path) {
  std::vector<nlohmann::json> rows;
  std::ifstream in(path);
  for (std::string line; std::getline(in, line);) rows.push_back(WithoutTimesAndPaths(nlohmann::json::parse(line)));
  return rows;
}

TEST(DesacCli, PrintConfigIsAConfigThatTrainsTheSameRun) {
  const std::string dir = ::testing::TempDir() + "desac_cli_print_config";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string flags =
      "--algo desac --critics 3 --beta 0.5 --epistemic-weight 0.001 --seed 7 --updates 200 "
      "--curriculum 1@0,9@100 --eval-episodes 20 --eval-every 100 --threads 1";
  const Result printed = RunDesac("train " + flags + " --print-config");
  ASSERT_EQ(printed.exit_code, 0) << printed.err;
  const nlohmann::json config = nlohmann::json::parse(printed.out);
  EXPECT_EQ(config["learner"]["critics"], 3);
  EXPECT_EQ(config["learner"]["beta"], 0.5);
  EXPECT_EQ(config["updates"], 200);
  EXPECT_EQ(config["curriculum"], "1@0,9@100");
  EXPECT_FALSE(std::filesystem::exists("runs/desac-fast-seed7")) << "--print-config must not start a run";
  std::ofstream(dir + "/config.json") << printed.out;
  const Result again = RunDesac("train --config " + dir + "/config.json --print-config");
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_EQ(nlohmann::json::parse(again.out), config);

  const Result by_flags = RunDesac("train " + flags + " --out " + dir + "/flags");
  ASSERT_EQ(by_flags.exit_code, 0) << by_flags.err;
  const Result by_config = RunDesac("train --config " + dir + "/config.json --threads 1 --out " + dir + "/config");
  ASSERT_EQ(by_config.exit_code, 0) << by_config.err;
  for (const char* run : {"flags", "config"}) {  // each run says what it trained with, and what built it
    std::ifstream in(dir + "/" + run + "/config.json");
    nlohmann::json written = nlohmann::json::parse(in);
    EXPECT_EQ(written["provenance"].size(), 1u) << run;
    written.erase("provenance");
    EXPECT_EQ(written, config) << run;
  }
  const std::vector<nlohmann::json> rows = ComparableRows(dir + "/flags/metrics.jsonl");
  EXPECT_GE(rows.size(), 2u);
  EXPECT_EQ(rows, ComparableRows(dir + "/config/metrics.jsonl"));
  std::ifstream a(dir + "/flags/eval.json"), b(dir + "/config/eval.json");
  EXPECT_EQ(WithoutTimesAndPaths(nlohmann::json::parse(a)), WithoutTimesAndPaths(nlohmann::json::parse(b)));

  // --stochastic samples the actors' policy: other actions than tanh(mu), the
  // same for any thread count (each group of 64 episodes has its own stream).
  const std::string eval = "eval --checkpoint " + dir + "/flags/checkpoint.pt --episodes 70 --seed 5 --json";
  const Result deterministic = RunDesac(eval);
  const Result one = RunDesac(eval + " --stochastic --threads 1");
  const Result two = RunDesac(eval + " --stochastic --threads 2");
  ASSERT_EQ(deterministic.exit_code, 0) << deterministic.err;
  ASSERT_EQ(one.exit_code, 0) << one.err;
  ASSERT_EQ(two.exit_code, 0) << two.err;
  const nlohmann::json j1 = nlohmann::json::parse(one.out);
  EXPECT_EQ(j1, nlohmann::json::parse(two.out));
  EXPECT_EQ(j1["stochastic"], true);
  EXPECT_NE(j1["return_mean"], nlohmann::json::parse(deterministic.out)["return_mean"]);
  EXPECT_FALSE(nlohmann::json::parse(deterministic.out).contains("stochastic"));
}

// A checkpoint keeps the environment it was trained in, and eval flies it
// there: at a 7-step time limit no flight reaches the target 45 nmi away or
// comes nearer the radar than 25 - 7/3 nmi, so every episode times out at 7 steps.
// compare refuses arms trained in different environments.
TEST(DesacCli, EvalAndCompareFlyACheckpointInTheEnvironmentItWasTrainedIn) {
  const std::string config = ::testing::TempDir() + "cli_env_config.json";
  std::ofstream(config) << R"({"updates": 30, "warmup_steps": 64, "min_replay_size": 64, "log_every": 10,
      "eval_every": 0, "eval_episodes": 0, "learner": {"batch_size": 32, "quantiles": 8, "target_quantiles": 8,
      "hidden": 16}})";
  const std::string short_run = ::testing::TempDir() + "cli_env_short", plain = ::testing::TempDir() + "cli_env_plain";
  for (const std::string& d : {short_run, plain}) std::filesystem::remove_all(d);
  const Result trained = RunDesac("train --algo sac --envs 8 --config " + config + " --out " + short_run +
                                  " --time-limit 7 --turn-rate-deg 2 --hide-radar-distance");
  ASSERT_EQ(trained.exit_code, 0) << trained.err;
  ASSERT_EQ(RunDesac("train --algo sac --envs 8 --config " + config + " --out " + plain).exit_code, 0);
  const Result e = RunDesac("eval --checkpoint " + short_run + "/checkpoint.pt --episodes 20 --json");
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const nlohmann::json j = nlohmann::json::parse(e.out);
  EXPECT_EQ(j["length_mean"], 7.0);
  EXPECT_EQ(j["timeout_rate"], 1.0);
  EXPECT_GT(j["closest_approach"]["p10"].get<double>(), 25.0 - 7.0 / 3 - 1e-4);  // 7 steps of 1/3 nmi from 25 nmi
  const Result c =
      RunDesac("compare --arm A " + short_run + "/checkpoint.pt --arm B " + plain + "/checkpoint.pt --episodes 5");
  EXPECT_EQ(c.exit_code, 2) << c.err;
  EXPECT_NE(c.err.find("compare arms of one environment"), std::string::npos) << c.err;
  EXPECT_EQ(CountLines(c.err), 1) << c.err;
}

// A pendulum run trains with --env pendulum alone; eval, compare and plot fly
// it in the pendulum or refuse what is the radar's in one line.
TEST(DesacCli, APendulumRunIsEvaluatedAndComparedWithoutTheRadarsMeasures) {
  const std::string a = ::testing::TempDir() + "cli_pendulum_a", b = ::testing::TempDir() + "cli_pendulum_b";
  for (const std::string& d : {a, b}) std::filesystem::remove_all(d);
  const std::string flags = " --env pendulum --algo sac --updates 300 --eval-every 0 --eval-episodes 4 --envs 4";
  const Result trained = RunDesac("train" + flags + " --out " + a);
  ASSERT_EQ(trained.exit_code, 0) << trained.err;
  ASSERT_EQ(RunDesac("train" + flags + " --seed 2 --out " + b).exit_code, 0);
  const nlohmann::json report = nlohmann::json::parse(testing::ReadFile(a + "/eval.json"));
  EXPECT_EQ(report["env"], "pendulum");
  EXPECT_EQ(report["episodes"], 4);
  EXPECT_FALSE(report.contains("detection_probability"));

  // The run's own evaluation is desac eval's of its checkpoint on its seed.
  const Result e =
      RunDesac("eval --checkpoint " + a + "/checkpoint.pt --episodes 4 --seed " + report["seed"].dump() + " --json");
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const nlohmann::json j = nlohmann::json::parse(e.out);
  for (const char* field : {"return_mean", "return_min", "return_max", "return_variance", "length_mean"}) {
    EXPECT_EQ(j[field], report[field]) << field;
  }
  EXPECT_EQ(j["length_mean"], 200.0);
  EXPECT_EQ(j["timeout_rate"], 1.0);
  EXPECT_FALSE(j.contains("closest_approach"));

  // Random torques: the baseline a learning pendulum leaves far behind (about -1,200).
  const Result random = RunDesac("env --env pendulum --policy random --episodes 200 --json");
  ASSERT_EQ(random.exit_code, 0) << random.err;
  EXPECT_LT(nlohmann::json::parse(random.out)["return_mean"].get<double>(), -900);

  const Result c = RunDesac("compare --arm A " + a + "/checkpoint.pt --arm B " + b + "/checkpoint.pt --episodes 3");
  ASSERT_EQ(c.exit_code, 0) << c.err;
  EXPECT_NE(c.out.find("mean return, mean over seeds"), std::string::npos) << c.out;
  EXPECT_EQ(c.out.find("detection"), std::string::npos) << c.out;
  EXPECT_EQ(c.out.find("closest"), std::string::npos) << c.out;

  for (const std::string& refused : std::vector<std::string>{
           "eval --checkpoint " + a + "/checkpoint.pt --detection-scale 4",
           "plot trajectories --checkpoint " + a + "/checkpoint.pt --out " + a + "/paths.png",
           "train --env pendulum --preset fast --out " + a + "x",
           "train --env pendulum --turn-rate-deg 2 --out " + a + "x", "actor --env pendulum --turn-rate-deg 2",
           "replay --env pendulum --preset paper", "env --env pendulum --heading 10"}) {
    const Result r = RunDesac(refused);
    EXPECT_NE(r.exit_code, 0) << refused;
    EXPECT_EQ(CountLines(r.err), 1) << refused << "\n" << r.err;
    EXPECT_NE(r.err.find("radar"), std::string::npos) << refused << "\n" << r.err;
  }
}

// A server whose port is taken says so in one line; gRPC's own error line
// about it is a debug line, on stdout with the other logs.
TEST(DesacCli, AServerOnATakenPortSaysSoInOneLine) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t size = sizeof(a);
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), size), 0);
  ASSERT_EQ(listen(fd, 1), 0);
  ASSERT_EQ(getsockname(fd, reinterpret_cast<sockaddr*>(&a), &size), 0);
  const std::string address = "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
  const Result r = RunDesac("replay --listen " + address);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err, "desac replay: error: replay server: cannot listen on " + address + "\n");
  EXPECT_EQ(r.out.find("grpc "), std::string::npos) << r.out;
  const Result debug = RunDesac("replay --listen " + address + " --log-level debug");
  EXPECT_EQ(debug.err, r.err);
  EXPECT_NE(debug.out.find("[debug] grpc "), std::string::npos) << debug.out;
  EXPECT_NE(debug.out.find("Address already in use"), std::string::npos) << debug.out;
  close(fd);
}

// Four different checkpoints, two per arm: each arm's per-seed values are
// desac eval's of its checkpoints, the estimate is B's mean minus A's, and p
// is the share of the six 2-against-2 splits of the four values whose
// difference is at least as large, counted here.
TEST(DesacCli, CompareOfFourCheckpointsIsTheirEvalsAndTheHandCountOfSplits) {
  const std::string m = std::string(DESAC_SOURCE_DIR) + "/models/";
  const std::vector<std::string> a = {m + "sac-paper-seed1.pt", m + "sac-paper-seed2.pt"};
  const std::vector<std::string> b = {m + "desac-paper-seed1.pt", m + "desac-fast-seed1.pt"};
  const Result c =
      RunDesac("compare --arm A " + a[0] + " " + a[1] + " --arm B " + b[0] + " " + b[1] + " --episodes 20 --json");
  ASSERT_EQ(c.exit_code, 0) << c.err;
  const nlohmann::json cj = nlohmann::json::parse(c.out);
  std::vector<double> returns, closest;  // A's two, then B's two
  for (const std::string& checkpoint : {a[0], a[1], b[0], b[1]}) {
    const Result e = RunDesac("eval --checkpoint " + checkpoint + " --episodes 20 --json");
    ASSERT_EQ(e.exit_code, 0) << e.err;
    const nlohmann::json j = nlohmann::json::parse(e.out);
    returns.push_back(j["return_mean"].get<double>());
    closest.push_back(j["closest_approach"]["mean"].get<double>());
  }
  const auto split_p = [](const std::vector<double>& v) {
    const double observed = std::fabs((v[2] + v[3]) / 2 - (v[0] + v[1]) / 2);
    int as_large = 0;
    for (int i = 0; i < 4; ++i) {
      for (int j = i + 1; j < 4; ++j) {
        double in = 0, out = 0;
        for (int k = 0; k < 4; ++k) (k == i || k == j ? in : out) += v[k] / 2;
        as_large += std::fabs(in - out) >= observed - 1e-12;
      }
    }
    return as_large / 6.0;
  };
  ASSERT_EQ(cj["pairs"].size(), 1u);
  EXPECT_EQ((std::pair{cj["pairs"][0]["first"], cj["pairs"][0]["second"]}),
            (std::pair{nlohmann::json("B"), nlohmann::json("A")}));
  for (const auto& [measure, per_seed_key, values] :
       {std::tuple{"mean_return", "mean_return_per_seed", returns},
        std::tuple{"closest_approach_mean", "closest_approach_mean_per_seed", closest}}) {
    SCOPED_TRACE(measure);
    EXPECT_EQ(cj["arms"][0][per_seed_key], nlohmann::json({values[0], values[1]}));
    EXPECT_EQ(cj["arms"][1][per_seed_key], nlohmann::json({values[2], values[3]}));
    const nlohmann::json& d = cj["pairs"][0][measure];
    EXPECT_NEAR(d["estimate"].get<double>(), (values[2] + values[3]) / 2 - (values[0] + values[1]) / 2, 1e-12);
    EXPECT_EQ(d["permutation_splits"], 6);
    EXPECT_NEAR(d["permutation_p"].get<double>(), split_p(values), 1e-12);
  }
  // Not the trivial case of equal arms: here the observed split and its mirror
  // are the two most extreme, p = 2/6.
  EXPECT_NEAR(cj["pairs"][0]["closest_approach_mean"]["permutation_p"].get<double>(), 1.0 / 3, 1e-12);

  // --stochastic flies each checkpoint as `eval --stochastic` does (same episodes, same draws).
  const Result sc = RunDesac("compare --arm A " + a[0] + " " + a[1] + " --arm B " + b[0] + " " + b[1] +
                             " --episodes 20 --stochastic --json");
  ASSERT_EQ(sc.exit_code, 0) << sc.err;
  const nlohmann::json sj = nlohmann::json::parse(sc.out);
  EXPECT_EQ(sj["stochastic"], true);
  const Result se = RunDesac("eval --checkpoint " + b[1] + " --episodes 20 --stochastic --json");
  ASSERT_EQ(se.exit_code, 0) << se.err;
  const double stochastic_return = nlohmann::json::parse(se.out)["return_mean"].get<double>();
  EXPECT_EQ(sj["arms"][1]["mean_return_per_seed"][1].get<double>(), stochastic_return);
  EXPECT_NE(stochastic_return, returns[3]);  // not the deterministic policy's
}

TEST(DesacCli, TrainStopsCleanlyOnSignalsResumesAndEvaluates) {
  const std::string dir = ::testing::TempDir() + "cli_train_signal";
  std::filesystem::remove_all(dir);
  const std::string config = ::testing::TempDir() + "cli_train_config.json";
  std::ofstream(config) << R"({"updates": 100000000, "warmup_steps": 300, "min_replay_size": 300,
      "log_every": 20, "learner": {"batch_size": 32, "quantiles": 8, "target_quantiles": 8, "hidden": 16}})";
  {
    Child train({"train", "--config", config, "--out", dir, "--envs", "8"}, dir + ".log");
    ASSERT_TRUE(WaitForRows(dir + "/metrics.jsonl", 1, std::chrono::seconds(120)));
    train.Signal(SIGINT);
    EXPECT_EQ(train.Wait(std::chrono::seconds(60)), 0);
  }
  ASSERT_TRUE(std::filesystem::exists(dir + "/checkpoint.pt"));
  const int rows = MetricsRows(dir + "/metrics.jsonl");
  {  // A new run on the same --out is refused in one line and changes nothing.
    const auto bytes = [&] { return testing::ReadFile(dir + "/checkpoint.pt"); };
    const std::string checkpoint = bytes();
    const Result again = RunDesac("train --config " + config + " --out " + dir);
    EXPECT_EQ(bytes(), checkpoint);
    EXPECT_EQ(again.exit_code, 1) << again.err;
    EXPECT_EQ(CountLines(again.err), 1) << again.err;
    EXPECT_NE(again.err.find("already holds a run"), std::string::npos) << again.err;
    EXPECT_EQ(MetricsRows(dir + "/metrics.jsonl"), rows);
  }
  {  // --resume-if-exists continues it, as a restarted container does.
    Child resumed({"train", "--config", config, "--out", dir, "--resume-if-exists"}, dir + ".resume.log");
    ASSERT_TRUE(WaitForRows(dir + "/metrics.jsonl", rows + 1, std::chrono::seconds(120)));
    resumed.Signal(SIGTERM);
    EXPECT_EQ(resumed.Wait(std::chrono::seconds(60)), 0);
  }
  std::ifstream in(dir + "/metrics.jsonl");
  std::vector<nlohmann::json> all;
  for (std::string line; std::getline(in, line);) all.push_back(nlohmann::json::parse(line));
  ASSERT_GT(all.size(), static_cast<size_t>(rows));
  EXPECT_GT(all[rows]["update"].get<int64_t>(), all[rows - 1]["update"].get<int64_t>());
  EXPECT_GE(all[rows]["env_steps"].get<int64_t>(), all[rows - 1]["env_steps"].get<int64_t>());

  const Result r = RunDesac("eval --checkpoint " + dir + "/checkpoint.pt --episodes 20 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  std::set<std::string> keys;
  for (const auto& [key, value] : j.items()) keys.insert(key);
  EXPECT_EQ(keys,
            (std::set<std::string>{"episodes", "detected", "return_min", "return_mean", "return_max", "return_variance",
                                   "detection_probability", "detection_ci95", "target_rate", "timeout_rate",
                                   "length_mean", "closest_approach", "epistemic_mean", "aleatoric_mean"}));
  EXPECT_EQ(j["detection_ci95"].size(), 2u);
  EXPECT_TRUE(j["epistemic_mean"].is_number());

  // The same checkpoint as both methods, on the same episodes: per-seed values
  // are eval's, and the seed-level difference is exactly 0 (every split of
  // four equal values is as extreme: p = 1).
  const std::string ckpt = dir + "/checkpoint.pt";
  const Result c =
      RunDesac("compare --arm A " + ckpt + " " + ckpt + " --arm B " + ckpt + " " + ckpt + " --episodes 20 --json");
  ASSERT_EQ(c.exit_code, 0) << c.err;
  const nlohmann::json cj = nlohmann::json::parse(c.out);
  ASSERT_EQ(cj["arms"].size(), 2u);
  EXPECT_EQ(cj["arms"][0]["detection_per_seed"][0].get<double>(), j["detection_probability"].get<double>());
  EXPECT_EQ(cj["arms"][0]["detection_per_seed"].size(), 2u);
  EXPECT_EQ(cj["arms"][1]["mean_return_per_seed"][0].get<double>(), j["return_mean"].get<double>());
  EXPECT_EQ(cj["arms"][1]["closest_approach_mean_per_seed"][0].get<double>(),
            j["closest_approach"]["mean"].get<double>());
  ASSERT_EQ(cj["pairs"].size(), 1u);
  const nlohmann::json& d = cj["pairs"][0]["detection"];
  EXPECT_EQ(cj["pairs"][0]["first"], "B");
  EXPECT_EQ(d["estimate"], 0.0);
  EXPECT_EQ(d["bootstrap_ci95"], nlohmann::json::array({0.0, 0.0}));
  EXPECT_EQ(d["permutation_p"], 1.0);
  EXPECT_EQ(d["permutation_splits"], 6);
  EXPECT_EQ(d["holm_p"], 1.0);
  EXPECT_EQ(d["probability_of_improvement"], 0.5);
  EXPECT_EQ(d["detectable_80"], 0.0);  // no spread on either side
  EXPECT_NE(d["verdict"].get<std::string>().find("no difference"), std::string::npos);
  EXPECT_EQ(cj["environment"]["time_limit"], 500);

  // Three arms against one: two pairs, Holm over two; one seed of X: no verdict.
  const Result one = RunDesac("compare --arm A " + ckpt + " " + ckpt + " --arm X " + ckpt + " --arm C " + ckpt + " " +
                              ckpt + " --against A --episodes 20");
  ASSERT_EQ(one.exit_code, 0) << one.err;
  EXPECT_NE(one.out.find("| A (2 seeds) | X (1 seed) | C (2 seeds) |"), std::string::npos) << one.out;
  EXPECT_NE(one.out.find("the 2 pairs of this call"), std::string::npos) << one.out;
  EXPECT_NE(one.out.find("| A - X | +0.000 |"), std::string::npos) << one.out;
  EXPECT_NE(one.out.find("no seed-level verdict: one seed of X"), std::string::npos) << one.out;
  EXPECT_EQ(one.out.find("| X - C |"), std::string::npos) << one.out;
}

}  // namespace
}  // namespace desac
