// Every key of a learner checkpoint, one torch archive, in one place: the
// learner writes them, Agent and the tests read them.
#pragma once

#include <string>

namespace desac::model::checkpoint {

// JSON strings.
inline constexpr const char* kNetwork = "network";  // NetworkOptions: enough to rebuild the networks
inline constexpr const char* kLearner = "learner";  // LearnerOptions
inline constexpr const char* kExtra = "extra";      // the training job's counters and options (job/run_state.h)
// Inside kExtra's JSON.
inline constexpr const char* kExtraFormatVersion = "format_version";
inline constexpr const char* kExtraTrainOptions = "train_options";
inline constexpr const char* kExtraEnvSteps = "env_steps";
inline constexpr const char* kExtraEpisodes = "episodes";
inline constexpr const char* kExtraRecentEpisodes = "recent_episodes";  // [[return, length, outcome], ...]
inline constexpr const char* kExtraSeconds = "seconds";
inline constexpr const char* kExtraBestEval = "best_eval";
// Inside kLearner's JSON: K, the quantile count Agent's uncertainty uses.
inline constexpr const char* kLearnerQuantiles = "quantiles";
// Integers.
inline constexpr const char* kUpdates = "updates";
inline constexpr const char* kPolicyVersion = "policy_version";
// A tensor.
inline constexpr const char* kLogAlpha = "log_alpha";
// Sub-archives: modules and optimisers.
inline constexpr const char* kActor = "actor";
inline constexpr const char* kActorOptimizer = "actor_optimizer";
inline constexpr const char* kAlphaOptimizer = "alpha_optimizer";
inline std::string CriticKey(int i) { return "critic." + std::to_string(i); }
inline std::string TargetKey(int i) { return "target." + std::to_string(i); }
inline std::string CriticOptimizerKey(int i) { return "critic_optimizer." + std::to_string(i); }

}  // namespace desac::model::checkpoint
