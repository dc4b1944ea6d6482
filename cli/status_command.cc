// `desac status`: what a learner (and, with --replay, a replay server) is
// doing: every status field, as aligned text or as JSON.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <iostream>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "cli/command.h"
#include "cli/security_flags.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"
#include "rpc/clients.h"

namespace desac::cli {
namespace {

struct StatusFlags {
  std::string learner = "127.0.0.1:50052";
  std::string replay;  // empty: the learner only
  bool json = false;
  int timeout_ms = 5000;
  SecurityFlags security;
};

// One line per field, in the field list's order, so that a new status or
// replay field shows up here without touching this file.
template <typename Fields>
void PrintFields(const std::string& heading, const Fields& fields) {
  std::vector<std::pair<std::string, std::string>> rows;
  size_t width = 0;
  fields([&](const char* name, const auto& value) {
    using T = std::decay_t<decltype(value)>;
    std::string text;
    if constexpr (std::is_same_v<T, bool>) {
      text = value ? "yes" : "no";
    } else if constexpr (std::is_floating_point_v<T>) {
      const bool whole = std::abs(value) < 1e15 && value == std::floor(value);
      text = whole ? fmt::format("{:.0f}", value) : fmt::format("{:.6g}", value);
    } else {
      text = fmt::format("{}", value);
    }
    rows.emplace_back(name, std::move(text));
    width = std::max(width, rows.back().first.size());
  });
  std::cout << heading << "\n";
  for (const auto& [name, text] : rows) std::cout << fmt::format("  {:<{}}  {}\n", name, width, text);
}

void PrintSummary(const std::string& address, const job::TrainStatus& s) {
  PrintFields(fmt::format("learner {}", address), [&](auto&& f) { job::ForEachStatusField(s, f); });
}

nlohmann::json ReplayJson(const replay::ReplayInfo& info) {
  nlohmann::json j = nlohmann::json::object();
  replay::ForEachReplayInfoField(info, [&](const char* name, const auto& field) { j[name] = field; });
  return j;
}

void PrintReplay(const std::string& address, const replay::ReplayInfo& i) {
  PrintFields(fmt::format("replay {}", address), [&](auto&& f) { replay::ForEachReplayInfoField(i, f); });
}

// `ask_learner`: --learner was given, or --replay was not.
int Run(const StatusFlags& f, bool ask_learner) {
  const std::chrono::milliseconds timeout(f.timeout_ms);
  const absl::StatusOr<rpc::ClientSecurity> security = ClientSecurityOf(f.security);
  if (!security.ok()) return ReportError("status", security.status());
  std::optional<job::TrainStatus> status;
  if (ask_learner) {
    absl::StatusOr<job::TrainStatus> answer = rpc::LearnerClient(f.learner, *security).GetStatus(timeout);
    if (!answer.ok()) return ReportError("status", answer.status());
    status = *answer;
  }
  std::optional<replay::ReplayInfo> info;
  if (!f.replay.empty()) {
    absl::StatusOr<replay::ReplayInfo> answer = rpc::ReplayClient(f.replay, *security).Info(timeout);
    if (!answer.ok()) return ReportError("status", answer.status());
    info = *answer;
  }
  if (f.json) {
    nlohmann::json j;
    if (status && info) {
      j = {{"learner", *status}, {"replay", ReplayJson(*info)}};
    } else {
      j = status ? nlohmann::json(*status) : ReplayJson(*info);
    }
    std::cout << j.dump(2) << "\n";
    return kExitOk;
  }
  if (status) PrintSummary(f.learner, *status);
  if (info) PrintReplay(f.replay, *info);
  return kExitOk;
}

}  // namespace

Subcommand AddStatusCommand(CLI::App& parent) {
  auto f = std::make_shared<StatusFlags>();
  CLI::App* app = parent.add_subcommand(
      "status",
      "Ask a learner (LearnerService.GetStatus) and/or a replay server (ReplayService.Info) what it is doing");
  app->add_option("--learner", f->learner, "host:port of the learner (not asked when only --replay is given)")
      ->capture_default_str();
  app->add_option("--replay", f->replay, "host:port of a replay server to ask (ReplayService.Info)");
  app->add_flag("--json", f->json,
                "The status as JSON (the status fields as keys; with --learner and --replay, {\"learner\": ..., "
                "\"replay\": ...})");
  app->add_option("--timeout-ms", f->timeout_ms, "How long to wait for the answer")
      ->check(CLI::Range(1, 3'600'000))
      ->capture_default_str();
  AddClientSecurityFlags(app, &f->security);
  return {app, [f, app] { return Run(*f, app->count("--learner") > 0 || f->replay.empty()); }};
}

}  // namespace desac::cli
