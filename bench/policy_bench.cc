// The actor's policy pass, tanh(mu(s)) for K observations on one thread:
// LibTorch (model::Agent, what actors run today) against Eigen
// (model::EigenPolicy, no LibTorch), on the same weights.
// Run: build/bin/desac_bench_policy (docs/BENCHMARKS.md has the numbers).
#include <benchmark/benchmark.h>

#include <memory>
#include <random>
#include <vector>

#include "learner/learner.h"
#include "model/agent.h"
#include "model/eigen_policy.h"
#include "tests/support/random_transitions.h"

namespace desac {
namespace {

struct Policies {
  learner::LearnerOptions options;
  std::unique_ptr<model::Agent> agent;
  std::unique_ptr<model::EigenPolicy> eigen;

  Policies() {
    options.network.observation_size = testing::TestSpec().observation_size;
    options.network.action_size = testing::TestSpec().action_size;
    const std::unique_ptr<learner::Learner> learner = *learner::Learner::Create(options);
    const model::WeightsSnapshot weights = learner->PolicyWeights();
    agent = *model::Agent::Create(options.network, 1);
    (void)agent->SetPolicyWeights(weights);
    eigen = std::make_unique<model::EigenPolicy>(*model::EigenPolicy::FromWeights(options.network, weights));
  }
};

Policies& Shared() {
  static Policies p;
  return p;
}

std::vector<float> Observations(int64_t k) {
  std::mt19937 random(3);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> obs(k * Shared().options.network.observation_size);
  for (float& x : obs) x = u(random);
  return obs;
}

void BM_PolicyLibTorch(benchmark::State& state) {
  model::SetTorchThreads(1);
  const int64_t k = state.range(0);
  const std::vector<float> obs = Observations(k);
  std::vector<float> actions(k);
  for (auto _ : state) {
    Shared().agent->Act(obs.data(), k, /*deterministic=*/true, actions.data());
    benchmark::DoNotOptimize(actions.data());
  }
  state.SetItemsProcessed(state.iterations() * k);
}

void BM_PolicyEigen(benchmark::State& state) {
  const int64_t k = state.range(0);
  const std::vector<float> obs = Observations(k);
  std::vector<float> actions(k);
  model::EigenPolicy policy = *Shared().eigen;
  for (auto _ : state) {
    policy.ActDeterministic(obs.data(), k, actions.data());
    benchmark::DoNotOptimize(actions.data());
  }
  state.SetItemsProcessed(state.iterations() * k);
}

BENCHMARK(BM_PolicyLibTorch)->Arg(16)->Arg(256)->Arg(1024);
BENCHMARK(BM_PolicyEigen)->Arg(16)->Arg(256)->Arg(1024);

}  // namespace
}  // namespace desac

BENCHMARK_MAIN();
