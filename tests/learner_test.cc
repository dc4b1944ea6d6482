#include "learner/learner.h"

#include <ATen/Parallel.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>

#include "common/stats.h"
#include "env/pendulum_env.h"
#include "eval/evaluation.h"
#include "fmt/format.h"
#include "gtest/gtest.h"
#include "learner/shard_pool.h"
#include "model/agent.h"
#include "model/checkpoint_file.h"
#include "nlohmann/json.hpp"
#include "tests/support/random_transitions.h"
#include "tests/support/read_file.h"
#include "tests/support/sized_options.h"
#include "tests/support/zip_entries.h"

namespace desac::learner {
namespace {

using testing::RadarSized;

LearnerOptions Small(model::Algo algo, int critics) {
  LearnerOptions o = RadarSized();
  o.network.algo = algo;
  o.network.critics = critics;
  o.batch_size = 32;
  o.quantiles = 8;
  o.target_quantiles = 8;
  o.actor_lr = o.critic_lr = o.alpha_lr = 1e-3;
  o.seed = 9;
  return o;
}

std::unique_ptr<Learner> Make(const LearnerOptions& o) {
  absl::StatusOr<std::unique_ptr<Learner>> l = Learner::Create(o);
  EXPECT_TRUE(l.ok()) << l.status();
  return std::move(*l);
}

// Every parameter the learner holds, in a fixed order.
std::vector<float> AllParameters(const Learner& l) {
  std::vector<float> all = l.ActorParameters();
  for (int i = 0; i < l.options().network.critics; ++i) {
    for (bool target : {false, true}) {
      const std::vector<float> p = l.CriticParameters(i, target);
      all.insert(all.end(), p.begin(), p.end());
    }
  }
  all.push_back(static_cast<float>(l.alpha()));
  return all;
}

std::string TempPath(const std::string& name) { return ::testing::TempDir() + name; }

// ALGORITHM.md's default sizes (B = 256, K = K' = 32), large enough for torch
// and BLAS to split work across threads if they were allowed to.
LearnerOptions Default(model::Algo algo, int critics) {
  LearnerOptions o = RadarSized();
  o.network.algo = algo;
  o.network.critics = critics;
  o.actor_lr = o.critic_lr = o.alpha_lr = 1e-3;
  o.seed = 9;
  return o;
}

struct ShardingCase {
  model::Algo algo;
  bool default_sizes;
};

class Sharding : public ::testing::TestWithParam<ShardingCase> {};

// The same updates with W = 1, 2, 3 workers, each with the caller's torch
// intra-op threads at 1 and at 2, give the same bits: the update runs every
// kernel at a fixed thread count, whatever W, the caller or OPENBLAS_* say.
TEST_P(Sharding, UpdatesAreBitIdenticalForAnyWorkerAndThreadCount) {
  const ShardingCase c = GetParam();
  const int batch = c.default_sizes ? 256 : 32;
  const int saved_threads = at::get_num_threads();
  std::vector<std::vector<float>> results;
  std::vector<double> losses;
  std::vector<std::string> runs;
  for (int workers : {1, 2, 3}) {
    for (int caller_threads : {1, 2}) {
      at::set_num_threads(caller_threads);
      LearnerOptions o = c.default_sizes ? Default(c.algo, 3) : Small(c.algo, 3);
      o.workers = workers;
      std::unique_ptr<Learner> l = Make(o);
      ASSERT_EQ(l->workers(), workers);
      double loss = 0;
      for (int u = 0; u < 3; ++u) {
        loss += l->Update(testing::RandomTransitions(batch, 100 + u))->critic_loss;
      }
      results.push_back(AllParameters(*l));
      losses.push_back(loss);
      runs.push_back("W=" + std::to_string(workers) + ", caller threads " + std::to_string(caller_threads));
    }
  }
  at::set_num_threads(saved_threads);
  for (size_t w = 1; w < results.size(); ++w) {
    ASSERT_EQ(results[w].size(), results[0].size());
    for (size_t k = 0; k < results[0].size(); ++k) {
      ASSERT_EQ(results[w][k], results[0][k]) << runs[w] << ", parameter " << k;
    }
    EXPECT_EQ(losses[w], losses[0]) << runs[w];
  }
}

INSTANTIATE_TEST_SUITE_P(
    Algos, Sharding,
    ::testing::Values(ShardingCase{model::Algo::kDesac, false}, ShardingCase{model::Algo::kDesac, true},
                      ShardingCase{model::Algo::kSac, false}, ShardingCase{model::Algo::kSac, true}),
    [](const auto& info) {
      return std::string(model::AlgoName(info.param.algo)) + (info.param.default_sizes ? "_default_sizes" : "_small");
    });

// The fused critic (the default) and the LibTorch graph it replaced make the
// same update from the same state: every parameter within 1e-5 of its
// network's largest, and the same reported numbers within that.
TEST(Learner, FusedCriticUpdatesLikeTheReferenceGraph) {
  LearnerOptions o = Default(model::Algo::kDesac, 2);
  std::unique_ptr<Learner> fused = Make(o);
  o.reference_critic = true;
  std::unique_ptr<Learner> reference = Make(o);
  for (int u = 0; u < 3; ++u) {
    const replay::Transitions batch = testing::RandomTransitions(256, 40 + u);
    const UpdateReport a = *fused->Update(batch), b = *reference->Update(batch);
    EXPECT_NEAR(a.critic_loss, b.critic_loss, 1e-5 * std::fabs(b.critic_loss)) << "update " << u;
    EXPECT_NEAR(a.actor_loss, b.actor_loss, 1e-5 * std::fabs(b.actor_loss)) << "update " << u;
    EXPECT_NEAR(a.q_mean, b.q_mean, 1e-5 * std::fabs(b.q_mean)) << "update " << u;
    EXPECT_NEAR(a.epistemic_mean, b.epistemic_mean, 1e-4 * b.epistemic_mean) << "update " << u;
    EXPECT_NEAR(a.aleatoric_mean, b.aleatoric_mean, 1e-5 * b.aleatoric_mean) << "update " << u;
  }
  auto expect_close = [](const std::vector<float>& a, const std::vector<float>& b, const char* what) {
    ASSERT_EQ(a.size(), b.size());
    float scale = 0, worst = 0;
    for (size_t k = 0; k < a.size(); ++k) {
      scale = std::max(scale, std::fabs(b[k]));
      worst = std::max(worst, std::fabs(a[k] - b[k]));
    }
    EXPECT_LE(worst, 1e-5f * scale) << what;
  };
  expect_close(fused->ActorParameters(), reference->ActorParameters(), "actor");
  for (int i = 0; i < 2; ++i) {
    expect_close(fused->CriticParameters(i, false), reference->CriticParameters(i, false), "critic");
    expect_close(fused->CriticParameters(i, true), reference->CriticParameters(i, true), "target");
  }
}

// What the update's numbers are is checked against the formulas in
// learner_math_test.cc (Update.*); here, that every network moves.
TEST(Learner, UpdateChangesEveryNetwork) {
  std::unique_ptr<Learner> l = Make(Small(model::Algo::kDesac, 2));
  const std::vector<float> actor = l->ActorParameters(), critic = l->CriticParameters(0, false),
                           target = l->CriticParameters(0, true);
  EXPECT_EQ(critic, target);  // targets start equal
  absl::StatusOr<UpdateReport> r = l->Update(testing::RandomTransitions(32, 1));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->update, 1);
  EXPECT_EQ(l->updates(), 1);
  EXPECT_NE(l->ActorParameters(), actor);
  EXPECT_NE(l->CriticParameters(0, false), critic);
  EXPECT_NE(l->CriticParameters(0, true), target);
  EXPECT_EQ(l->Update(testing::RandomTransitions(31, 1)).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Learner, ActorStepLeavesEveryCriticUnchanged) {
  for (model::Algo algo : {model::Algo::kDesac, model::Algo::kSac}) {
    std::unique_ptr<Learner> l = Make(Small(algo, 2));
    ASSERT_TRUE(l->Update(testing::RandomTransitions(32, 1)).ok());  // non-trivial Adam state first
    std::vector<std::vector<float>> before;
    for (int i = 0; i < 2; ++i) {
      before.push_back(l->CriticParameters(i, false));
      before.push_back(l->CriticParameters(i, true));
    }
    const std::vector<float> actor = l->ActorParameters();
    ASSERT_TRUE(l->Update(testing::RandomTransitions(32, 2), UpdateScope::kActorOnly).ok());
    for (int i = 0; i < 2; ++i) {
      EXPECT_EQ(l->CriticParameters(i, false), before[2 * i]) << model::AlgoName(algo);
      EXPECT_EQ(l->CriticParameters(i, true), before[2 * i + 1]) << model::AlgoName(algo);
    }
    EXPECT_NE(l->ActorParameters(), actor);
  }
}

TEST(Learner, CheckpointRoundTripRestoresAndContinuesIdentically) {
  for (model::Algo algo : {model::Algo::kDesac, model::Algo::kSac}) {
    std::unique_ptr<Learner> a = Make(Small(algo, 2));
    for (int u = 0; u < 3; ++u) ASSERT_TRUE(a->Update(testing::RandomTransitions(32, u)).ok());
    const std::string path = TempPath("learner_roundtrip.pt");
    ASSERT_TRUE(a->Save(path, R"({"note": 1})").ok());
    EXPECT_EQ(*Learner::ReadExtra(path), R"({"note": 1})");
    absl::StatusOr<std::unique_ptr<Learner>> b = Learner::Load(path, LearnerOptions{});
    ASSERT_TRUE(b.ok()) << b.status();
    EXPECT_EQ((*b)->updates(), 3);
    EXPECT_EQ(AllParameters(**b), AllParameters(*a));
    // The same next update (optimiser moments and random streams included).
    const replay::Transitions next = testing::RandomTransitions(32, 50);
    const UpdateReport ra = *a->Update(next), rb = *(*b)->Update(next);
    EXPECT_EQ(ra.critic_loss, rb.critic_loss);
    EXPECT_EQ(ra.actor_loss, rb.actor_loss);
    EXPECT_EQ(AllParameters(**b), AllParameters(*a)) << model::AlgoName(algo);
  }
}

// After a restart from an older checkpoint, versions continue above what was
// published; the base travels in the checkpoint, and updates() is unchanged.
TEST(Learner, VersionsOnlyGrowAcrossARestartFromAnOlderCheckpoint) {
  std::unique_ptr<Learner> a = Make(Small(model::Algo::kSac, 2));
  for (int u = 0; u < 3; ++u) ASSERT_TRUE(a->Update(testing::RandomTransitions(32, u)).ok());
  EXPECT_EQ(a->policy_version(), 3);
  a->RaiseVersionsAbove(1);  // below: no change
  EXPECT_EQ(a->policy_version(), 3);
  a->RaiseVersionsAbove(10);
  EXPECT_EQ(a->policy_version(), 11);
  EXPECT_EQ(a->PolicyWeights().version, 11);
  EXPECT_EQ(a->updates(), 3);
  const std::string path = TempPath("learner_versions.pt");
  ASSERT_TRUE(a->Save(path, "{}").ok());
  std::unique_ptr<Learner> b = *Learner::Load(path, LearnerOptions{});
  EXPECT_EQ(b->updates(), 3);
  EXPECT_EQ(b->policy_version(), 11);
  ASSERT_TRUE(b->Update(testing::RandomTransitions(32, 9)).ok());
  EXPECT_EQ(b->policy_version(), 12);
  EXPECT_EQ(model::Agent::Load(path, 1).value()->policy_version(), 11);
}

// A batch from another process is checked before it becomes tensors.
TEST(Learner, RefusesABatchOfOtherSizesOrNonFiniteValuesAndStaysPut) {
  std::unique_ptr<Learner> l = Make(Small(model::Algo::kDesac, 2));
  const std::vector<float> before = l->ActorParameters();
  replay::Transitions nan = testing::RandomTransitions(32, 1);
  nan.rewards[5] = NAN;
  absl::StatusOr<UpdateReport> r = l->Update(nan);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("transition 5: reward is not finite"), std::string::npos) << r.status();
  const replay::Transitions wide = testing::RandomTransitions(32, 2, {"wide", 5, 2});
  r = l->Update(wide);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("actions of 2 values, the networks take 5 and 1"), std::string::npos)
      << r.status();
  replay::Transitions short_rows = testing::RandomTransitions(32, 3);
  short_rows.next_observations.pop_back();
  EXPECT_EQ(l->Update(short_rows).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(l->updates(), 0);
  EXPECT_EQ(l->ActorParameters(), before);
}

// Learning rates of 1e36 throw the weights to ~1e37 in one Adam step;
// the next forward pass overflows. Such an update is refused (DataLoss) and
// not counted; one refused before its first step changes no weight; no
// weight ever becomes non-finite, so the checkpoint is written and loads.
TEST(Learner, ANonFiniteUpdateIsRefusedAndNoWeightBecomesNonFinite) {
  for (model::Algo algo : {model::Algo::kDesac, model::Algo::kSac}) {
    LearnerOptions o = Small(algo, 2);
    o.actor_lr = o.critic_lr = 1e36;
    std::unique_ptr<Learner> l = Make(o);
    bool refused_whole = false;
    for (int u = 0; u < 4 && !refused_whole; ++u) {
      const std::vector<float> before = AllParameters(*l);
      const int64_t updates = l->updates();
      const absl::StatusOr<UpdateReport> r = l->Update(testing::RandomTransitions(32, 10 + u));
      const std::vector<float> after = AllParameters(*l);
      for (float w : after) ASSERT_TRUE(std::isfinite(w)) << model::AlgoName(algo) << " update " << u;
      if (r.ok()) continue;
      EXPECT_EQ(r.status().code(), absl::StatusCode::kDataLoss) << r.status();
      EXPECT_NE(r.status().message().find("not finite: "), std::string::npos) << r.status();
      EXPECT_EQ(l->updates(), updates);
      if (r.status().message().find("nothing changed") != std::string::npos) {
        EXPECT_EQ(after, before) << r.status();
        refused_whole = true;
      }
    }
    EXPECT_TRUE(refused_whole) << model::AlgoName(algo);
    const std::string path = TempPath(fmt::format("non_finite_{}.pt", model::AlgoName(algo)));
    ASSERT_TRUE(l->Save(path, "{}").ok());
    EXPECT_TRUE(Learner::Load(path, {}).ok());
  }
}

TEST(Learner, LoadSaysWhatIsWrong) {
  EXPECT_EQ(Learner::Load(TempPath("no_such.pt"), {}).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(Learner::Load(::testing::TempDir(), {}).status().code(), absl::StatusCode::kInvalidArgument);
  const std::string junk = TempPath("junk.pt");
  std::ofstream(junk) << "not a checkpoint";
  const absl::Status s = Learner::Load(junk, {}).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find(junk), std::string::npos) << s;
}

// A checkpoint as an older build could have saved it: every stored entry of
// `bytes` long gets a NaN as its first float, with its CRC-32 set to match,
// so only the values are wrong. Returns how many entries it changed.
int PutNanInEntriesOfSize(std::string& zip, uint64_t bytes) {
  int changed = 0;
  for (const testing::ZipEntry& e : testing::ZipEntries(zip)) {
    if (!e.stored || e.size != bytes) continue;
    const float nan = std::nanf("");
    std::memcpy(&zip[e.data], &nan, sizeof(nan));
    testing::FixCrc(zip, e);
    ++changed;
  }
  return changed;
}

// Every byte of a real checkpoint matters: one changed at any of ~1,000
// offsets spread over the file is refused, naming the file; so is a
// checkpoint with a NaN weight and intact CRCs, by Agent and Learner.
TEST(CheckpointFile, ChangedBytesAndNonFiniteWeightsAreRefused) {
  std::unique_ptr<Learner> l = Make(Small(model::Algo::kDesac, 2));
  ASSERT_TRUE(l->Update(testing::RandomTransitions(32, 1)).ok());
  const std::string path = TempPath("verified.pt"), changed = TempPath("changed.pt");
  ASSERT_TRUE(l->Save(path, R"({"note": 1})").ok());
  const std::string bytes = testing::ReadFile(path);
  ASSERT_TRUE(model::VerifyCheckpointFile(path).ok()) << model::VerifyCheckpointFile(path);
  // The zip64 end record's "version made by" is read by no one (and not checked).
  const size_t record = bytes.rfind(std::string("PK\x06\x06", 4));
  ASSERT_NE(record, std::string::npos);
  int refused = 0, tried = 0;
  const size_t stride = std::max<size_t>(1, bytes.size() / 1000);
  for (size_t at = 0; at < bytes.size(); at += (at + stride < bytes.size() ? stride : 1)) {
    if (at == record + 12 || at == record + 13) continue;
    std::string b = bytes;
    b[at] = static_cast<char>(b[at] ^ 0x5a);
    std::ofstream(changed, std::ios::binary | std::ios::trunc) << b;
    const absl::Status s = model::VerifyCheckpointFile(changed);
    ++tried;
    if (s.code() == absl::StatusCode::kInvalidArgument && s.message().find(changed) != std::string::npos) {
      ++refused;
    } else {
      ADD_FAILURE() << "a change at byte " << at << " of " << bytes.size() << " passed: " << s;
    }
  }
  EXPECT_GE(tried, 1000);
  EXPECT_EQ(refused, tried);
  // One flipped byte inside a stored weight, its CRC left stale: LibTorch's
  // reader checks no CRC and would load it, so only the byte check can refuse
  // it; every loader does, naming the file.
  std::string flipped = bytes;
  const int hidden_size = l->options().network.hidden, obs_size = l->options().network.observation_size;
  bool flipped_one = false;
  for (const testing::ZipEntry& e : testing::ZipEntries(flipped)) {
    if (e.stored && e.size == sizeof(float) * hidden_size * obs_size && !flipped_one) {
      flipped[e.data + 5] = static_cast<char>(flipped[e.data + 5] ^ 0x01);  // a low mantissa bit: still finite
      flipped_one = true;
    }
  }
  ASSERT_TRUE(flipped_one);
  std::ofstream(changed, std::ios::binary | std::ios::trunc) << flipped;
  for (const absl::Status& s : {model::Agent::Load(changed, 1).status(), Learner::Load(changed, {}).status(),
                                Learner::ReadExtra(changed).status()}) {
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_NE(s.message().find(changed), std::string::npos) << s;
    EXPECT_NE(s.message().find("CRC"), std::string::npos) << s;
  }

  std::string nan = bytes;
  const int hidden = l->options().network.hidden, obs = l->options().network.observation_size;
  ASSERT_GE(PutNanInEntriesOfSize(nan, sizeof(float) * hidden * obs),
            1);  // the actor's first layer, and Adam's moments of it
  std::ofstream(changed, std::ios::binary | std::ios::trunc) << nan;
  ASSERT_TRUE(model::VerifyCheckpointFile(changed).ok());  // the bytes are whole; the values are not
  const absl::Status agent = model::Agent::Load(changed, 1).status();
  EXPECT_EQ(agent.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(agent.message().find("tensor actor.trunk.0.weight is not finite"), std::string::npos) << agent;
  const absl::Status learner = Learner::Load(changed, {}).status();
  EXPECT_EQ(learner.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(learner.message().find("the actor has non-finite weights"), std::string::npos) << learner;
  // Weights that arrive with a NaN are refused naming the tensor.
  model::WeightsSnapshot weights = l->PolicyWeights();
  weights.tensors[1].values[2] = std::numeric_limits<float>::infinity();
  std::unique_ptr<model::Agent> agent_for_weights = *model::Agent::Create(l->options().network, 1);
  const absl::Status pushed = agent_for_weights->SetPolicyWeights(weights);
  EXPECT_NE(pushed.message().find("tensor " + weights.tensors[1].name + " holds a non-finite value (inf at index 2)"),
            std::string::npos)
      << pushed;
}

// A checkpoint whose options say one size and whose tensors have another
// (whole bytes, CRCs matching): LibTorch's reader would take the tensors'
// shapes and the first update would fail inside torch; every loader refuses
// it in one line naming the file and the tensor.
TEST(CheckpointFile, TensorsOfOtherShapesThanItsOptionsAreRefusedInOneLine) {
  LearnerOptions o = Small(model::Algo::kDesac, 2);
  o.network.hidden = 64;
  const std::string path = TempPath("sizes.pt"), forged = TempPath("forged_sizes.pt");
  ASSERT_TRUE(Make(o)->Save(path, "{}").ok());
  std::string bytes = testing::ReadFile(path);
  ASSERT_GE(testing::ReplaceInEntries(bytes, "\"hidden\":64", "\"hidden\":32"), 2);  // network and learner options
  std::ofstream(forged, std::ios::binary | std::ios::trunc) << bytes;
  ASSERT_TRUE(model::VerifyCheckpointFile(forged).ok());
  const std::string tensor = "tensor actor.trunk.0.weight has shape [64, 5], its network options give [32, 5]";
  for (const absl::Status& s : {model::Agent::Load(forged, 1).status(), Learner::Load(forged, {}).status()}) {
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find(forged), std::string::npos) << s;
    EXPECT_NE(s.message().find(tensor), std::string::npos) << s;
    EXPECT_EQ(s.message().find('\n'), std::string::npos) << s;
  }
}

TEST(Agent, ActsLikeTheLearnersPolicyAndMeasuresUncertainty) {
  std::unique_ptr<Learner> l = Make(Small(model::Algo::kDesac, 2));
  ASSERT_TRUE(l->Update(testing::RandomTransitions(32, 1)).ok());
  const std::string path = TempPath("agent.pt");
  ASSERT_TRUE(l->Save(path, "{}").ok());
  std::unique_ptr<model::Agent> loaded = *model::Agent::Load(path, 1);
  std::unique_ptr<model::Agent> pushed = *model::Agent::Create(l->options().network, 1);
  ASSERT_TRUE(pushed->SetPolicyWeights(l->PolicyWeights()).ok());
  EXPECT_EQ(pushed->policy_version(), 1);
  const replay::Transitions batch = testing::RandomTransitions(16, 3);
  std::vector<float> a(16), b(16), ue(16), ua(16);
  loaded->Act(batch.observations.data(), 16, true, a.data());
  pushed->Act(batch.observations.data(), 16, true, b.data());
  EXPECT_EQ(a, b);
  for (float v : a) EXPECT_LE(std::fabs(v), 1.0f);
  ASSERT_TRUE(loaded->has_uncertainty());
  ASSERT_TRUE(loaded->Uncertainty(batch.observations.data(), a.data(), 16, ue.data(), ua.data()).ok());
  for (int i = 0; i < 16; ++i) {
    EXPECT_GT(ue[i], 0.0f);  // two differently initialised critics disagree
    EXPECT_GE(ua[i], 0.0f);
  }
  EXPECT_EQ(pushed->Uncertainty(batch.observations.data(), a.data(), 16, ue.data(), ua.data()).code(),
            absl::StatusCode::kFailedPrecondition);
  model::WeightsSnapshot wrong = l->PolicyWeights();
  wrong.tensors[0].shape = {1, 1};
  EXPECT_EQ(pushed->SetPolicyWeights(wrong).code(), absl::StatusCode::kInvalidArgument);
}

TEST(LearnerOptions, DefaultsAreAlgorithmMdAndJsonRoundTrips) {
  const LearnerOptions d;
  EXPECT_EQ(d.network.critics, 2);
  EXPECT_EQ(d.quantiles, 32);
  EXPECT_EQ(d.network.embedding, 64);
  EXPECT_EQ(d.network.hidden, 64);
  EXPECT_EQ(d.gamma, 0.995);
  EXPECT_EQ(d.tau, 0.005);
  EXPECT_EQ(d.actor_lr, 2e-5);
  EXPECT_EQ(d.critic_lr, 1e-4);
  EXPECT_EQ(d.alpha_lr, 1e-5);
  EXPECT_EQ(d.beta, 0.7);
  EXPECT_EQ(d.initial_alpha, 0.1);
  EXPECT_EQ(d.target_entropy, -1.0);
  EXPECT_EQ(d.batch_size, 256);
  EXPECT_EQ(d.intrinsic_at, IntrinsicAt::kNext);
  EXPECT_FALSE(d.mask_intrinsic_on_terminal);
  LearnerOptions o = Small(model::Algo::kSac, 5);
  o.beta = 0.4;
  o.intrinsic_at = IntrinsicAt::kCurrent;
  o.mask_intrinsic_on_terminal = true;
  LearnerOptions back = RadarSized();  // the sizes are the environment's, not options
  ASSERT_TRUE(FromJson(nlohmann::json(o), &back).ok());
  EXPECT_EQ(nlohmann::json(back), nlohmann::json(o));
  EXPECT_EQ(back.network.algo, model::Algo::kSac);
  absl::Status s = FromJson(nlohmann::json{{"critcs", 3}}, &back);
  EXPECT_NE(s.message().find("unknown learner option 'critcs'"), std::string::npos) << s;
  EXPECT_FALSE(FromJson(nlohmann::json{{"beta", 1.5}}, &back).ok());
  EXPECT_FALSE(FromJson(nlohmann::json{{"algo", "ppo"}}, &back).ok());
  s = FromJson(nlohmann::json{{"intrinsic_at", "later"}}, &back);
  EXPECT_EQ(s.message(), "learner option intrinsic_at must be one of next, current, got \"later\"") << s;
  EXPECT_FALSE(FromJson(nlohmann::json{{"mask_intrinsic_on_terminal", 1}}, &back).ok());
}

TEST(PoolResults, PoolsEpisodesAndWeightsUncertaintyBySteps) {
  eval::EvalResult a, b;
  a.episodes = {{1.0, 10, env::Outcome::kDetected}, {3.0, 10, env::Outcome::kTarget}};
  a.steps = 20;
  a.epistemic_mean = 1.0;
  a.aleatoric_mean = 4.0;
  b.episodes = {{5.0, 60, env::Outcome::kTarget}};
  b.steps = 60;
  b.epistemic_mean = 3.0;
  b.aleatoric_mean = 8.0;
  const eval::EvalResult p = eval::PoolResults({a, b});
  EXPECT_EQ(p.stats.episodes, 3);
  EXPECT_DOUBLE_EQ(p.stats.returns.mean, 3.0);
  EXPECT_DOUBLE_EQ(p.stats.returns.variance, 8.0 / 3.0);
  EXPECT_EQ(p.stats.detected, 1);
  EXPECT_DOUBLE_EQ(*p.epistemic_mean, (1.0 * 20 + 3.0 * 60) / 80);  // 2.5
  EXPECT_DOUBLE_EQ(*p.aleatoric_mean, (4.0 * 20 + 8.0 * 60) / 80);  // 7
  const auto [lo, hi] = common::WilsonInterval(1, 3);
  EXPECT_EQ(p.detection_ci95.first, lo);
  EXPECT_EQ(p.detection_ci95.second, hi);
  b.epistemic_mean.reset();  // a SAC result: no pooled uncertainty
  EXPECT_FALSE(eval::PoolResults({a, b}).epistemic_mean.has_value());
}

// Episode e of the evaluation flown by `action_of(observation)` alone, as
// EvaluateCheckpoint seeds it.
std::vector<env::EpisodeRecord> FlyScripted(const eval::EvalOptions& o,
                                            const std::function<float(const env::Observation&)>& action_of) {
  std::vector<env::EpisodeRecord> records;
  for (int64_t e = 0; e < o.episodes; ++e) {
    env::RadarEnv env = *env::RadarEnv::Create(o.env.radar, env::EnvSeed(o.seed, 0, e));
    env::Observation obs = env.Reset();
    env::EpisodeRecord rec;
    for (;;) {
      const env::StepResult r = env.Step(action_of(obs));
      rec.episode_return += r.reward;
      if (r.done()) {
        rec.length = env.steps();
        rec.outcome = r.outcome;
        break;
      }
      obs = r.observation;
    }
    records.push_back(rec);
  }
  return records;
}

void ExpectSameEpisodes(const std::vector<env::EpisodeRecord>& a, const std::vector<env::EpisodeRecord>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t e = 0; e < a.size(); ++e) {
    EXPECT_EQ(a[e].outcome, b[e].outcome) << "episode " << e;
    EXPECT_EQ(a[e].length, b[e].length) << "episode " << e;
    EXPECT_NEAR(a[e].episode_return, b[e].episode_return, 1e-9 * std::max(1.0, b[e].episode_return)) << e;
  }
}

// The checkpoint of an untrained small learner, at TempPath(name).
std::string UntrainedCheckpoint(model::Algo algo, const std::string& name) {
  const std::string path = TempPath(name);
  EXPECT_TRUE(Make(Small(algo, 2))->Save(path, "{}").ok());
  return path;
}

// Two untrained critics disagree everywhere (u_e > 0), so a threshold of 0
// throttles every step: the episodes are the fallback's own flight.
TEST(Throttle, AtThresholdZeroEveryStepFliesTheFallback) {
  const std::string path = UntrainedCheckpoint(model::Algo::kDesac, "throttle.pt");
  eval::EvalOptions o;
  o.episodes = 24;
  o.seed = 31;
  o.threads = 2;
  const eval::EvalResult free = *eval::EvaluateCheckpoint(path, o);
  EXPECT_EQ(free.throttled_share, 0.0);

  o.throttle = eval::ThrottleOptions{eval::Trigger::kUncertainty, 0.0, eval::Fallback::kHold};
  const eval::EvalResult hold = *eval::EvaluateCheckpoint(path, o);
  EXPECT_EQ(hold.throttled_share, 1.0);
  ExpectSameEpisodes(hold.episodes, FlyScripted(o, [](const env::Observation&) { return 0.0f; }));

  o.throttle->fallback = eval::Fallback::kTurnAway;
  const eval::EvalResult away = *eval::EvaluateCheckpoint(path, o);
  EXPECT_EQ(away.throttled_share, 1.0);
  ExpectSameEpisodes(away.episodes, FlyScripted(o, [&](const env::Observation& obs) {
                       return env::TurnAwayFromRadar(o.env.radar, obs.data());
                     }));
  // From (45, 0) no path turning away gets within 21 nmi of the radar
  // (p_d < exp(-21^2 / 9) = 5e-22 a step) or west of x = 41: every episode times out.
  EXPECT_EQ(away.stats.timeout, o.episodes);

  o.throttle->threshold = 1e30;  // never exceeded: the policy's own flight
  const eval::EvalResult never = *eval::EvaluateCheckpoint(path, o);
  EXPECT_EQ(never.throttled_share, 0.0);
  ExpectSameEpisodes(never.episodes, free.episodes);

  const std::string sac_path = UntrainedCheckpoint(model::Algo::kSac, "throttle_sac.pt");
  EXPECT_EQ(eval::EvaluateCheckpoint(sac_path, o).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(eval::ParseFallback("turn-away").value(), eval::Fallback::kTurnAway);
  EXPECT_EQ(eval::ParseFallback("left").status().message(),
            "unknown fallback 'left': expected hold, turn-away, least-uncertain");
  // Triggers that need no u_e work for SAC too: at probability 1 every step
  // holds, at 0 none does; near the radar at 1e9 nmi is everywhere.
  o.throttle = eval::ThrottleOptions{eval::Trigger::kRandom, 1.0, eval::Fallback::kHold};
  ExpectSameEpisodes(eval::EvaluateCheckpoint(sac_path, o)->episodes, hold.episodes);
  o.throttle->trigger = eval::Trigger::kDistance;
  o.throttle->threshold = 1e9;
  EXPECT_EQ(eval::EvaluateCheckpoint(sac_path, o)->throttled_share, 1.0);
  o.throttle->threshold = 0.0;
  EXPECT_EQ(eval::EvaluateCheckpoint(sac_path, o)->throttled_share, 0.0);
  o.throttle->fallback = eval::Fallback::kLeastUncertain;  // needs the critics' u_e
  EXPECT_EQ(eval::EvaluateCheckpoint(sac_path, o).status().code(), absl::StatusCode::kFailedPrecondition);
  o.throttle = eval::ThrottleOptions{eval::Trigger::kRandom, 1.5, eval::Fallback::kHold};
  EXPECT_EQ(eval::EvaluateCheckpoint(path, o).status().code(), absl::StatusCode::kInvalidArgument);
}

// The random trigger fires at its rate (a binomial bound over the steps), and
// the least-uncertain fallback takes, of its nine candidates, the one whose
// u_e a direct call ranks lowest.
TEST(Throttle, RandomTriggerRateAndLeastUncertainFallback) {
  const std::string path = UntrainedCheckpoint(model::Algo::kDesac, "throttle_random.pt");
  eval::EvalOptions o;
  o.episodes = 16;
  o.seed = 5;
  o.throttle = eval::ThrottleOptions{eval::Trigger::kRandom, 0.3, eval::Fallback::kHold};
  const eval::EvalResult r = *eval::EvaluateCheckpoint(path, o);
  const double sd = std::sqrt(0.3 * 0.7 / r.steps);
  EXPECT_NEAR(r.throttled_share, 0.3, 4.5 * sd) << r.steps;
  o.threads = 3;  // the draws do not depend on the thread count
  ExpectSameEpisodes(eval::EvaluateCheckpoint(path, o)->episodes, r.episodes);

  o.throttle = eval::ThrottleOptions{eval::Trigger::kUncertainty, 0.0, eval::Fallback::kLeastUncertain};
  const eval::EvalResult least = *eval::EvaluateCheckpoint(path, o);
  EXPECT_EQ(least.throttled_share, 1.0);
  std::unique_ptr<model::Agent> agent = *model::Agent::Load(path, 1);
  ExpectSameEpisodes(least.episodes, FlyScripted(o, [&](const env::Observation& obs) {
                       std::vector<float> many, actions, ue(9), ua(9);
                       for (int c = 0; c < 9; ++c) {
                         many.insert(many.end(), obs.begin(), obs.end());
                         actions.push_back(-1.0f + 0.25f * c);
                       }
                       EXPECT_TRUE(agent->Uncertainty(many.data(), actions.data(), 9, ue.data(), ua.data()).ok());
                       return actions[std::min_element(ue.begin(), ue.end()) - ue.begin()];
                     }));
}

// The least-uncertain fallback with several actions: the 9-level grid on each
// axis up to 3 actions (81 candidates for 2, in base-9 order), 729 seeded
// draws with the origin first beyond; of them, the candidate whose u_e, asked
// of the agent one candidate at a time, is lowest.
TEST(Throttle, LeastUncertainCandidatesCoverEveryActionAxis) {
  const std::vector<float> two = eval::LeastUncertainCandidates(2, 7);
  ASSERT_EQ(two.size(), 81u * 2);
  EXPECT_EQ(std::vector<float>(two.begin(), two.begin() + 6), (std::vector<float>{-1, -1, -1, -0.75f, -1, -0.5f}));
  EXPECT_EQ(std::vector<float>(two.begin() + 2 * 9, two.begin() + 2 * 9 + 2), (std::vector<float>{-0.75f, -1}));
  EXPECT_EQ(std::vector<float>(two.end() - 2, two.end()), (std::vector<float>{1, 1}));
  EXPECT_EQ(eval::LeastUncertainCandidates(3, 7).size(), 729u * 3);
  EXPECT_EQ(eval::LeastUncertainCandidates(1, 7),
            (std::vector<float>{-1, -0.75f, -0.5f, -0.25f, 0, 0.25f, 0.5f, 0.75f, 1}));
  const std::vector<float> six = eval::LeastUncertainCandidates(6, 7);
  ASSERT_EQ(six.size(), 729u * 6);
  EXPECT_EQ(std::vector<float>(six.begin(), six.begin() + 6), std::vector<float>(6, 0.0f));
  double sum = 0;
  for (float v : six) {
    EXPECT_LE(std::fabs(v), 1.0f);
    sum += v;
  }
  EXPECT_NEAR(sum / six.size(), 0.0, 5 * std::sqrt(1.0 / 3 / six.size()));  // uniform on [-1, 1]: variance 1/3
  EXPECT_EQ(eval::LeastUncertainCandidates(6, 7), six);
  EXPECT_NE(eval::LeastUncertainCandidates(6, 8), six);

  LearnerOptions o = Small(model::Algo::kDesac, 2);
  o.network.action_size = 2;
  const std::string path = TempPath("least_uncertain_two_actions.pt");
  ASSERT_TRUE(Make(o)->Save(path, "{}").ok());
  std::unique_ptr<model::Agent> agent = *model::Agent::Load(path, 1);
  const replay::Transitions states = testing::RandomTransitions(5, 4, {"two", 5, 2});
  for (int s = 0; s < 5; ++s) {
    const float* obs = &states.observations[s * 5];
    float best_ue = std::numeric_limits<float>::infinity();
    std::vector<float> expected(2);
    for (size_t c = 0; c < 81; ++c) {
      float ue, ua;
      ASSERT_TRUE(agent->Uncertainty(obs, &two[2 * c], 1, &ue, &ua).ok());
      if (ue < best_ue) {
        best_ue = ue;
        expected.assign(&two[2 * c], &two[2 * c] + 2);
      }
    }
    std::vector<float> action(2);
    ASSERT_TRUE(eval::LeastUncertainAction(*agent, two, obs, action.data()).ok());
    EXPECT_EQ(action, expected) << "state " << s;
  }
}

// A Pendulum-v1 checkpoint is flown in the pendulum: every episode's return
// is what a loop of its own (one PendulumVecEnv per episode, seeded as
// EvaluateCheckpoint documents, one agent call a step) sums, each a 200-step
// truncation; the JSON has the return keys and none of the radar's.
TEST(Evaluation, APendulumCheckpointFliesThePendulumAsALoopOfItsOwnDoes) {
  LearnerOptions small = Small(model::Algo::kDesac, 2);
  small.network.observation_size = env::kPendulumObservationSize;
  const std::string path = TempPath("pendulum_eval.pt");
  ASSERT_TRUE(Make(small)->Save(path, "{}").ok());
  eval::EvalOptions o;
  o.env.name = "pendulum";
  o.episodes = 70;  // two groups, the second partial
  o.seed = 77;
  o.threads = 2;
  const eval::EvalResult r = *eval::EvaluateCheckpoint(path, o);
  ASSERT_EQ(r.episodes.size(), 70u);
  EXPECT_FALSE(r.radar);
  EXPECT_EQ(r.steps, 70 * 200);
  EXPECT_TRUE(r.epistemic_mean.has_value());
  std::unique_ptr<model::Agent> agent = *model::Agent::Load(path, 1);
  for (int64_t e = 0; e < o.episodes; ++e) {
    env::PendulumVecEnv one = *env::PendulumVecEnv::Create({}, 1, o.seed, 0, e);
    float action = 0;
    do {
      agent->Act(one.observations(), 1, /*deterministic=*/true, &action);
      one.Step(&action);
    } while (one.outcomes()[0] == env::Outcome::kRunning);
    EXPECT_EQ(r.episodes[e].outcome, env::Outcome::kTimeout) << e;
    EXPECT_EQ(r.episodes[e].length, 200) << e;
    EXPECT_NEAR(r.episodes[e].episode_return, one.final_returns()[0], 1e-3 * std::abs(one.final_returns()[0])) << e;
  }
  const nlohmann::json j = eval::EvalResultToJson(r);
  EXPECT_EQ(j["timeout_rate"], 1.0);
  EXPECT_DOUBLE_EQ(j["return_mean"].get<double>(), r.stats.returns.mean);
  for (const char* radar_only : {"detection_probability", "detected", "target_rate", "closest_approach"}) {
    EXPECT_FALSE(j.contains(radar_only)) << radar_only;
  }
  EXPECT_EQ(eval::EvalResultToMarkdown({{"p", r}}).find("Detection"), std::string::npos);

  // The radar's triggers and fallbacks, and a checkpoint of another shape, are refused in one line.
  o.throttle = eval::ThrottleOptions{eval::Trigger::kDistance, 5.0, eval::Fallback::kHold};
  EXPECT_EQ(eval::EvaluateCheckpoint(path, o).status().message(),
            "the distance trigger needs the radar; env pendulum has none");
  o.throttle = eval::ThrottleOptions{eval::Trigger::kUncertainty, 0.0, eval::Fallback::kTurnAway};
  EXPECT_EQ(eval::EvaluateCheckpoint(path, o).status().message(),
            "the turn-away fallback needs the radar; env pendulum has none");
  o.throttle = eval::ThrottleOptions{eval::Trigger::kUncertainty, 0.0, eval::Fallback::kHold};
  EXPECT_EQ(eval::EvaluateCheckpoint(path, o)->throttled_share, 1.0);  // untrained critics disagree everywhere
  o.throttle.reset();
  const absl::Status shape =
      eval::EvaluateCheckpoint(UntrainedCheckpoint(model::Algo::kSac, "radar_in_pendulum.pt"), o).status();
  EXPECT_EQ(shape.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(shape.message().find("pendulum"), std::string::npos) << shape;
}

TEST(ShardPool, RunsTheJobOnEveryWorkerAndPropagatesErrors) {
  ShardPool pool(3, nullptr);
  std::vector<int> ran(3, 0);
  pool.Run([&](int w) { ran[w]++; });
  pool.Run([&](int w) { ran[w]++; });
  EXPECT_EQ(ran, (std::vector<int>{2, 2, 2}));
  EXPECT_THROW(pool.Run([](int w) {
    if (w == 1) throw std::runtime_error("boom");
  }),
               std::runtime_error);
  EXPECT_TRUE(ShardPool::Owns(1, 3, 4));
  EXPECT_FALSE(ShardPool::Owns(0, 3, 4));
}

}  // namespace
}  // namespace desac::learner
