// `desac permutation`: seed-level tests from per-seed values that are already
// known (a page's table, another tool's output): one arm against each other,
// the exact permutation test, Holm, and the minimum detectable difference.
#include <algorithm>
#include <cstdlib>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "cli/command.h"
#include "eval/learning_curves.h"
#include "fmt/format.h"

namespace desac::cli {
namespace {

struct PermutationFlags {
  std::vector<std::vector<std::string>> arms;  // each: label, values...
  std::string against;
  double alpha = 0.05;
  double power = 0.8;
  bool json = false;
};

int Run(const PermutationFlags& f) {
  if (f.arms.size() < 2) return ReportError("permutation", absl::InvalidArgumentError("give two --arm or more"));
  std::vector<eval::ArmValues> arms;
  for (const std::vector<std::string>& a : f.arms) {
    if (a.size() < 3) {
      return ReportError("permutation",
                         absl::InvalidArgumentError(fmt::format("--arm {} needs two values or more", a[0])));
    }
    std::vector<int64_t> seeds;
    std::vector<double> values;
    for (size_t k = 1; k < a.size(); ++k) {
      char* end = nullptr;
      const double v = std::strtod(a[k].c_str(), &end);
      if (end == a[k].c_str() || *end != '\0') {
        return ReportError("permutation",
                           absl::InvalidArgumentError(fmt::format("--arm {}: '{}' is not a number", a[0], a[k])));
      }
      seeds.push_back(static_cast<int64_t>(k));
      values.push_back(v);
    }
    for (const eval::ArmValues& other : arms) {
      if (other.arm == a[0]) {
        return ReportError("permutation", absl::InvalidArgumentError(fmt::format("two arms named '{}'", a[0])));
      }
    }
    arms.push_back(eval::MakeArmValues(a[0], std::move(seeds), std::move(values)));
  }
  if (!f.against.empty()) {
    auto it = std::find_if(arms.begin(), arms.end(), [&](const eval::ArmValues& a) { return a.arm == f.against; });
    if (it == arms.end()) {
      return ReportError("permutation", absl::InvalidArgumentError(fmt::format("no arm '{}'", f.against)));
    }
    std::rotate(arms.begin(), it, it + 1);
  }
  const std::vector<eval::SeedComparison> comparisons = eval::CompareSeeds(arms, f.alpha, f.power);
  if (f.json) {
    std::cout << eval::ComparisonsJson(arms, comparisons).dump() << "\n";
    return kExitOk;
  }
  std::string out = "| arm | seeds | mean | sd |\n| --- | --- | --- | --- |\n";
  for (const eval::ArmValues& a : arms) {
    out += fmt::format("| {} | {} | {:.4g} | {:.4g} |\n", a.arm, a.values.size(), a.mean, a.sd);
  }
  std::cout << out << "\n" << eval::ComparisonsMarkdown(arms, comparisons, f.alpha, f.power);
  return kExitOk;
}

}  // namespace

Subcommand AddPermutationCommand(CLI::App& parent) {
  auto f = std::make_shared<PermutationFlags>();
  CLI::App* app = parent.add_subcommand(
      "permutation", "Seed-level tests from known per-seed values: exact permutation p, Holm, detectable difference");
  app->add_option("--arm", f->arms, "LABEL VALUE... : one method's per-seed values (repeat, two arms or more)")
      ->expected(3, CLI::detail::expected_max_vector_size)
      ->required();
  app->add_option("--against", f->against, "The arm every other is compared with (default: the first)");
  app->add_option("--alpha", f->alpha, "Family-wise level, Holm over the comparisons")
      ->check(CLI::Range(1e-6, 0.5))
      ->capture_default_str();
  app->add_option("--power", f->power, "Power of the minimum detectable differences")
      ->check(CLI::Range(0.5, 0.999))
      ->capture_default_str();
  app->add_flag("--json", f->json, "Print JSON instead of Markdown");
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
