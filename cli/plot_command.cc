// `desac plot`: the paper's figures and training curves as PNG files, drawn by
// gnuplot from data files written beside them (so a figure can be redrawn).
#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <iostream>
#include <iterator>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "cli/gnuplot.h"
#include "eval/figures.h"
#include "fmt/format.h"
#include "job/periodic_eval.h"
#include "job/run_files.h"
#include "job/train_status.h"
#include "model/agent.h"
#include "nlohmann/json.hpp"

namespace desac::cli {
namespace {

struct PlotFlags {
  std::vector<std::string> checkpoints;
  std::vector<std::string> metrics;
  std::vector<std::string> labels;
  std::vector<double> headings = {-170, -140, -110, -80, -50, -20, 10, 40, 70, 100, 130, 160};
  std::string out;
  int nx = 91, ny = 81;
  float detection_scale = 1e-6f;
  float contour_scale = 9.0f;
};

// The radar as gnuplot objects: its position, and the circle where a step's
// detection probability exp(-d^2 / scale) is 1% at detection scale `scale`.
std::string RadarObjects(const env::RadarEnvOptions& env, float scale, const char* colour) {
  const double radius = std::sqrt(scale * std::log(100.0));
  return fmt::format(
      "set object 1 circle at {0},{1} size {2:.2f} front fs empty border lc rgb '{3}' lw 2\n"
      "set object 2 circle at {0},{1} size 0.5 fillstyle solid fc rgb '{3}' front\n"
      "set label 1 'radar: p_d = 1%/step at scale {4:g}' at {0},{5:.2f} center front tc rgb '{3}' font ',9'\n",
      env.radar_x, env.radar_y, radius, colour, scale, env.radar_y - radius - 1.2);
}

// Writes the paths to `data`, one gnuplot index each.
void WritePaths(const std::vector<std::vector<std::pair<float, float>>>& paths, std::ofstream& data) {
  for (const auto& path : paths) {
    for (const auto& [x, y] : path) data << x << " " << y << "\n";
    data << "\n\n";
  }
}

int Trajectories(const PlotFlags& f) {
  env::RadarEnvOptions env;
  const std::string data = f.out + ".dat";
  std::ofstream dat(data);
  std::string plots;
  std::vector<const char*> used;  // colours taken
  for (size_t c = 0; c < f.checkpoints.size(); ++c) {
    absl::StatusOr<std::unique_ptr<model::Agent>> agent = model::Agent::Load(f.checkpoints[c], 1);
    if (!agent.ok()) return ReportError("plot", agent.status());
    absl::StatusOr<env::RadarEnvOptions> trained = job::TrainedRadar(f.checkpoints[c]);
    if (!trained.ok()) return ReportError("plot", trained.status());
    env = *trained;
    env.detection_scale = f.detection_scale;
    const model::AlgoInfo& algo = model::Info((*agent)->options().algo);
    const bool sac = !algo.quantile_critics;
    std::string label = c < f.labels.size() ? f.labels[c] : std::string(algo.name);
    if (c >= f.labels.size()) std::transform(label.begin(), label.end(), label.begin(), ::toupper);
    absl::StatusOr<std::vector<std::vector<std::pair<float, float>>>> paths =
        eval::PolicyPaths(f.checkpoints[c], f.headings, env);
    if (!paths.ok()) return ReportError("plot", paths.status());
    WritePaths(*paths, dat);
    const size_t first = c * f.headings.size();
    // SAC orange and DESAC blue, as the paper draws them; a second checkpoint
    // of an algorithm already drawn takes the next unused colour.
    static const char* const kPalette[] = {"#ff7f0e", "#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#8c564b"};
    const char* colour = sac ? kPalette[0] : kPalette[1];
    for (size_t k = 0; std::find(used.begin(), used.end(), colour) != used.end() && k < std::size(kPalette); ++k) {
      colour = kPalette[k];
    }
    used.push_back(colour);
    plots += fmt::format(
        "{}for [i={}:{}] '{}' index i using 1:2 with lines lw 1.5 lc rgb '{}' notitle, "
        "NaN with lines lw 2 lc rgb '{}' title '{}'",
        plots.empty() ? "" : ", ", first, first + f.headings.size() - 1, data, colour, colour, label);
  }
  dat.close();
  const std::string radar_note =
      f.detection_scale < 1e-3f ? "radar off while flying, so whole paths show"
                                : fmt::format("radar on at scale {:g}: paths end where detected", f.detection_scale);
  const std::string body = fmt::format(
      "set title \"Flight paths of the deterministic policies from ({}, {}), {} start headings\\n{{/*0.8 {}}}\"\n"
      "set xlabel 'x (nmi east)'\nset ylabel 'y (nmi north)'\nset size ratio -1\n"
      "set xrange [-5:*]\nset yrange [*:*]\nset grid\nset key outside right top\n{}"
      "set object 3 circle at {},{} size 0.6 fillstyle solid fc rgb 'black' front\n"
      "set label 2 'start' at {},{} left offset 1,1 front\n"
      "set arrow from first 0,graph 0 to first 0,graph 1 nohead dt 2 lc rgb 'gray40'\n"
      "set label 3 'x = 0 (the goal)' at first 0,graph 0.97 left offset 0.5,0 tc rgb 'gray30' font ',9'\n"
      "plot {}\n",
      env.start_x, env.start_y, f.headings.size(), radar_note, RadarObjects(env, f.contour_scale, "red"), env.start_x,
      env.start_y, env.start_x, env.start_y, plots);
  if (auto s = Draw(f.out, body); !s.ok()) return ReportError("plot", s);
  return kExitOk;
}

int Uncertainty(const PlotFlags& f) {
  absl::StatusOr<env::RadarEnvOptions> trained = job::TrainedRadar(f.checkpoints.front());
  if (!trained.ok()) return ReportError("plot", trained.status());
  const env::RadarEnvOptions env = *trained;
  absl::StatusOr<eval::UncertaintyGrid> grid = eval::UncertaintyMap(f.checkpoints.front(), 0.0f, 45.0f, f.nx, -20.0f,
                                                                    20.0f, f.ny, static_cast<float>(-M_PI / 2), env);
  if (!grid.ok()) return ReportError("plot", grid.status());
  const std::string data = f.out + ".dat", paths_data = f.out + ".paths.dat";
  std::ofstream dat(data);
  for (size_t j = 0; j < grid->ys.size(); ++j) {
    for (size_t i = 0; i < grid->xs.size(); ++i) {
      const size_t k = j * grid->xs.size() + i;
      dat << grid->xs[i] << " " << grid->ys[j] << " " << grid->epistemic[k] << " " << grid->aleatoric[k] << "\n";
    }
    dat << "\n";
  }
  dat.close();
  // The same policy's flight paths (radar off), over the maps.
  env::RadarEnvOptions flying = env;
  flying.detection_scale = f.detection_scale;
  absl::StatusOr<std::vector<std::vector<std::pair<float, float>>>> paths =
      eval::PolicyPaths(f.checkpoints.front(), f.headings, flying);
  if (!paths.ok()) return ReportError("plot", paths.status());
  std::ofstream paths_out(paths_data);
  WritePaths(*paths, paths_out);
  paths_out.close();
  const std::string panel =
      "set xlabel 'x (nmi)'\nset ylabel 'y (nmi)'\nset size ratio -1\nset xrange [0:45]\nset yrange [-20:20]\n"
      "set palette defined (0 '#2c7bb6', 0.5 '#ffffbf', 1 '#d7191c')\nset colorbox\n" +
      RadarObjects(env, f.contour_scale, "black");
  const std::string overlay = fmt::format(
      ", for [i=0:{}] '{}' index i using 1:2 with lines lw 1 lc rgb 'gray20' notitle", paths->size() - 1, paths_data);
  const std::string body = fmt::format(
      "set multiplot layout 1,2 title 'DESAC uncertainty at heading due west, a = pi(s); grey: its flight paths "
      "(radar off)'\n"
      "{0}set title 'epistemic u_e(s, pi(s))'\nset cblabel 'u_e'\nplot '{1}' using 1:2:3 with image notitle{2}\n"
      "set title 'aleatoric u_a(s, pi(s))'\nset cblabel 'u_a'\nplot '{1}' using 1:2:4 with image notitle{2}\n"
      "unset multiplot\n",
      panel, data, overlay);
  if (auto s = Draw(f.out, body, 1200, 560); !s.ok()) return ReportError("plot", s);
  return kExitOk;
}

// The training-row columns of the curves, in panel order after the update.
struct CurveColumn {
  const char* title;
  double (*value)(const job::TrainProgress&);
};
const CurveColumn kCurveColumns[] = {
    {"return (last 100 episodes)", [](const job::TrainProgress& p) { return p.recent_return; }},
    {"detection rate (last 100)", [](const job::TrainProgress& p) { return p.recent_detection_rate; }},
    {"alpha", [](const job::TrainProgress& p) { return p.last.alpha; }},
    {"critic loss", [](const job::TrainProgress& p) { return p.last.critic_loss; }},
    {"actor loss", [](const job::TrainProgress& p) { return p.last.actor_loss; }},
    {"epistemic u_e", [](const job::TrainProgress& p) { return p.last.epistemic_mean; }},
    {"aleatoric u_a", [](const job::TrainProgress& p) { return p.last.aleatoric_mean; }},
};

// A tick step of 1, 2 or 5 times a power of ten that puts at most five ticks
// on [0, span]: labels that do not run into each other.
double TickStep(double span) {
  double step = 1;
  while (step * 5 < span) {
    for (double m : {2.0, 2.5, 2.0}) {
      step *= m;
      if (step * 5 >= span) break;
    }
  }
  return step;
}

// One run's rows: training values by update (kCurveColumns' order) and its
// periodic evaluations (detection rate, its upper 95% bound, mean return).
struct RunRows {
  std::map<int64_t, std::vector<double>> train;
  std::map<int64_t, std::array<double, 3>> eval;
  bool has_uncertainty = false;  // SAC's rows carry zeros
};

// Runs sharing a --label are seeds of one method: drawn as their mean with a
// min-max band, over the updates every one of them logged.
struct Group {
  std::string label;
  std::vector<size_t> runs;
};

// Per update that every run has: update, then mean, min and max of each value.
template <typename Rows>
void WriteBand(const std::vector<const Rows*>& members, std::ostream& out) {
  for (const auto& [update, first] : *members.front()) {
    std::vector<const typename Rows::mapped_type*> at;
    for (const Rows* m : members) {
      const auto it = m->find(update);
      if (it == m->end()) break;
      at.push_back(&it->second);
    }
    if (at.size() != members.size()) continue;
    out << update;
    for (size_t c = 0; c < first.size(); ++c) {
      double sum = 0, lo = (*at[0])[c], hi = lo;
      for (const auto* v : at) {
        sum += (*v)[c];
        lo = std::min(lo, (*v)[c]);
        hi = std::max(hi, (*v)[c]);
      }
      out << " " << sum / static_cast<double>(at.size()) << " " << lo << " " << hi;
    }
    out << "\n";
  }
}

int Curves(const PlotFlags& f) {
  std::string arrows;
  int64_t last_update = 1;
  std::vector<RunRows> runs(f.metrics.size());
  bool any_eval = false;
  for (size_t m = 0; m < f.metrics.size(); ++m) {
    std::ifstream in(f.metrics[m]);
    if (!in) return ReportError("plot", absl::NotFoundError(fmt::format("cannot read '{}'", f.metrics[m])));
    double last_scale = -1;
    for (std::string line; std::getline(in, line);) {
      const nlohmann::json row = nlohmann::json::parse(line, nullptr, false);
      if (row.is_discarded()) continue;
      if (row.value("kind", "") == "eval") {
        absl::StatusOr<job::PeriodicEval> e = job::PeriodicEvalFromJson(row);
        if (!e.ok()) continue;
        any_eval = true;
        runs[m].eval[e->update] = {e->detection_rate, e->detection_upper95, e->return_mean};
        continue;
      }
      const job::TrainProgress p = job::ProgressFromMetricsRow(row);
      last_update = std::max(last_update, p.updates);
      std::vector<double>& values = runs[m].train[p.updates];
      values.clear();
      for (const CurveColumn& c : kCurveColumns) values.push_back(c.value(p));
      if (p.last.epistemic_mean > 0) runs[m].has_uncertainty = true;
      if (m == 0 && last_scale >= 0 && p.detection_scale != last_scale) {
        arrows +=
            fmt::format("set arrow from {},graph 0 to {},graph 1 nohead dt 2 lc rgb 'gray50'\n", p.updates, p.updates);
      }
      last_scale = p.detection_scale;
    }
  }
  std::vector<Group> groups;
  for (size_t m = 0; m < f.metrics.size(); ++m) {
    const std::string label = m < f.labels.size() ? f.labels[m] : f.metrics[m];
    auto it = std::find_if(groups.begin(), groups.end(), [&](const Group& g) { return g.label == label; });
    if (it == groups.end()) it = groups.insert(groups.end(), Group{label, {}});
    it->runs.push_back(m);
  }
  // A single run is a band of one: mean = min = max.
  std::vector<std::string> data, evals;
  std::vector<bool> has_uncertainty;
  for (size_t g = 0; g < groups.size(); ++g) {
    std::vector<const std::map<int64_t, std::vector<double>>*> train;
    std::vector<const std::map<int64_t, std::array<double, 3>>*> eval;
    bool uncertainty = true;
    for (size_t m : groups[g].runs) {
      train.push_back(&runs[m].train);
      eval.push_back(&runs[m].eval);
      uncertainty = uncertainty && runs[m].has_uncertainty;
    }
    data.push_back(fmt::format("{}.{}.dat", f.out, g));
    evals.push_back(fmt::format("{}.{}.eval.dat", f.out, g));
    std::ofstream dat(data.back()), eval_dat(evals.back());
    if (!train.front()->empty()) WriteBand(train, dat);
    if (!eval.front()->empty()) WriteBand(eval, eval_dat);
    has_uncertainty.push_back(uncertainty);
  }
  const auto title = [&](size_t g) {
    const size_t n = groups[g].runs.size();
    return n == 1 ? groups[g].label : fmt::format("{} (mean of {}; band: min-max)", groups[g].label, n);
  };
  // Band and mean of value column `c` (0-based) of a group's file.
  const auto band = [&](const std::string& file, int c, size_t g, bool with_title, const char* axes = "x1y1") {
    const int mean = 2 + 3 * c;
    std::string out;
    if (groups[g].runs.size() > 1) {
      out +=
          fmt::format("'{}' using 1:{}:{} axes {} with filledcurves fs transparent solid 0.2 noborder lc {} notitle, ",
                      file, mean + 1, mean + 2, axes, g + 1);
    }
    return out + fmt::format("'{}' using 1:{} axes {} with lines lw 1.5 lc {} {}", file, mean, axes, g + 1,
                             with_title ? fmt::format("title '{}'", title(g)) : std::string("notitle"));
  };
  // SAC's critic loss is a squared error, DESAC's a quantile loss: with both,
  // DESAC's goes on the right-hand axis.
  const bool split_critic_loss = std::count(has_uncertainty.begin(), has_uncertainty.end(), true) > 0 &&
                                 std::count(has_uncertainty.begin(), has_uncertainty.end(), false) > 0;
  constexpr int kCriticLoss = 3;
  std::string body =
      "set multiplot layout 3,3 title 'Training curves (dashed: curriculum switches)'\n"
      "set grid\nset key top left font ',8'\nset xlabel 'updates'\n"
      "set format x '%.0s%c'\n" +
      fmt::format("set xtics {}\n", TickStep(static_cast<double>(last_update))) + arrows;
  for (int c = 0; c < static_cast<int>(std::size(kCurveColumns)); ++c) {
    const bool log_y = c == 2 || c >= 5;
    const bool split = c == kCriticLoss && split_critic_loss;
    body += fmt::format("set title '{}'\n{}{}plot ",
                        split ? "critic loss (SAC: left axis, DESAC: right)" : kCurveColumns[c].title,
                        log_y ? "set logscale y\nset format y '%g'\n" : "unset logscale y\nset format y '% h'\n",
                        split ? "set ytics nomirror\nset y2tics\nset format y2 '% h'\n" : "");
    std::string lines;
    for (size_t g = 0; g < groups.size(); ++g) {
      if (c >= 5 && !has_uncertainty[g]) continue;  // u_e, u_a: only runs with quantile critics
      lines += (lines.empty() ? "" : ", ") + band(data[g], c, g, true, split && has_uncertainty[g] ? "x1y2" : "x1y1");
    }
    body += (lines.empty() ? "NaN title 'no quantile critics'" : lines) + "\n";
    if (split) body += "unset y2tics\nset ytics mirror\n";
  }
  // Periodic evaluations of the deterministic policy at the final radar, where the run made them.
  static const char* kEvalTitles[] = {"eval detection (deterministic; dashed: upper 95%)", "eval mean return"};
  for (int c = 0; any_eval && c < 2; ++c) {
    body += fmt::format("set title '{}'\nunset logscale y\nplot ", kEvalTitles[c]);
    for (size_t g = 0; g < groups.size(); ++g) {
      body += (g ? ", " : "") + band(evals[g], c == 0 ? 0 : 2, g, true);
      if (c == 0) body += fmt::format(", '{}' using 1:5 with lines dt 2 lc {} notitle", evals[g], g + 1);
    }
    body += "\n";
  }
  body += "unset multiplot\n";
  if (auto s = Draw(f.out, body); !s.ok()) return ReportError("plot", s);
  return kExitOk;
}

}  // namespace

Subcommand AddPlotCommand(CLI::App& parent) {
  auto f = std::make_shared<PlotFlags>();
  CLI::App* app = parent.add_subcommand("plot", "Figures as PNG files (gnuplot)");
  app->require_subcommand(1);
  CLI::App* paths = app->add_subcommand(
      "trajectories", "Figure 1: flight paths of SAC (orange) and DESAC (blue) from fixed start headings");
  paths->add_option("--checkpoint", f->checkpoints, "Checkpoint (repeat)")->required()->check(CLI::ExistingFile);
  paths->add_option("--label", f->labels, "Legend label per checkpoint (default SAC / DESAC)");

  paths
      ->add_option("--detection-scale", f->detection_scale,
                   "Radar scale while flying (default tiny: whole paths, no detection)")
      ->check(CLI::PositiveNumber);
  CLI::App* maps = app->add_subcommand(
      "uncertainty", "Figure 2: epistemic and aleatoric uncertainty over x in [0, 45], y in [-20, 20]");
  maps->add_option("--checkpoint", f->checkpoints, "DESAC checkpoint")
      ->required()
      ->check(CLI::ExistingFile)
      ->expected(1);
  maps->add_option("--nx", f->nx, "Grid points in x")->check(CLI::Range(2, 2000));
  maps->add_option("--ny", f->ny, "Grid points in y")->check(CLI::Range(2, 2000));
  for (CLI::App* sub : {paths, maps}) {
    sub->add_option("--headings", f->headings, "Start headings of the flight paths, degrees")->delimiter(',');
    sub->add_option("--contour-scale", f->contour_scale, "Detection scale of the radar circle drawn")
        ->check(CLI::PositiveNumber)
        ->capture_default_str();
  }
  CLI::App* curves = app->add_subcommand("curves", "Training curves from metrics.jsonl files");
  curves->add_option("--metrics", f->metrics, "metrics.jsonl of a run (repeat)")->required()->check(CLI::ExistingFile);
  curves->add_option("--label", f->labels,
                     "Legend label per run; runs with the same label are seeds of one method, drawn as their mean "
                     "with a min-max band");
  for (CLI::App* sub : {paths, maps, curves}) {
    sub->add_option("--out", f->out, "PNG file to write")->required();
  }
  return {app, [f, paths, maps] {
            if (paths->parsed()) return Trajectories(*f);
            if (maps->parsed()) return Uncertainty(*f);
            return Curves(*f);
          }};
}

}  // namespace desac::cli
