#include "actor/actor_core.h"

#include <algorithm>
#include <chrono>
#include <thread>

#include "fmt/format.h"

namespace desac::actor {
namespace {

// Names the actors' policy and warm-up streams (DeriveSeed).
constexpr uint64_t kActorStream = 0x6163746f72ULL;
// Names the seeds the environments restart from after an evaluation.
constexpr uint64_t kAfterEvaluationStream = 0x61667465726576ULL;

void Wait(double microseconds, bool sleep) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                            std::chrono::duration<double, std::micro>(microseconds));
  if (sleep) {
    std::this_thread::sleep_until(until);
    return;
  }
  while (std::chrono::steady_clock::now() < until) {
  }
}

}  // namespace

absl::Status ActorCoreOptions::Validate() const {
  if (auto s = network.Validate(); !s.ok()) return s;
  return ValidateAllButNetwork();
}

absl::Status ActorCoreOptions::ValidateAllButNetwork(bool registry_env) const {
  if (registry_env) {
    if (auto s = env::ValidateEnvOptions(env); !s.ok()) return s;
  }
  if (envs < 1) return absl::InvalidArgumentError(fmt::format("actor envs must be >= 1, got {}", envs));
  if (id < 0) return absl::InvalidArgumentError(fmt::format("actor id must be >= 0, got {}", id));
  if (!(env_step_cost_us >= 0.0)) {
    return absl::InvalidArgumentError(fmt::format("env_step_cost_us must be >= 0, got {}", env_step_cost_us));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<ActorCore>> ActorCore::Create(const ActorCoreOptions& options) {
  if (auto s = options.Validate(); !s.ok()) return s;
  const uint64_t id = static_cast<uint64_t>(options.id);
  absl::StatusOr<std::unique_ptr<env::BatchEnv>> envs = env::MakeBatchEnv(options.env, options.envs, options.seed, id);
  if (!envs.ok()) return envs.status();
  return Create(options, std::move(*envs));
}

absl::StatusOr<std::unique_ptr<ActorCore>> ActorCore::Create(const ActorCoreOptions& options,
                                                             std::unique_ptr<env::BatchEnv> envs) {
  if (auto s = options.network.Validate(); !s.ok()) return s;
  if (auto s = options.ValidateAllButNetwork(/*registry_env=*/false); !s.ok()) return s;
  if (envs->size() != options.envs) {
    return absl::InvalidArgumentError(
        fmt::format("actor envs is {}, but the environment holds {}", options.envs, envs->size()));
  }
  const EnvSpec& spec = envs->spec();
  if (auto s = spec.CheckSameShape({"the networks", options.network.observation_size, options.network.action_size});
      !s.ok()) {
    return s;
  }
  return std::unique_ptr<ActorCore>(new ActorCore(options, std::move(envs)));
}

ActorCore::ActorCore(const ActorCoreOptions& options, std::unique_ptr<env::BatchEnv> envs)
    : options_(options),
      envs_(std::move(envs)),
      warmup_random_(common::DeriveSeed({options.seed, kActorStream, static_cast<uint64_t>(options.id), 1})),
      noise_random_(common::DeriveSeed({options.seed, kActorStream, static_cast<uint64_t>(options.id), 2})),
      actions_(options.envs * envs_->spec().action_size),
      observations_(options.envs * envs_->spec().observation_size),
      noise_(actions_.size()) {}

absl::Status ActorCore::SetPolicy(const model::WeightsSnapshot& weights, const EnvParameters& parameters) {
  if (auto s = envs_->CheckParameters(parameters); !s.ok()) return s;
  absl::StatusOr<model::EigenPolicy> policy = model::EigenPolicy::FromWeights(options_.network, weights);
  if (!policy.ok()) return policy.status();
  if (auto s = envs_->SetParameters(parameters); !s.ok()) return s;
  policy_ = std::move(*policy);
  return absl::OkStatus();
}

absl::Status ActorCore::Step(bool random_actions, replay::Transitions* chunk, std::vector<env::EpisodeRecord>* ended) {
  const int k = options_.envs;
  const int d = spec().observation_size, a = spec().action_size;
  std::copy_n(envs_->observations(), k * d, observations_.begin());
  if (random_actions || !policy_) {
    for (float& u : actions_) u = warmup_random_.Uniform(-1.0f, 1.0f);
  } else {
    for (float& z : noise_) z = noise_random_.Normal();
    policy_->ActWithNoise(observations_.data(), noise_.data(), k, actions_.data());
  }
  envs_->Step(actions_.data());
  if (auto s = envs_->status(); !s.ok()) return s;
  if (options_.env_step_cost_us > 0) Wait(options_.env_step_cost_us * k, options_.env_step_cost_sleeps);
  const int64_t version = policy_version();
  for (int i = 0; i < k; ++i) {
    const env::Outcome outcome = envs_->outcomes()[i];
    const float* next =
        (outcome != env::Outcome::kRunning ? envs_->final_observations() : envs_->observations()) + i * d;
    chunk->Append(&observations_[i * d], &actions_[i * a], envs_->rewards()[i], next, envs_->terminated()[i] != 0,
                  version);
    if (outcome != env::Outcome::kRunning) {
      ended->push_back({envs_->final_returns()[i], envs_->final_lengths()[i], outcome});
    }
  }
  return absl::OkStatus();
}

absl::Status ActorCore::Evaluate(const EvaluationRequest& request, std::vector<env::EpisodeRecord>* episodes) {
  if (!policy_) return absl::FailedPreconditionError("an evaluation was asked before any policy");
  const int64_t k = options_.envs;
  std::vector<uint8_t> ended(k);
  episodes->clear();
  for (int64_t first = 0; first < request.episodes; first += k) {
    if (auto s = envs_->Reset(request.seed + static_cast<uint64_t>(first)); !s.ok()) return s;
    const int64_t kept = std::min(k, request.episodes - first);
    std::vector<env::EpisodeRecord> round(kept);
    std::fill(ended.begin(), ended.end(), 0);
    for (int64_t running = k; running > 0;) {
      policy_->ActDeterministic(envs_->observations(), k, actions_.data());
      envs_->Step(actions_.data());
      if (auto s = envs_->status(); !s.ok()) return s;
      if (options_.env_step_cost_us > 0) Wait(options_.env_step_cost_us * k, options_.env_step_cost_sleeps);
      for (int64_t i = 0; i < k; ++i) {
        if (ended[i] || envs_->outcomes()[i] == env::Outcome::kRunning) continue;
        if (i < kept) round[i] = {envs_->final_returns()[i], envs_->final_lengths()[i], envs_->outcomes()[i]};
        ended[i] = 1;
        --running;
      }
    }
    episodes->insert(episodes->end(), round.begin(), round.end());
  }
  // Training goes on from episodes no evaluation flies; 31 bits, as any
  // Python environment's seeding takes.
  const uint64_t seed = common::DeriveSeed({options_.seed, kAfterEvaluationStream, static_cast<uint64_t>(options_.id),
                                            static_cast<uint64_t>(request.id)}) &
                        0x7fffffffULL;
  return envs_->Reset(seed);
}

}  // namespace desac::actor
