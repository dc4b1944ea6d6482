#include "rpc/dashboard.h"

#include <httplib.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <utility>
#include <vector>

#include "fmt/format.h"
#include "nlohmann/json.hpp"
#include "rpc/http_server.h"

namespace desac::rpc {
namespace {

namespace fs = std::filesystem;

constexpr int64_t kDefaultMaxPoints = 2000;

// A field list's fields as a JSON object, in the list's order (as `desac
// status` prints them): `fields(f)` calls f(name, field) for each.
template <typename Fields>
nlohmann::ordered_json FieldsJson(Fields&& fields) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  fields([&](const char* name, const auto& field) { j[name] = field; });
  return j;
}

template <typename Json>
void Reply(httplib::Response& response, int code, const Json& body) {
  response.status = code;
  response.set_content(body.dump(), "application/json");
}

void Refuse(httplib::Response& response, int code, const std::string& why) {
  Reply(response, code, nlohmann::json{{"error", why}});
}

// A non-negative integer query parameter, or `fallback` when absent.
absl::StatusOr<int64_t> Count(const httplib::Request& request, const char* name, int64_t fallback) {
  if (!request.has_param(name)) return fallback;
  const std::string text = request.get_param_value(name);
  int64_t value = 0;
  size_t used = 0;
  try {
    value = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size() || value < 0) {
    return absl::InvalidArgumentError(fmt::format("{} must be a whole number >= 0, got '{}'", name, text));
  }
  return value;
}

}  // namespace

absl::StatusOr<MetricsPage> ReadMetricsPage(const std::string& metrics_jsonl, int64_t after, int64_t max_points) {
  std::ifstream in(metrics_jsonl);
  if (!in) return absl::NotFoundError(fmt::format("cannot read {}", metrics_jsonl));
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line.back() == '}') lines.push_back(std::move(line));  // a row still being written is not one
  }
  MetricsPage page;
  page.total = static_cast<int64_t>(lines.size());
  const int64_t first = std::min(after, page.total);
  const int64_t count = page.total - first;
  if (max_points > 0 && count > max_points) page.stride = (count + max_points - 1) / max_points;
  std::string out = "[";
  int64_t training = 0;
  for (int64_t i = first; i < page.total; ++i) {
    const std::string& row = lines[i];
    const bool eval = row.find("\"kind\":\"eval\"") != std::string::npos;
    const bool keep = eval || i == page.total - 1 || training++ % page.stride == 0;
    if (!keep) continue;
    if (out.size() > 1) out += ',';
    out += row;
  }
  out += ']';
  page.rows = std::move(out);
  return page;
}

struct Dashboard::Impl {
  DashboardOptions options;
  std::optional<LiveRun> live;
  std::string live_name;
  std::string expected;              // "Bearer TOKEN", or "" for no check
  std::unique_ptr<HttpServer> http;  // last: it stops before what it reads goes

  bool Admitted(const httplib::Request& request) const {
    if (expected.empty()) return true;
    if (request.get_header_value("Authorization") == expected) return true;
    return request.has_param("token") && "Bearer " + request.get_param_value("token") == expected;
  }

  // The run's folder: the live one, or one under runs_dir; "" if unknown.
  std::string RunDir(const std::string& name) const {
    if (live && (name.empty() || name == live_name)) return live->dir;
    if (options.runs_dir.empty() || name.empty() || name.find('/') != std::string::npos || name == "..") return "";
    const fs::path dir = fs::path(options.runs_dir) / name;
    return fs::exists(dir / "metrics.jsonl") ? dir.string() : "";
  }

  nlohmann::json Runs() const {
    nlohmann::json runs = nlohmann::json::array();
    if (live) runs.push_back({{"name", live_name}, {"live", true}});
    if (!options.runs_dir.empty()) {
      std::vector<std::string> names;
      std::error_code error;
      for (const fs::directory_entry& e : fs::directory_iterator(options.runs_dir, error)) {
        if (e.is_directory() && fs::exists(e.path() / "metrics.jsonl")) names.push_back(e.path().filename().string());
      }
      std::sort(names.begin(), names.end());
      for (const std::string& n : names) {
        if (!live || n != live_name) runs.push_back({{"name", n}, {"live", false}});
      }
    }
    return {{"runs", runs}};
  }

