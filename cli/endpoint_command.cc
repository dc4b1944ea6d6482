// `desac endpoint`: a learning-curve study's endpoint from its collected file
// (scripts/curves.sh collect): per-seed values over a window of updates,
// the seed-level tests of one arm against the others, and optionally a
// figure of every arm's mean curve.
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>

#include "cli/command.h"
#include "cli/gnuplot.h"
#include "eval/learning_curves.h"
#include "fmt/format.h"

namespace desac::cli {
namespace {

struct EndpointFlags {
  std::string file;
  eval::EndpointOptions endpoint;
  std::string figure;
  bool json = false;
};

// Both policies' mean curves of the measure, the endpoint's window shaded.
absl::Status Figure(const std::vector<eval::CurveRun>& runs, const EndpointFlags& f) {
  const std::string data = f.figure + ".dat";
  std::ostringstream dat;
  std::string panels;
  int block = 0;
  for (const char* policy : {"deterministic", "stochastic"}) {
    absl::StatusOr<eval::CurveMeans> means = eval::MeanCurves(runs, policy, f.endpoint.measure);
    if (!means.ok()) return means.status();
    std::string plots;
    for (size_t a = 0; a < means->arms.size(); ++a, ++block) {
      for (size_t u = 0; u < means->updates.size(); ++u) dat << means->updates[u] << " " << means->means[a][u] << "\n";
      dat << "\n\n";
      plots += fmt::format("{}'{}' index {} using 1:2 with linespoints lw 2 pt 7 ps 0.6 title '{}'",
                           plots.empty() ? "" : ", ", data, block, means->arms[a]);
    }
    panels += fmt::format(
        "set title '{} policy: mean over seeds'\n"
        "set object 1 rect from {},graph 0 to {},graph 1 behind fc rgb '#eeeeee' fs solid noborder\n"
        "plot {}\n",
        policy, f.endpoint.from, f.endpoint.to, plots);
  }
  std::ofstream(data) << dat.str();
  return Draw(f.figure,
              fmt::format("set termoption noenhanced\nset multiplot layout 1,2\nset key top right\nset grid\n"
                          "set xlabel 'update (shaded: the endpoint window)'\n"
                          "set ylabel '{}'\n{}unset multiplot\n",
                          f.endpoint.measure, panels),
              1400, 560);
}

int Run(const EndpointFlags& f) {
  absl::StatusOr<std::vector<eval::CurveRun>> runs = eval::ReadCurves(f.file);
  if (!runs.ok()) return ReportError("endpoint", runs.status());
  absl::StatusOr<eval::EndpointReport> report = eval::Endpoint(*runs, f.endpoint);
  if (!report.ok()) return ReportError("endpoint", report.status());
  if (!f.figure.empty()) {
    if (auto s = Figure(*runs, f); !s.ok()) return ReportError("endpoint", s);
  }
  if (f.json) {
    nlohmann::json j = eval::EndpointJson(*report);
    j["file"] = f.file;
    std::cout << j.dump() << "\n";
  } else {
    std::cout << fmt::format("{} ({} runs)\n\n", f.file, runs->size()) << eval::EndpointMarkdown(*report);
  }
  return kExitOk;
}

}  // namespace

Subcommand AddEndpointCommand(CLI::App& parent) {
  auto f = std::make_shared<EndpointFlags>();
  CLI::App* app = parent.add_subcommand(
      "endpoint", "A learning-curve study's endpoint: per-seed means over a window of checkpoints, arms compared");
  app->add_option("file", f->file, "The collected runs (docs/results/curves/SETTING.json)")->required();
  app->add_option("--from", f->endpoint.from, "First update of the window")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app->add_option("--to", f->endpoint.to, "Last update of the window")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app->add_option("--policy", f->endpoint.policy, "How the checkpoints flew")
      ->check(CLI::IsMember({"deterministic", "stochastic"}))
      ->capture_default_str();
  app->add_option("--measure", f->endpoint.measure, "What a seed's value is the mean of")
      ->check(CLI::IsMember({"detection_probability", "return_mean", "timeout_rate"}))
      ->capture_default_str();
  app->add_option("--against", f->endpoint.against, "The arm every other is compared with")->capture_default_str();
  app->add_option("--alpha", f->endpoint.alpha, "Family-wise level, Holm over the comparisons")
      ->check(CLI::Range(1e-6, 0.5))
      ->capture_default_str();
  app->add_option("--power", f->endpoint.power, "Power of the minimum detectable differences")
      ->check(CLI::Range(0.5, 0.999))
      ->capture_default_str();
  app->add_option("--figure", f->figure, "Also draw every arm's mean curve, both policies, into this PNG");
  app->add_flag("--json", f->json, "Print JSON instead of Markdown");
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
