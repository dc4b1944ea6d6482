#include "learner/learner.h"

#include <malloc.h>
#include <torch/torch.h>

#include <chrono>
#include <filesystem>
#include <mutex>

#include "common/random.h"
#include "common/spaces.h"
#include "fmt/format.h"
#include "learner/losses.h"
#include "learner/shard_pool.h"
#include "model/networks.h"
#include "nlohmann/json.hpp"

namespace desac::learner {

using model::Algo;
using model::internal::Actor;
using model::internal::QuantileCritic;
using model::internal::SacCritic;
using torch::Tensor;

namespace internal {

namespace {

// The quantile loss and its gradient in one pass over [B, K, K'], without the
// five [B, K, K'] temporaries (and their backward) that the tensor expression
// allocates. The loops are serial and in a fixed order, so the result does not
// depend on thread counts. The reference critic's loss; the fused critic
// computes the same inside its kernel.
class QuantileLossFunction : public torch::autograd::Function<QuantileLossFunction> {
 public:
  static Tensor forward(torch::autograd::AutogradContext* ctx, const Tensor& z, const Tensor& taus,
                        const Tensor& y, double kappa) {
    const Tensor zc = z.detach().contiguous(), tc = taus.contiguous(), yc = y.contiguous();
    const int64_t b = zc.size(0), k = zc.size(1), kt = yc.size(1);
    Tensor grad = torch::empty_like(zc);
    const float* zp = zc.data_ptr<float>();
    const float* tp = tc.data_ptr<float>();
    const float* yp = yc.data_ptr<float>();
    float* gp = grad.data_ptr<float>();
    const double scale = 1.0 / static_cast<double>(b * kt);  // mean_b and mean_k
    double total = 0.0;
    for (int64_t row = 0; row < b; ++row) {
      for (int64_t j = 0; j < k; ++j) {
        float loss, slope;
        model::QuantileRowLoss(zp[row * k + j], tp[row * k + j], yp + row * kt, static_cast<int>(kt),
                               static_cast<float>(kappa), &loss, &slope);
        total += loss;
        gp[row * k + j] = static_cast<float>(-slope * scale);  // d rho / d z = -w L'(d)
      }
    }
    ctx->save_for_backward({grad});
    return torch::full({}, total * scale, z.options());
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_output) {
    const Tensor grad = ctx->get_saved_variables()[0];
    return {grad * grad_output[0], Tensor(), Tensor(), Tensor()};
  }
};

}  // namespace

Tensor QuantileLoss(const Tensor& z, const Tensor& taus, const Tensor& y, double kappa) {
  return QuantileLossFunction::apply(z, taus.detach(), y.detach(), kappa);
}

Tensor DistributionalTarget(const Tensor& reward, const Tensor& not_done, const Tensor& zt,
                            const Tensor& next_log_pi, double alpha, double gamma,
                            double epistemic_weight, double aleatoric_weight) {
  const Tensor ue = model::internal::EpistemicUncertainty(zt).unsqueeze(1);
  const Tensor ua = model::internal::AleatoricUncertainty(zt).unsqueeze(1);
  return reward + epistemic_weight * ue + aleatoric_weight * ua +
         gamma * not_done * (zt.mean(0) - alpha * next_log_pi);
}

Tensor SacTarget(const Tensor& reward, const Tensor& not_done, const Tensor& qt,
                 const Tensor& next_log_pi, double alpha, double gamma) {
  return reward + gamma * not_done * (std::get<0>(qt.min(0)) - alpha * next_log_pi);
}

Tensor AlphaLoss(const Tensor& log_alpha, const Tensor& log_pi, double target_entropy) {
  return -(log_alpha * (log_pi.detach() + target_entropy)).mean();
}

Tensor CvarTaus(int64_t batch, int64_t quantiles, double beta, at::Generator& generator) {
  return beta * at::rand({batch, quantiles}, generator);
}

}  // namespace internal

namespace {

// Coordinates of the random streams (ALGORITHM.md "Sharding"): the learner's
// own per update, and one per critic per update.
constexpr uint64_t kLearnerStream = 0x6c6561726e6572ULL;
constexpr uint64_t kCriticStream = 0x637269746963ULL;

struct BatchTensors {
  Tensor obs, act, reward, next_obs, not_done;  // [B, 5], [B, 1], [B, 1], [B, 5], [B, 1]
};

BatchTensors ToTensors(const replay::Transitions& t) {
  const int64_t b = t.size();
  auto blob = [](const std::vector<float>& v, std::vector<int64_t> shape) {
    return torch::from_blob(const_cast<float*>(v.data()), shape, torch::kFloat32);
  };
  const Tensor terminated =
      torch::from_blob(const_cast<uint8_t*>(t.terminated.data()), {b, 1}, torch::kUInt8)
          .to(torch::kFloat32);
  return {blob(t.observations, {b, kObservationSize}), blob(t.actions, {b, kActionSize}),
          blob(t.rewards, {b, 1}), blob(t.next_observations, {b, kObservationSize}),
          1.0 - terminated};
}

at::Generator StreamGenerator(std::initializer_list<uint64_t> coordinates) {
  return at::detail::createCPUGenerator(common::DeriveSeed(coordinates));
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

std::unique_ptr<torch::optim::Adam> MakeAdam(std::vector<Tensor> params, double lr, double eps) {
  return std::make_unique<torch::optim::Adam>(std::move(params),
                                              torch::optim::AdamOptions(lr).eps(eps));
}

std::vector<float> ToVector(const Tensor& t) {
  const Tensor c = t.detach().to(torch::kFloat32).contiguous();
  return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
}

std::vector<float> Flatten(const torch::nn::Module& m) {
  std::vector<float> out;
  for (const Tensor& p : m.parameters()) {
    const Tensor c = p.detach().contiguous();
    out.insert(out.end(), c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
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
  std::vector<QuantileCritic> quantile, quantile_target;  // DESAC
  std::vector<model::IqnHead> heads;  // the fused head's scratch, one per critic (its owner's)
  std::vector<SacCritic> sac, sac_target;                 // SAC
  std::vector<std::unique_ptr<torch::optim::Adam>> critic_optimizers;
  int64_t updates = 0;
  std::unique_ptr<ShardPool> pool;
  UpdateProbe* probe = nullptr;  // during an Update() that asked for one

  torch::nn::Module& critic(int i, bool target) {
    if (options.network.algo == Algo::kDesac) {
      return target ? *quantile_target[i] : *quantile[i];
    }
    return target ? *sac_target[i] : *sac[i];
  }

  // Runs job(i) for every critic, each on the worker that owns it.
  void ForEachCritic(const std::function<void(int)>& job) {
    const int n = options.network.critics;
    pool->Run([&](int w) {
      for (int i = 0; i < n; ++i) {
        if (ShardPool::Owns(w, pool->workers(), i)) job(i);
      }
    });
  }

  // Step 5 for every critic on its owner: one Adam step on loss_of(i); returns
  // the mean loss.
  double StepCritics(const std::function<Tensor(int)>& loss_of);
  // Each critic's Q(s, a) at a = `leaf` ([B]) and its gradient there ([B, 1]),
  // from q_of(i, leaf), each on its owner.
  std::pair<std::vector<Tensor>, std::vector<Tensor>> CriticGradients(
      const Tensor& leaf, const std::function<Tensor(int, const Tensor&)>& q_of);
  // One update from this update's learner stream and the current alpha.
  UpdateReport UpdateDesac(const BatchTensors& b, bool update_critics, at::Generator& generator,
                           double alpha);
  UpdateReport UpdateSac(const BatchTensors& b, bool update_critics, at::Generator& generator,
                         double alpha);
  // Steps 6-8 given each critic's Q(s, a^) for a^ = `leaf` and its gradient
  // there; returns the actor loss.
  double UpdateActorAndAlpha(const model::internal::PolicySample& sample, const Tensor& q,
                             const Tensor& dq_da, double alpha, UpdateReport* report);
};

double Learner::Impl::StepCritics(const std::function<Tensor(int)>& loss_of) {
  const int n = options.network.critics;
  std::vector<double> losses(n);
  ForEachCritic([&](int i) {
    const Tensor loss = loss_of(i);
    critic_optimizers[i]->zero_grad();
    loss.backward();
    critic_optimizers[i]->step();
    losses[i] = loss.item<double>();
  });
  double mean = 0.0;
  for (double l : losses) mean += l / n;  // fixed order: same bits for every W
  return mean;
}

std::pair<std::vector<Tensor>, std::vector<Tensor>> Learner::Impl::CriticGradients(
    const Tensor& action, const std::function<Tensor(int, const Tensor&)>& q_of) {
  const int n = options.network.critics;
  // A detached leaf: the critics' weights get no gradient from the actor's loss.
  const Tensor leaf = action.detach().requires_grad_(true);
  std::vector<Tensor> q(n), dq(n);
  ForEachCritic([&](int i) {
    const Tensor qi = q_of(i, leaf);
    dq[i] = torch::autograd::grad({qi.sum()}, {leaf})[0];
    q[i] = qi.detach();
  });
  return {std::move(q), std::move(dq)};
}

UpdateReport Learner::Impl::UpdateDesac(const BatchTensors& b, bool update_critics,
                                        at::Generator& generator, double alpha) {
  const LearnerOptions& o = options;
  const int n = o.network.critics, batch = o.batch_size, e = o.network.embedding;
  const int64_t u = updates;
  const bool fused = !o.reference_critic;
  UpdateReport report;

  if (update_critics) {
    // Steps 1-4: targets, with the same target taus for every critic.
    Tensor y;
    {
      torch::NoGradGuard no_grad;
      const model::internal::PolicySample next = SamplePolicy(actor, b.next_obs, generator);
      const Tensor taus = at::rand({batch, o.target_quantiles}, generator);
      const Tensor features = fused ? Tensor() : model::internal::CosineFeatures(taus, e);
      std::vector<Tensor> zt(n);
      ForEachCritic([&](int i) {
        torch::NoGradGuard worker_no_grad;
        zt[i] = fused ? quantile_target[i]->FusedForward(b.next_obs, next.action, taus, heads[i])
                      : quantile_target[i]->forward(b.next_obs, next.action, features);
      });
      const Tensor stacked = torch::stack(zt);  // [N, B, K']
      y = internal::DistributionalTarget(b.reward, b.not_done, stacked, next.log_prob, alpha,
                                         o.gamma, o.epistemic_weight, o.aleatoric_weight);
      if (probe) {
        probe->next_actions = ToVector(next.action);
        probe->next_log_pi = ToVector(next.log_prob);
        probe->target_taus = ToVector(taus);
        probe->target = ToVector(y);
      }
      report.epistemic_mean = model::internal::EpistemicUncertainty(stacked).mean().item<double>();
      report.aleatoric_mean = model::internal::AleatoricUncertainty(stacked).mean().item<double>();
    }

    // Step 5: each critic on its own worker, with its own taus.
    report.critic_loss = StepCritics([&](int i) {
      at::Generator g = StreamGenerator({o.seed, kCriticStream, static_cast<uint64_t>(i),
                                         static_cast<uint64_t>(u)});
      const Tensor taus = at::rand({batch, o.quantiles}, g);
      if (fused) return quantile[i]->FusedQuantileLoss(b.obs, b.act, taus, y, o.huber_kappa, heads[i]);
      const Tensor z = quantile[i]->forward(b.obs, b.act, model::internal::CosineFeatures(taus, e));
      return internal::QuantileLoss(z, taus, y, o.huber_kappa);
    });
  }

  // Step 6: CVaR_beta of the updated, frozen critics at a^ ~ pi(s).
  const model::internal::PolicySample sample = SamplePolicy(actor, b.obs, generator);
  const Tensor taus = internal::CvarTaus(batch, o.quantiles, o.beta, generator);
  if (probe) probe->actor_taus = ToVector(taus);
  const Tensor features = fused ? Tensor() : model::internal::CosineFeatures(taus, e);
  auto [q, dq] = CriticGradients(sample.action, [&](int i, const Tensor& leaf) {
    return fused ? quantile[i]->FusedMeanQ(b.obs, leaf, taus, heads[i])
                 : quantile[i]->forward(b.obs, leaf, features).mean(1);
  });
  Tensor dq_sum = dq[0];
  for (int i = 1; i < n; ++i) dq_sum = dq_sum + dq[i];  // fixed order: same bits for every W
  report.actor_loss =
      UpdateActorAndAlpha(sample, torch::stack(q).mean(0), dq_sum / n, alpha, &report);

  // Step 8.
  if (update_critics) {
    ForEachCritic([&](int i) {
      model::internal::SoftUpdate(*quantile[i], *quantile_target[i], o.tau);
    });
  }
  return report;
}

UpdateReport Learner::Impl::UpdateSac(const BatchTensors& b, bool update_critics,
                                      at::Generator& generator, double alpha) {
  const LearnerOptions& o = options;
  const int n = o.network.critics;
  UpdateReport report;

  if (update_critics) {
    Tensor y;
    {
      torch::NoGradGuard no_grad;
      const model::internal::PolicySample next = SamplePolicy(actor, b.next_obs, generator);
      std::vector<Tensor> qt(n);
      ForEachCritic([&](int i) {
        torch::NoGradGuard worker_no_grad;
        qt[i] = sac_target[i]->forward(b.next_obs, next.action);
      });
      y = internal::SacTarget(b.reward, b.not_done, torch::stack(qt), next.log_prob, alpha, o.gamma);
      if (probe) {
        probe->next_actions = ToVector(next.action);
        probe->next_log_pi = ToVector(next.log_prob);
        probe->target = ToVector(y);
      }
    }
    report.critic_loss =
        StepCritics([&](int i) { return torch::mse_loss(sac[i]->forward(b.obs, b.act), y); });
  }

  const model::internal::PolicySample sample = SamplePolicy(actor, b.obs, generator);
  const auto [q, dq] = CriticGradients(sample.action, [&](int i, const Tensor& leaf) {
    return sac[i]->forward(b.obs, leaf).squeeze(1);
  });
  // The gradient of min_i Q_i is the gradient of the critic that is lowest
  // (the first on ties) for each sample.
  const auto [min_q, argmin] = torch::stack(q).min(0);  // [B]
  const Tensor dq_min = torch::stack(dq).squeeze(2).gather(0, argmin.unsqueeze(0)).squeeze(0);
  report.actor_loss = UpdateActorAndAlpha(sample, min_q, dq_min.unsqueeze(1), alpha, &report);

  if (update_critics) {
    ForEachCritic([&](int i) { model::internal::SoftUpdate(*sac[i], *sac_target[i], o.tau); });
  }
  return report;
}

double Learner::Impl::UpdateActorAndAlpha(const model::internal::PolicySample& sample,
                                          const Tensor& q, const Tensor& dq_da, double alpha,
                                          UpdateReport* report) {
  const int batch = options.batch_size;
  // L_actor = mean_b (alpha log pi^ - Q(s, a^)): the Q part enters through its
  // gradient at a^, computed by the critics' workers.
  const Tensor entropy_term = (alpha * sample.log_prob).mean();
  actor_optimizer->zero_grad();
  torch::autograd::backward({entropy_term, sample.action},
                            {torch::ones_like(entropy_term), -dq_da / batch});
  if (probe) {
    probe->actor_noise = ToVector(sample.noise);
    probe->actor_gradient.clear();
    for (const Tensor& p : actor->parameters()) {
      const std::vector<float> g = ToVector(p.grad());
      probe->actor_gradient.insert(probe->actor_gradient.end(), g.begin(), g.end());
    }
  }
  actor_optimizer->step();

  const Tensor log_pi = sample.log_prob.detach();
  const Tensor alpha_loss = internal::AlphaLoss(log_alpha, log_pi, options.target_entropy);
  alpha_optimizer->zero_grad();
  alpha_loss.backward();
  alpha_optimizer->step();

  report->q_mean = q.mean().item<double>();
  report->log_pi_mean = log_pi.mean().item<double>();
  report->alpha = log_alpha.exp().item<double>();
  return (alpha * log_pi.squeeze(1) - q).mean().item<double>();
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
    const model::NetworkOptions& net = options.network;
    torch::manual_seed(options.seed);
    impl->actor = Actor(net);
    impl->actor_optimizer = MakeAdam(impl->actor->parameters(), options.actor_lr, options.adam_eps);
    impl->log_alpha = torch::full({1}, std::log(options.initial_alpha), torch::requires_grad());
    impl->alpha_optimizer = MakeAdam({impl->log_alpha}, options.alpha_lr, options.adam_eps);
    for (int i = 0; i < net.critics; ++i) {
      std::vector<Tensor> params;
      if (net.algo == Algo::kDesac) {
        impl->quantile.emplace_back(net);
        impl->quantile_target.emplace_back(net);
        params = impl->quantile.back()->parameters();
      } else {
        impl->sac.emplace_back(net);
        impl->sac_target.emplace_back(net);
        params = impl->sac.back()->parameters();
      }
      model::internal::CopyParameters(impl->critic(i, false), impl->critic(i, true));
      for (Tensor& p : impl->critic(i, true).parameters()) p.set_requires_grad(false);
      impl->critic_optimizers.push_back(MakeAdam(params, options.critic_lr, options.adam_eps));
    }
    impl->heads.resize(net.critics);
    // One torch thread per worker: a kernel's result may depend on how many
    // threads run it (OpenBLAS's does), so parallelism comes from the critics.
    impl->pool = std::make_unique<ShardPool>(options.ResolvedWorkers(), [] { at::set_num_threads(1); });
    return std::unique_ptr<Learner>(new Learner(std::move(impl)));
  } catch (const c10::Error& e) {
    return absl::InternalError(fmt::format("learner: torch failed: {}", e.what_without_backtrace()));
  }
}

absl::StatusOr<UpdateReport> Learner::Update(const replay::Transitions& batch, UpdateScope scope,
                                             UpdateProbe* probe) {
  if (batch.size() != impl_->options.batch_size) {
    return absl::InvalidArgumentError(fmt::format("learner update: batch of {} transitions, need {}",
                                                  batch.size(), impl_->options.batch_size));
  }
  const auto start = std::chrono::steady_clock::now();
  const OneTorchThread one_thread;
  try {
    const BatchTensors b = ToTensors(batch);
    const bool critics = scope == UpdateScope::kFull;
    at::Generator generator = StreamGenerator(
        {impl_->options.seed, kLearnerStream, static_cast<uint64_t>(impl_->updates)});
    const double alpha = impl_->log_alpha.exp().item<double>();
    if (probe) *probe = UpdateProbe{alpha};
    impl_->probe = probe;
    UpdateReport report = impl_->options.network.algo == Algo::kDesac
                              ? impl_->UpdateDesac(b, critics, generator, alpha)
                              : impl_->UpdateSac(b, critics, generator, alpha);
    impl_->probe = nullptr;
    report.update = ++impl_->updates;
    report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return report;
  } catch (const std::exception& e) {
    impl_->probe = nullptr;
    return absl::InternalError(fmt::format("learner update {}: {}", impl_->updates + 1, e.what()));
  }
}

namespace {

void WriteModule(torch::serialize::OutputArchive& root, const std::string& key,
                 const torch::nn::Module& module) {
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

std::string OptimizerKey(int i) { return fmt::format("critic_optimizer.{}", i); }

}  // namespace

absl::Status Learner::Save(const std::string& path, const std::string& extra_json) const {
  const Impl& m = *impl_;
  const std::string tmp = path + ".tmp";
  try {
    torch::serialize::OutputArchive root;
    root.write(model::internal::kNetworkKey,
               c10::IValue(model::internal::NetworkOptionsToJson(m.options.network)));
    root.write("learner", c10::IValue(nlohmann::json(m.options).dump()));
    root.write("extra", c10::IValue(extra_json));
    root.write("updates", c10::IValue(m.updates));
    root.write("policy_version", c10::IValue(m.updates));
    root.write("log_alpha", m.log_alpha.detach());
    WriteModule(root, "actor", *m.actor);
    WriteOptimizer(root, "actor_optimizer", *m.actor_optimizer);
    WriteOptimizer(root, "alpha_optimizer", *m.alpha_optimizer);
    for (int i = 0; i < m.options.network.critics; ++i) {
      WriteModule(root, model::internal::CriticKey(i), const_cast<Impl&>(m).critic(i, false));
      WriteModule(root, model::internal::TargetKey(i), const_cast<Impl&>(m).critic(i, true));
      WriteOptimizer(root, OptimizerKey(i), *m.critic_optimizers[i]);
    }
    root.save_to(tmp);
    std::filesystem::rename(tmp, path);
    return absl::OkStatus();
  } catch (const std::exception& e) {
    return absl::UnavailableError(fmt::format("cannot write checkpoint '{}': {}", path, e.what()));
  }
}

namespace {

absl::StatusOr<torch::serialize::InputArchive> OpenCheckpoint(const std::string& path) {
  if (!std::filesystem::is_regular_file(path)) {
    return absl::NotFoundError(fmt::format("checkpoint '{}' not found", path));
  }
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
  if (!archive->try_read("extra", extra)) {
    return absl::InvalidArgumentError(fmt::format("'{}' is not a learner checkpoint", path));
  }
  return extra.toStringRef();
}

absl::StatusOr<std::unique_ptr<Learner>> Learner::Load(const std::string& path,
                                                       const LearnerOptions& threads) {
  absl::StatusOr<torch::serialize::InputArchive> archive = OpenCheckpoint(path);
  if (!archive.ok()) return archive.status();
  try {
    c10::IValue learner_json;
    if (!archive->try_read("learner", learner_json)) {
      return absl::InvalidArgumentError(fmt::format("'{}' is not a learner checkpoint", path));
    }
    LearnerOptions options;
    if (auto s = FromJson(nlohmann::json::parse(learner_json.toStringRef()), &options); !s.ok()) {
      return s;
    }
    options.workers = threads.workers;
    options.reference_critic = threads.reference_critic;
    absl::StatusOr<std::unique_ptr<Learner>> learner = Create(options);
    if (!learner.ok()) return learner.status();
    Impl& m = *(*learner)->impl_;
    c10::IValue updates;
    archive->read("updates", updates);
    m.updates = updates.toInt();
    Tensor log_alpha;
    archive->read("log_alpha", log_alpha);
    {
      torch::NoGradGuard no_grad;
      m.log_alpha.copy_(log_alpha);
    }
    ReadInto(*archive, "actor", *m.actor);
    ReadInto(*archive, "actor_optimizer", *m.actor_optimizer);
    ReadInto(*archive, "alpha_optimizer", *m.alpha_optimizer);
    for (int i = 0; i < options.network.critics; ++i) {
      ReadInto(*archive, model::internal::CriticKey(i), m.critic(i, false));
      ReadInto(*archive, model::internal::TargetKey(i), m.critic(i, true));
      ReadInto(*archive, OptimizerKey(i), *m.critic_optimizers[i]);
    }
    return learner;
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(fmt::format("cannot load checkpoint '{}': {}", path, e.what()));
  }
}

model::WeightsSnapshot Learner::PolicyWeights() const {
  return {impl_->updates, model::internal::ToNamedTensors(*impl_->actor)};
}

int64_t Learner::updates() const { return impl_->updates; }
double Learner::alpha() const { return impl_->log_alpha.exp().item<double>(); }
const LearnerOptions& Learner::options() const { return impl_->options; }
int Learner::workers() const { return impl_->pool->workers(); }
std::vector<float> Learner::ActorParameters() const { return Flatten(*impl_->actor); }
std::vector<float> Learner::CriticParameters(int i, bool target) const {
  return Flatten(impl_->critic(i, target));
}

}  // namespace desac::learner
