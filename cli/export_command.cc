// `desac export`: the policy of a checkpoint as a TorchScript file.
#include <iostream>
#include <memory>
#include <string>

#include "cli/command.h"
#include "fmt/format.h"
#include "model/agent.h"

namespace desac::cli {
namespace {

struct ExportFlags {
  std::string checkpoint;
  std::string out;
};

int Run(const ExportFlags& f) {
  absl::StatusOr<std::unique_ptr<model::Agent>> agent = model::Agent::Load(f.checkpoint, 1);
  if (!agent.ok()) return ReportError("export", agent.status());
  if (auto s = (*agent)->ExportTorchScript(f.out); !s.ok()) return ReportError("export", s);
  const model::NetworkOptions& n = (*agent)->options();
  std::cout << fmt::format(
      "wrote {}: obs [B, {}] -> tanh(mu) [B, {}]; in Python: torch.jit.load('{}')(torch.zeros(1, {}))\n", f.out,
      n.observation_size, n.action_size, f.out, n.observation_size);
  return kExitOk;
}

}  // namespace

Subcommand AddExportCommand(CLI::App& parent) {
  auto f = std::make_shared<ExportFlags>();
  CLI::App* app =
      parent.add_subcommand("export", "Write a checkpoint's deterministic policy as TorchScript (torch.jit.load)");
  app->add_option("--checkpoint", f->checkpoint, "Checkpoint file")->required()->check(CLI::ExistingFile);
  app->add_option("--out", f->out, "TorchScript file to write")->required();
  return {app, [f] { return Run(*f); }};
}

}  // namespace desac::cli
