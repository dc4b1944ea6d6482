#include "learner/learner.h"

#include <malloc.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <mutex>
#include <sstream>

#include "common/durable_file.h"
#include "common/error_text.h"
#include "fmt/format.h"
#include "learner/critic_ensemble.h"
#include "learner/losses.h"
#include "learner/shard_pool.h"
#include "model/checkpoint_file.h"
#include "model/checkpoint_format.h"
#include "model/iqn_head.h"
#include "model/networks.h"
#include "nlohmann/json.hpp"

namespace desac::learner {

using internal::BatchTensors;
using model::internal::Actor;
using torch::Tensor;
namespace checkpoint = model::checkpoint;

namespace {

// The learner's own random stream, one per update (ALGORITHM.md "Sharding");
// each critic's is the ensemble's.
constexpr uint64_t kLearnerStream = 0x6c6561726e6572ULL;

BatchTensors ToTensors(const replay::Transitions& t) {
  const int64_t b = t.size();
  auto blob = [](const std::vector<float>& v, std::vector<int64_t> shape) {
    return torch::from_blob(const_cast<float*>(v.data()), shape, torch::kFloat32);
  };
  const Tensor terminated =
      torch::from_blob(const_cast<uint8_t*>(t.terminated.data()), {b, 1}, torch::kUInt8).to(torch::kFloat32);
  return {blob(t.observations, {b, t.observation_size}), blob(t.actions, {b, t.action_size}), blob(t.rewards, {b, 1}),
          blob(t.next_observations, {b, t.observation_size}), 1.0 - terminated};
}

// An update allocates and frees the same few-MiB tensors thousands of times a
// minute; glibc's default thresholds hand that memory back to the kernel each
// time, and the page faults to get it back cost a quarter of the update. Keep it.
void KeepFreedMemory() {
  static std::once_flag once;
  std::call_once(once, [] {
    mallopt(M_MMAP_THRESHOLD, 32 << 20);
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
  });
}

// Runs the caller's share of an update (actor, targets, temperature) on one
// torch thread, whatever the caller's setting, and restores it after.
class OneTorchThread {
 public:
  OneTorchThread() : saved_(at::get_num_threads()) { at::set_num_threads(1); }
  ~OneTorchThread() { at::set_num_threads(saved_); }
  OneTorchThread(const OneTorchThread&) = delete;
  OneTorchThread& operator=(const OneTorchThread&) = delete;

 private:
  int saved_;
};

std::vector<float> Flatten(const torch::nn::Module& m) {
  std::vector<float> out;
  for (const Tensor& p : m.parameters()) {
    const std::vector<float> v = internal::ToVector(p);
    out.insert(out.end(), v.begin(), v.end());
  }
  return out;
}

}  // namespace

struct Learner::Impl {
  LearnerOptions options;
  Actor actor{nullptr};
  std::unique_ptr<torch::optim::Adam> actor_optimizer;
  Tensor log_alpha;
  std::unique_ptr<torch::optim::Adam> alpha_optimizer;
  std::unique_ptr<ShardPool> pool;  // before critics, which run on it
  std::unique_ptr<internal::CriticEnsemble> critics;
  int64_t updates = 0;
  // policy version - updates: 0 in a fresh run, raised by RaiseVersionsAbove.
  int64_t version_base = 0;

