#include "learner/losses.h"

#include <ATen/ATen.h>
#include <torch/torch.h>

#include "model/iqn_head.h"
#include "model/networks.h"

namespace desac::learner::internal {

using torch::Tensor;

namespace {

// The quantile loss and its gradient in one pass over [B, K, K'], without the
// five [B, K, K'] temporaries (and their backward) that the tensor expression
// allocates. The loops are serial and in a fixed order, so the result does not
// depend on thread counts. The reference critic's loss; the fused critic
// computes the same inside its kernel.
class QuantileLossFunction : public torch::autograd::Function<QuantileLossFunction> {
 public:
  static Tensor forward(torch::autograd::AutogradContext* ctx, const Tensor& z, const Tensor& taus, const Tensor& y,
                        double kappa) {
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

Tensor DistributionalTarget(const Tensor& reward, const Tensor& not_done, const Tensor& zt, const Tensor& next_log_pi,
                            double alpha, double gamma, const Tensor& ue, const Tensor& ua, double epistemic_weight,
                            double aleatoric_weight) {
  return reward + epistemic_weight * ue + aleatoric_weight * ua + gamma * not_done * (zt.mean(0) - alpha * next_log_pi);
}

Tensor SacTarget(const Tensor& reward, const Tensor& not_done, const Tensor& qt, const Tensor& next_log_pi,
                 double alpha, double gamma) {
  return reward + gamma * not_done * (std::get<0>(qt.min(0)) - alpha * next_log_pi);
}

Tensor AlphaLoss(const Tensor& log_alpha, const Tensor& log_pi, double target_entropy) {
  return -(log_alpha * (log_pi.detach() + target_entropy)).mean();
}

Tensor CvarTaus(int64_t batch, int64_t quantiles, double beta, at::Generator& generator) {
  return beta * at::rand({batch, quantiles}, generator);
}

}  // namespace desac::learner::internal
