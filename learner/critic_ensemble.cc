#include "learner/critic_ensemble.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <thread>

#include "common/random.h"

namespace desac::learner::internal {

using torch::Tensor;

std::unique_ptr<torch::optim::Adam> MakeAdam(std::vector<Tensor> params, double lr, double eps) {
  return std::make_unique<torch::optim::Adam>(std::move(params), torch::optim::AdamOptions(lr).eps(eps));
}

std::vector<float> ToVector(const Tensor& t) {
  const Tensor c = t.detach().to(torch::kFloat32).contiguous();
  return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
}

namespace {

// A float is NaN or infinite exactly when its exponent bits are all ones. An
// integer max over them vectorises, and needs no tensor op per call (those
// cost more than the scan at these sizes).
bool FiniteFloats(const float* values, int64_t n) {
  constexpr uint32_t kExponent = 0x7f800000u;
  uint32_t highest = 0;
  for (int64_t i = 0; i < n; ++i) {
    uint32_t bits;
    std::memcpy(&bits, values + i, sizeof(bits));
    highest = std::max(highest, bits & kExponent);
  }
  return highest != kExponent;
}

}  // namespace

bool AllFinite(const std::vector<Tensor>& tensors) {
  for (const Tensor& t : tensors) {
    if (!t.defined()) continue;
    if (t.scalar_type() == torch::kFloat32 && t.is_contiguous()) {
      if (!FiniteFloats(t.data_ptr<float>(), t.numel())) return false;
    } else if (!torch::isfinite(t).all().item<bool>()) {
      return false;
    }
  }
  return true;
}

std::vector<Tensor> Gradients(const torch::nn::Module& module) {
  std::vector<Tensor> grads;
  for (const Tensor& p : module.parameters()) grads.push_back(p.grad());
  return grads;
}

at::Generator StreamGenerator(std::initializer_list<uint64_t> coordinates) {
  return at::detail::createCPUGenerator(common::DeriveSeed(coordinates));
}

void CriticEnsemble::Add(std::shared_ptr<torch::nn::Module> online, std::shared_ptr<torch::nn::Module> target) {
  model::internal::CopyParameters(*online, *target);
  for (Tensor& p : target->parameters()) p.set_requires_grad(false);
  optimizers_.push_back(MakeAdam(online->parameters(), options_.critic_lr, options_.adam_eps));
  online_.push_back(std::move(online));
  target_.push_back(std::move(target));
}

void CriticEnsemble::ForEachCritic(const std::function<void(int)>& job) {
  const int n = size();
  pool_.Run([&](int w) {
    for (int i = 0; i < n; ++i) {
      if (ShardPool::Owns(w, pool_.workers(), i)) job(i);
    }
  });
}

std::optional<double> CriticEnsemble::StepEach(const std::function<Tensor(int)>& loss_of) {
  const int n = size();
  std::vector<double> losses(n);
  std::atomic<bool> all_finite{true};
  // The workers meet between the gradients and the steps, inside one dispatch
  // (a second costs a thread hand-off per update, measurable on SAC's 2 ms).
  std::atomic<int> arriving{pool_.workers()};
  pool_.Run([&](int w) {
    try {
      for (int i = w; i < n; i += pool_.workers()) {  // ShardPool::Owns
        const Tensor loss = loss_of(i);
        optimizers_[i]->zero_grad();
        loss.backward();
        losses[i] = loss.item<double>();
        if (!std::isfinite(losses[i]) || !AllFinite(Gradients(*online_[i]))) all_finite.store(false);
      }
    } catch (...) {  // torch failed: nobody steps, nobody waits for this worker
      all_finite.store(false);
      arriving.fetch_sub(1);
      throw;
    }
    arriving.fetch_sub(1);
    while (arriving.load() > 0) std::this_thread::yield();
    if (!all_finite.load()) return;
    for (int i = w; i < n; i += pool_.workers()) optimizers_[i]->step();
  });
  if (!all_finite.load()) return std::nullopt;
  double mean = 0.0;
  for (double l : losses) mean += l / n;  // fixed order: same bits for every W
  return mean;
}

std::pair<std::vector<Tensor>, std::vector<Tensor>> CriticEnsemble::GradientsAt(
    const Tensor& action, const std::function<Tensor(int, const Tensor&)>& q_of) {
  const int n = size();
  const Tensor leaf = action.detach().requires_grad_(true);
  std::vector<Tensor> q(n), dq(n);
  ForEachCritic([&](int i) {
    const Tensor qi = q_of(i, leaf);
    dq[i] = torch::autograd::grad({qi.sum()}, {leaf})[0];
    q[i] = qi.detach();
  });
  return {std::move(q), std::move(dq)};
}

void CriticEnsemble::SoftUpdateTargets() {
  ForEachCritic([&](int i) { model::internal::SoftUpdate(*online_[i], *target_[i], options_.tau); });
}

}  // namespace desac::learner::internal