  // ALGORITHM.md's steps in order, from this update's learner stream.
  // Fills `report`; "" if the update ran, else what was not finite (see Learner::Update).
  std::string Run(const BatchTensors& b, bool update_critics, at::Generator& generator, double alpha,
                  UpdateProbe* probe, UpdateReport* report);
  // Steps 6 (the actor's part) and 7, given the critics' term at a^; false,
  // with nothing changed, if the actor's gradient is not finite.
  bool UpdateActorAndAlpha(const model::internal::PolicySample& sample, const internal::ActorTerm& term, double alpha,
                           UpdateProbe* probe, UpdateReport* report);
  // "" if every weight is finite, else the first module that is not.
  std::string FirstNonFiniteModule() const;
};

std::string Learner::Impl::Run(const BatchTensors& b, bool update_critics, at::Generator& generator, double alpha,
                               UpdateProbe* probe, UpdateReport* report) {
  using internal::AllFinite;
  if (update_critics) {
    const internal::CriticTargets t = critics->Targets(b, actor, generator, alpha, probe);  // steps 1-4
    if (!AllFinite({t.y})) return "the target y (step 4); nothing changed";
    report->epistemic_mean = t.epistemic_mean;
    report->aleatoric_mean = t.aleatoric_mean;
    const std::optional<double> critic_loss = critics->Step(b, t.y, static_cast<uint64_t>(updates));  // step 5
    if (!critic_loss) return "a critic's loss or gradient (step 5); nothing changed";
    report->critic_loss = *critic_loss;
  }
  // The critics' step (finite) stays if the actor's part fails: undoing it
  // would mean copying every critic on every update.
  const char* kept = update_critics ? "; the critics' step was kept, the actor's, alpha's and the targets' skipped"
                                    : "; nothing changed";
  const model::internal::PolicySample sample = SamplePolicy(actor, b.obs, generator);
  const internal::ActorTerm term = critics->AtAction(b, sample.action, generator, probe);
  if (!AllFinite({sample.log_prob, term.q, term.dq_da})) return fmt::format("the actor's loss (step 6){}", kept);
  if (!UpdateActorAndAlpha(sample, term, alpha, probe, report)) {
    return fmt::format("the actor's gradient (step 6){}", kept);
  }
  if (update_critics) critics->SoftUpdateTargets();  // step 8
  return "";
}

std::string Learner::Impl::FirstNonFiniteModule() const {
  if (!internal::AllFinite(actor->parameters())) return "the actor";
  if (!internal::AllFinite({log_alpha})) return "log alpha";
  for (int i = 0; i < critics->size(); ++i) {
    for (bool target : {false, true}) {
      if (!internal::AllFinite(critics->critic(i, target).parameters())) {
        return fmt::format("{} {}", target ? "target critic" : "critic", i);
      }
    }
  }
  return "";
}

bool Learner::Impl::UpdateActorAndAlpha(const model::internal::PolicySample& sample, const internal::ActorTerm& term,
                                        double alpha, UpdateProbe* probe, UpdateReport* report) {
  const int batch = options.batch_size;
  // L_actor = mean_b (alpha log pi^ - Q(s, a^)): the Q part enters through its
  // gradient at a^, computed by the critics' workers.
  const Tensor entropy_term = (alpha * sample.log_prob).mean();
  actor_optimizer->zero_grad();
  torch::autograd::backward({entropy_term, sample.action}, {torch::ones_like(entropy_term), -term.dq_da / batch});
  if (probe) {
    probe->actor_noise = internal::ToVector(sample.noise);
    probe->actor_gradient.clear();
    for (const Tensor& p : actor->parameters()) {
      const std::vector<float> g = internal::ToVector(p.grad());
      probe->actor_gradient.insert(probe->actor_gradient.end(), g.begin(), g.end());
    }
  }
  if (!internal::AllFinite(internal::Gradients(*actor))) return false;
  actor_optimizer->step();

  const Tensor log_pi = sample.log_prob.detach();
  const Tensor alpha_loss = internal::AlphaLoss(log_alpha, log_pi, options.target_entropy);
  alpha_optimizer->zero_grad();
  alpha_loss.backward();
  alpha_optimizer->step();

  report->q_mean = term.q.mean().item<double>();
  report->log_pi_mean = log_pi.mean().item<double>();
  report->alpha = log_alpha.exp().item<double>();
  report->actor_loss = (alpha * log_pi.squeeze(1) - term.q).mean().item<double>();
  return true;
}

Learner::Learner(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Learner::~Learner() = default;

absl::StatusOr<std::unique_ptr<Learner>> Learner::Create(const LearnerOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  KeepFreedMemory();
  try {
    auto impl = std::make_unique<Impl>();
    impl->options = options;
    // The fused head's kernels need H to be a multiple of their vector width.
    if (!model::IqnHeadSupports(options.network.embedding, options.network.hidden)) {
      impl->options.reference_critic = true;
    }
    // One torch thread per worker: a kernel's result may depend on how many
    // threads run it (OpenBLAS's does), so parallelism comes from the critics.
    impl->pool = std::make_unique<ShardPool>(options.ResolvedWorkers(), [] { at::set_num_threads(1); });
    // The actor, then the critics, from one seed: the order fixes every initial weight.
    torch::manual_seed(options.seed);
    impl->actor = Actor(options.network);
    impl->actor_optimizer = internal::MakeAdam(impl->actor->parameters(), options.actor_lr, options.adam_eps);
    impl->log_alpha = torch::full({1}, std::log(options.initial_alpha), torch::requires_grad());
    impl->alpha_optimizer = internal::MakeAdam({impl->log_alpha}, options.alpha_lr, options.adam_eps);
    impl->critics = model::Info(options.network.algo).quantile_critics
                        ? internal::MakeQuantileEnsemble(impl->options, *impl->pool)
                        : internal::MakeSacEnsemble(impl->options, *impl->pool);
    return std::unique_ptr<Learner>(new Learner(std::move(impl)));
  } catch (const c10::Error& e) {
    return absl::InternalError(fmt::format("learner: torch failed: {}", e.what_without_backtrace()));
  }
}

absl::StatusOr<UpdateReport> Learner::Update(const replay::Transitions& batch, UpdateScope scope, UpdateProbe* probe) {
  if (batch.size() != impl_->options.batch_size) {
    return absl::InvalidArgumentError(
        fmt::format("learner update: batch of {} transitions, need {}", batch.size(), impl_->options.batch_size));
  }
  const model::NetworkOptions& network = impl_->options.network;
  if (batch.observation_size != network.observation_size || batch.action_size != network.action_size) {
    return absl::InvalidArgumentError(fmt::format(
        "learner update: batch has observations of {} and actions of {} values, the networks take {} and {}",
        batch.observation_size, batch.action_size, network.observation_size, network.action_size));
  }
  // A batch from another process is read as tensors of these sizes: a short
  // array or a NaN must not get that far.
  if (auto s = replay::ValidateTransitions(batch); !s.ok()) {
    return absl::InvalidArgumentError(fmt::format("learner update: {}", std::string(s.message())));
  }
  const auto start = std::chrono::steady_clock::now();
  const OneTorchThread one_thread;
  try {
    const BatchTensors b = ToTensors(batch);
    at::Generator generator =
        internal::StreamGenerator({impl_->options.seed, kLearnerStream, static_cast<uint64_t>(impl_->updates)});
    const double alpha = impl_->log_alpha.exp().item<double>();
    if (probe) {
      *probe = UpdateProbe();
      probe->alpha = alpha;
    }
    UpdateReport report;
    const std::string non_finite = impl_->Run(b, scope == UpdateScope::kFull, generator, alpha, probe, &report);
    if (!non_finite.empty()) {
      return absl::DataLossError(fmt::format("learner update {}: not finite: {}", impl_->updates + 1, non_finite));
    }
    report.update = ++impl_->updates;
    report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return report;
  } catch (const std::exception& e) {
    return absl::InternalError(fmt::format("learner update {}: {}", impl_->updates + 1, common::FirstLine(e.what())));
  }
}

namespace {

void WriteModule(torch::serialize::OutputArchive& root, const std::string& key, const torch::nn::Module& module) {
  torch::serialize::OutputArchive sub;
  module.save(sub);
  root.write(key, sub);
}

void WriteOptimizer(torch::serialize::OutputArchive& root, const std::string& key,
                    const torch::optim::Optimizer& optimizer) {
  torch::serialize::OutputArchive sub;
  optimizer.save(sub);
  root.write(key, sub);
}

template <typename T>
void ReadInto(torch::serialize::InputArchive& root, const std::string& key, T& target) {
  torch::serialize::InputArchive sub;
  root.read(key, sub);
  target.load(sub);
}

}  // namespace

absl::Status Learner::Save(const std::string& path, const std::string& extra_json) const {
  const Impl& m = *impl_;
  if (const std::string bad = m.FirstNonFiniteModule(); !bad.empty()) {
    return absl::FailedPreconditionError(
        fmt::format("not writing {}: {} has non-finite weights (the previous checkpoint stays)", path, bad));
  }
  std::ostringstream bytes;
  try {
    torch::serialize::OutputArchive root;
    root.write(checkpoint::kNetwork, c10::IValue(model::internal::NetworkOptionsToJson(m.options.network)));
    root.write(checkpoint::kLearner, c10::IValue(nlohmann::json(m.options).dump()));
    root.write(checkpoint::kExtra, c10::IValue(extra_json));
    root.write(checkpoint::kUpdates, c10::IValue(m.updates));
    root.write(checkpoint::kPolicyVersion, c10::IValue(m.updates + m.version_base));
    root.write(checkpoint::kLogAlpha, m.log_alpha.detach());
    WriteModule(root, checkpoint::kActor, *m.actor);
    WriteOptimizer(root, checkpoint::kActorOptimizer, *m.actor_optimizer);
    WriteOptimizer(root, checkpoint::kAlphaOptimizer, *m.alpha_optimizer);
    internal::CriticEnsemble& critics = *m.critics;
    for (int i = 0; i < critics.size(); ++i) {
      WriteModule(root, checkpoint::CriticKey(i), critics.critic(i, false));
      WriteModule(root, checkpoint::TargetKey(i), critics.critic(i, true));
      WriteOptimizer(root, checkpoint::CriticOptimizerKey(i), critics.optimizer(i));
    }
    // To memory first: torch's own file writer ends the process when the
    // disk fills up; this file's writer reports it.
    root.save_to(bytes);
  } catch (const std::exception& e) {
    return absl::InternalError(fmt::format("cannot serialise checkpoint '{}': {}", path, common::FirstLine(e.what())));
  }
  return common::WriteFileDurably(path, bytes.str());
}

namespace {

absl::StatusOr<torch::serialize::InputArchive> OpenCheckpoint(const std::string& path) {
  if (auto s = model::VerifyCheckpointFile(path); !s.ok()) return s;
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(path);
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        fmt::format("'{}' is not a readable checkpoint: {}", path, e.what_without_backtrace()));
  }
  return archive;
}

}  // namespace

