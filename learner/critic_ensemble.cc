#include "learner/critic_ensemble.h"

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

double CriticEnsemble::StepEach(const std::function<Tensor(int)>& loss_of) {
  const int n = size();
  std::vector<double> losses(n);
  ForEachCritic([&](int i) {
    const Tensor loss = loss_of(i);
    optimizers_[i]->zero_grad();
    loss.backward();
    optimizers_[i]->step();
    losses[i] = loss.item<double>();
  });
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