  void Routes(httplib::Server& s) {
    s.set_pre_routing_handler([this](const httplib::Request& request, httplib::Response& response) {
      if (Admitted(request)) return httplib::Server::HandlerResponse::Unhandled;
      Refuse(response, 401, "missing or wrong token: send Authorization: Bearer TOKEN, or open /?token=TOKEN");
      return httplib::Server::HandlerResponse::Handled;
    });
    s.Get("/", [](const httplib::Request&, httplib::Response& response) {
      response.set_content(kDashboardPage, "text/html; charset=utf-8");
    });
    s.Get("/api/runs", [this](const httplib::Request&, httplib::Response& response) { Reply(response, 200, Runs()); });
    s.Get("/api/status", [this](const httplib::Request& request, httplib::Response& response) {
      const std::string name = request.get_param_value("run");
      if (!live || !(name.empty() || name == live_name)) {
        if (RunDir(name).empty()) return Refuse(response, 404, fmt::format("no run '{}' here", name));
        return Reply(response, 200, nlohmann::json{{"run", name}, {"live", false}});
      }
      const job::TrainStatus status = live->status();
      nlohmann::ordered_json body = {{"run", live_name},
                                     {"live", true},
                                     {"learner", FieldsJson([&](auto&& f) { job::ForEachStatusField(status, f); })}};
      if (live->replay) {
        const replay::ReplayInfo info = live->replay();
        body["replay"] = FieldsJson([&](auto&& f) { replay::ForEachReplayInfoField(info, f); });
      }
      if (live->actors) {
        body["actors"] = nlohmann::ordered_json::array();
        for (const job::ActorActivity& a : live->actors()) {
          body["actors"].push_back(FieldsJson([&](auto&& f) { job::ForEachActorActivityField(a, f); }));
        }
      }
      Reply(response, 200, body);
    });
    s.Get("/api/metrics", [this](const httplib::Request& request, httplib::Response& response) {
      const std::string name = request.get_param_value("run");
      const std::string dir = RunDir(name);
      if (dir.empty()) return Refuse(response, 404, fmt::format("no run '{}' here", name));
      const absl::StatusOr<int64_t> after = Count(request, "after", 0);
      const absl::StatusOr<int64_t> max_points = Count(request, "max_points", kDefaultMaxPoints);
      if (!after.ok() || !max_points.ok()) {
        return Refuse(response, 400, std::string((after.ok() ? max_points : after).status().message()));
      }
      absl::StatusOr<MetricsPage> page =
          ReadMetricsPage((fs::path(dir) / "metrics.jsonl").string(), *after, *max_points);
      if (!page.ok()) {  // a live run before its first row
        if (live && dir == live->dir) page = MetricsPage{};
        if (!page.ok()) return Refuse(response, 404, std::string(page.status().message()));
      }
      response.set_content(fmt::format(R"({{"run":{},"after":{},"total":{},"stride":{},"rows":{}}})",
                                       nlohmann::json(name.empty() && live ? live_name : name).dump(), *after,
                                       page->total, page->stride, page->rows.empty() ? "[]" : page->rows),
                           "application/json");
    });
    s.Get(R"(/api/figures/(trajectories|uncertainty))",
          [this](const httplib::Request& request, httplib::Response& response) {
            const std::string dir = RunDir(request.get_param_value("run"));
            if (dir.empty() || !options.figures) return Refuse(response, 404, "no figures for this run");
            const absl::StatusOr<std::string> figure = options.figures(dir, request.matches[1]);
            if (absl::IsNotFound(figure.status())) return Refuse(response, 404, std::string(figure.status().message()));
            if (!figure.ok()) return Refuse(response, 422, std::string(figure.status().message()));
            response.set_content(*figure, "application/json");
          });
    s.Get("/api/figures/eval", [this](const httplib::Request& request, httplib::Response& response) {
      const std::string dir = RunDir(request.get_param_value("run"));
      std::ifstream in(fs::path(dir) / "eval.json");
      if (dir.empty() || !in) return Refuse(response, 404, "no eval.json for this run yet");
      std::stringstream text;
      text << in.rdbuf();
      response.set_content(text.str(), "application/json");
    });
  }
};

absl::StatusOr<std::unique_ptr<Dashboard>> Dashboard::Start(const DashboardOptions& options,
                                                            std::optional<LiveRun> live) {
  if (auto s = CheckListenAllowed("dashboard", options.listen, options.security); !s.ok()) return s;
  if (!options.runs_dir.empty() && !fs::is_directory(options.runs_dir)) {
    return absl::InvalidArgumentError(fmt::format("dashboard: --runs '{}' is not a folder", options.runs_dir));
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->live = std::move(live);
  if (impl->live) {
    fs::path dir = fs::path(impl->live->dir).lexically_normal();
    if (dir.filename().empty()) dir = dir.parent_path();  // "runs/x/"
    impl->live_name = dir.filename().empty() ? "live" : dir.filename().string();
  }
  impl->expected = options.security.token.empty() ? "" : "Bearer " + options.security.token;
  Impl* self = impl.get();
  absl::StatusOr<std::unique_ptr<HttpServer>> http =
      HttpServer::Start("dashboard", options.listen, [self](httplib::Server& s) { self->Routes(s); });
  if (!http.ok()) return http.status();
  impl->http = std::move(*http);
  return std::unique_ptr<Dashboard>(new Dashboard(std::move(impl)));
}

Dashboard::Dashboard(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Dashboard::~Dashboard() { impl_->http.reset(); }

int Dashboard::port() const { return impl_->http->port(); }

}  // namespace desac::rpc