absl::StatusOr<std::string> Learner::ReadExtra(const std::string& path) {
  absl::StatusOr<torch::serialize::InputArchive> archive = OpenCheckpoint(path);
  if (!archive.ok()) return archive.status();
  c10::IValue extra;
  if (!archive->try_read(checkpoint::kExtra, extra)) {
    return absl::InvalidArgumentError(fmt::format("'{}' is not a learner checkpoint", path));
  }
  return extra.toStringRef();
}

absl::StatusOr<std::unique_ptr<Learner>> Learner::Load(const std::string& path, const LearnerOptions& threads) {
  absl::StatusOr<torch::serialize::InputArchive> archive = OpenCheckpoint(path);
  if (!archive.ok()) return archive.status();
  try {
    c10::IValue learner_json;
    if (!archive->try_read(checkpoint::kLearner, learner_json)) {
      return absl::InvalidArgumentError(fmt::format("'{}' is not a learner checkpoint", path));
    }
    // The sizes are the environment's, kept with the networks' shape.
    c10::IValue network_json;
    if (!archive->try_read(checkpoint::kNetwork, network_json)) {
      return absl::InvalidArgumentError(fmt::format("'{}' is not a learner checkpoint", path));
    }
    absl::StatusOr<model::NetworkOptions> network = model::internal::NetworkOptionsFromJson(network_json.toStringRef());
    if (!network.ok()) return network.status();
    LearnerOptions options;
    options.network.observation_size = network->observation_size;
    options.network.action_size = network->action_size;
    if (auto s = FromJson(nlohmann::json::parse(learner_json.toStringRef()), &options); !s.ok()) {
      return s;
    }
    options.workers = threads.workers;
    options.reference_critic = threads.reference_critic;
    absl::StatusOr<std::unique_ptr<Learner>> learner = Create(options);
    if (!learner.ok()) return learner.status();
    Impl& m = *(*learner)->impl_;
    c10::IValue updates;
    archive->read(checkpoint::kUpdates, updates);
    m.updates = updates.toInt();
    c10::IValue version;
    archive->read(checkpoint::kPolicyVersion, version);
    m.version_base = version.toInt() - m.updates;
    Tensor log_alpha;
    archive->read(checkpoint::kLogAlpha, log_alpha);
    {
      torch::NoGradGuard no_grad;
      m.log_alpha.copy_(log_alpha);
    }
    std::vector<std::pair<std::string, torch::nn::Module*>> modules = {{checkpoint::kActor, m.actor.get()}};
    for (int i = 0; i < m.critics->size(); ++i) {
      modules.emplace_back(checkpoint::CriticKey(i), &m.critics->critic(i, false));
      modules.emplace_back(checkpoint::TargetKey(i), &m.critics->critic(i, true));
    }
    for (const auto& [key, module] : modules) {
      if (auto s = model::internal::ReadModule(*archive, key, *module); !s.ok()) {
        return absl::InvalidArgumentError(
            fmt::format("cannot load checkpoint '{}': {}", path, std::string(s.message())));
      }
    }
    ReadInto(*archive, checkpoint::kActorOptimizer, *m.actor_optimizer);
    ReadInto(*archive, checkpoint::kAlphaOptimizer, *m.alpha_optimizer);
    for (int i = 0; i < m.critics->size(); ++i) {
      ReadInto(*archive, checkpoint::CriticOptimizerKey(i), m.critics->optimizer(i));
    }
    if (const std::string bad = m.FirstNonFiniteModule(); !bad.empty()) {
      return absl::InvalidArgumentError(fmt::format("checkpoint '{}': {} has non-finite weights", path, bad));
    }
    return learner;
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        fmt::format("cannot load checkpoint '{}': {}", path, common::FirstLine(e.what())));
  }
}

model::WeightsSnapshot Learner::PolicyWeights() const {
  return {policy_version(), model::internal::ToNamedTensors(*impl_->actor)};
}

int64_t Learner::policy_version() const { return impl_->updates + impl_->version_base; }

void Learner::RaiseVersionsAbove(int64_t published) {
  impl_->version_base = std::max(impl_->version_base, published + 1 - impl_->updates);
}

int64_t Learner::updates() const { return impl_->updates; }
double Learner::alpha() const { return impl_->log_alpha.exp().item<double>(); }
const LearnerOptions& Learner::options() const { return impl_->options; }
int Learner::workers() const { return impl_->pool->workers(); }
std::vector<float> Learner::ActorParameters() const { return Flatten(*impl_->actor); }
std::vector<float> Learner::CriticParameters(int i, bool target) const {
  return Flatten(impl_->critics->critic(i, target));
}

}  // namespace desac::learner
