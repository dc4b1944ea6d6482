#include "job/trainer.h"

#include <algorithm>
#include <chrono>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <thread>

#include "absl/synchronization/mutex.h"
#include "actor/actor_core.h"
#include "common/random.h"
#include "env/curriculum.h"
#include "fmt/format.h"
#include "job/in_process_actor.h"
#include "job/run_counters.h"
#include "job/run_files.h"
#include "learner/learner.h"
#include "model/model_options.h"
#include "nlohmann/json.hpp"
#include "spdlog/spdlog.h"

namespace desac::job {
namespace {

// How often a learner waiting for a batch says so.
constexpr auto kWaitLogEvery = std::chrono::seconds(5);
// How often a learner waiting for its actors' evaluation looks for the answer.
constexpr auto kEvalPoll = std::chrono::milliseconds(50);

// The sums of one log interval.
struct Interval {
  Interval(Clock::time_point at, int64_t env_steps) : start(at), env_steps_at_start(env_steps) {}

  Clock::time_point start;
  int64_t env_steps_at_start = 0, updates = 0;
  learner::UpdateReport sum;
  double lag = 0;

  void Add(const learner::UpdateReport& r, double policy_lag) {
    ++updates;
    sum.critic_loss += r.critic_loss;
    sum.actor_loss += r.actor_loss;
    sum.epistemic_mean += r.epistemic_mean;
    sum.aleatoric_mean += r.aleatoric_mean;
    sum.q_mean += r.q_mean;
    sum.log_pi_mean += r.log_pi_mean;
    sum.seconds += r.seconds;
    lag += policy_lag;
  }
  // The means over the interval, `last` being its final update.
  void Fill(const learner::UpdateReport& last, TrainProgress* p) const {
    const double n = static_cast<double>(updates);
    p->policy_lag = lag / n;
    p->last = {last.update,    sum.critic_loss / n,    sum.actor_loss / n,
               last.alpha,     sum.epistemic_mean / n, sum.aleatoric_mean / n,
               sum.q_mean / n, sum.log_pi_mean / n,    sum.seconds / n};
    p->update_ms = 1e3 * p->last.seconds;
  }
};

// Updates between the policy that chose each transition and the learner
// (whose version is `version` after the update).
double PolicyLag(const replay::Transitions& batch, int64_t version) {
  double lag = 0;
  for (int64_t v : batch.versions) lag += static_cast<double>(version - 1 - v);
  return lag / static_cast<double>(batch.size());
}

// An actor's rate: over its reports of the last 10 s, sampled at most every 0.5 s.
constexpr auto kActorRateWindow = std::chrono::seconds(10);
constexpr auto kActorSampleEvery = std::chrono::milliseconds(500);
// How long SettleActors waits for the actor threads.
constexpr auto kSettleWait = std::chrono::seconds(5);

}  // namespace

struct Trainer::Impl {
  TrainOptions options;
  RunFiles files;
  env::Curriculum curriculum;
  std::unique_ptr<learner::Learner> learner;
  std::shared_ptr<replay::BatchSource> source;  // the in-process buffer, or a remote one
  // The in-process buffer's sink for the actor threads; null with remote actors.
  std::shared_ptr<replay::ReplayBuffer> local_replay;
  replay::TransitionBounds bounds;  // of a valid batch
  PolicyBoard board;
  std::atomic<bool> stop{false};
  std::atomic<int64_t> env_steps{0};
  std::atomic<int64_t> updates{0};  // a copy of learner->updates() for Status()
  // Updates skipped for a non-finite value, batches refused; how many of
  // either came one after the other (learner thread only).
  std::atomic<int64_t> skipped_updates{0}, refused_batches{0};
  int64_t skipped_in_a_row = 0;
  int64_t first_version = 0;    // learner->policy_version() when this session began
  double previous_seconds = 0;  // of earlier sessions of a resumed run
  const Clock::time_point created = Clock::now();

  EpisodeWindow episodes;
  std::unique_ptr<LoopStats> loop;   // made once the learner's initial alpha is known
  std::optional<PeriodicEval> best;  // learner thread only

  int LastStage() const { return static_cast<int>(curriculum.stages().size()) - 1; }
  bool InWarmup() const { return env_steps.load() < options.warmup_steps; }
  void Publish(bool finished);
  void CountSteps(int actor_id, int64_t steps, const std::vector<env::EpisodeRecord>& ended);
  absl::Mutex actors_mu;
  std::map<int, StepRate> actor_counts ABSL_GUARDED_BY(actors_mu);  // by actor id
  void ActorThread(int actor_id);
  // With in-process actors, waits until each is held back by the limiter
  // with its next chunk, so that their step and episode counts are those the
  // learner's batches imply, whatever the threads' timing: the rows and
  // checkpoints of one seed are the same. Bounded: a late actor only costs that.
  void SettleActors() const;
  absl::Mutex actor_error_mu;
  absl::Status actor_error ABSL_GUARDED_BY(actor_error_mu);  // the first actor thread's that failed
  // The learner's checkpoint and, with_replay, the in-process replay beside it.
  absl::Status SaveCheckpoint(double seconds, bool with_replay = true);
  eval::EvalOptions EvaluationOptions(int64_t episode_count, uint64_t seed_offset) const;
  absl::StatusOr<PeriodicEval> EvaluatePeriodically(double seconds);
  // The last checkpoint's evaluation for eval.json: in process, or `by_actors`' (null: none came).
  absl::Status FinalEvaluation(const eval::EvalResult* by_actors);
  // Evaluations by the actors (an environment only they step): the request
  // goes out with the policy, the first answer of the asked count is kept.
  absl::Mutex eval_mu;
  std::optional<actor::EvaluationRequest> asked ABSL_GUARDED_BY(eval_mu);
  std::optional<std::vector<env::EpisodeRecord>> answer ABSL_GUARDED_BY(eval_mu);
  int answered_by ABSL_GUARDED_BY(eval_mu) = -1;
  bool stopping ABSL_GUARDED_BY(eval_mu) = false;
  // Publishes the policy with a request for `count` episodes from `seed` and
  // waits eval_wait_seconds for the answer; nullopt if none came or the run stopped.
  std::optional<eval::EvalResult> EvaluateByActors(int64_t count, uint64_t seed);
  absl::Status NextBatch(replay::Transitions* batch);
  absl::Status Evaluated(int actor_id, int64_t id, const std::vector<env::EpisodeRecord>& episodes);
  // Counts a refused batch or a skipped update and logs why; FailedPrecondition
  // once options.max_skipped_in_a_row came one after the other.
  absl::Status Skip(const absl::Status& why, bool refused_batch);
  TrainProgress Progress(const Interval& interval, const learner::UpdateReport& last, double seconds);
};

void Trainer::Impl::Publish(bool finished) {
  actor::Policy p;
  p.weights = std::make_shared<const model::WeightsSnapshot>(learner->PolicyWeights());
  p.curriculum_stage = curriculum.StageAt(learner->updates());
  p.env_parameters = curriculum.ParametersAt(learner->updates());
  p.random_actions = InWarmup();
  p.done = finished;
  {
    absl::MutexLock lock(&eval_mu);
    p.evaluation = asked;
  }
  // Recorded before anyone can see it, so that a restart from an older
  // checkpoint publishes above it and replayed transitions never carry a
  // version above the learner's.
  if (auto s = files.RecordPublishedVersion(p.weights->version); !s.ok()) {
    spdlog::warn("{}", std::string(s.message()));
  }
  board.Publish(std::move(p));
}

void Trainer::Impl::SettleActors() const {
  // Without the ratio (samples_per_insert 0) actors are never held back, and runs not reproducible anyway.
  if (local_replay == nullptr || options.samples_per_insert <= 0) return;
  local_replay->AwaitWaitingInserts(options.actor_threads, Clock::now() + kSettleWait);
}

void Trainer::Impl::CountSteps(int actor_id, int64_t steps, const std::vector<env::EpisodeRecord>& ended) {
  {
    const Clock::time_point now = Clock::now();
    absl::MutexLock lock(&actors_mu);
    StepRate& a = actor_counts.try_emplace(actor_id, kActorRateWindow, kActorSampleEvery).first->second;
    a.Report(now, a.steps() + steps);
  }
  const int64_t before = env_steps.fetch_add(steps);
  // Remote actors learn that the warm-up is over from a publication.
  if (before < options.warmup_steps && before + steps >= options.warmup_steps) board.EndWarmup();
  episodes.Add(ended);
}

void Trainer::Impl::ActorThread(int actor_id) {
  std::unique_ptr<actor::ActorCore> core =
      *actor::ActorCore::Create(options.ActorOptions(actor_id));  // validated with the options
  ReplayBufferSink sink(*local_replay);
  BoardPolicySource policies(
      board, sink, options.learner.batch_size, first_version, [this] { return InWarmup(); }, stop);
  CallbackReporter reporter(
      [this, actor_id](int64_t steps, const auto& ended) { CountSteps(actor_id, steps, ended); },
      [this, actor_id](int64_t id, const auto& episodes) { (void)Evaluated(actor_id, id, episodes); });
  // Ends when the buffer closes; an error of its own ends the run with it.
  absl::Status s = actor::Run(*core, policies, sink, reporter, core->envs());
  if (s.ok()) return;
  spdlog::error("actor thread {}: {}; stopping the run", actor_id, std::string(s.message()));
  {
    absl::MutexLock lock(&actor_error_mu);
    if (actor_error.ok()) actor_error = std::move(s);
  }
  stop.store(true);
  source->Close();
}

absl::Status Trainer::Impl::SaveCheckpoint(double seconds, bool with_replay) {
  SettleActors();
  RunState state;
  state.options = options;
  state.env_steps = env_steps.load();
  state.episodes = episodes.Summary().episodes;
  state.recent_episodes = episodes.Window();
  state.seconds = seconds;
  state.best_eval = best;
  if (auto s = learner->Save(files.Checkpoint(), RunStateToJson(state)); !s.ok()) return s;
  if (options.keep_checkpoints && learner->updates() % options.checkpoint_every == 0) {
    if (auto s = files.KeepCheckpoint(learner->updates()); !s.ok()) return s;
  }
  // Only beside a checkpoint that was written: the pair stays of one update.
  return local_replay && with_replay ? files.SaveReplay(*local_replay) : absl::OkStatus();
}

eval::EvalOptions Trainer::Impl::EvaluationOptions(int64_t episode_count, uint64_t seed_offset) const {
  eval::EvalOptions e;
  e.env = options.env;
  if (env::IsRadar(e.env)) e.env.radar.detection_scale = curriculum.stages().back().detection_scale;
  e.episodes = episode_count;
  e.seed = options.learner.seed + seed_offset;
  e.threads = options.eval_threads > 0 ? options.eval_threads
                                       : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  return e;
}

// Saves the checkpoint, flies it, and copies it to best.pt when it wins.
absl::StatusOr<PeriodicEval> Trainer::Impl::EvaluatePeriodically(double seconds) {
  const auto start = Clock::now();
  if (auto s = SaveCheckpoint(seconds); !s.ok()) return s;
  absl::StatusOr<eval::EvalResult> result;
  if (env::IsExternal(options.env)) {
    std::optional<eval::EvalResult> r =
        EvaluateByActors(options.eval_episodes_periodic, options.learner.seed + kPeriodicEvalSeedOffset);
    if (!r) {
      return absl::DeadlineExceededError(fmt::format("no actor answered the evaluation of update {} within {} s",
                                                     learner->updates(), options.eval_wait_seconds));
    }
    result = std::move(*r);
  } else {
    eval::EvalOptions e = EvaluationOptions(options.eval_episodes_periodic, kPeriodicEvalSeedOffset);
    e.uncertainty = false;  // not needed for the criterion; costs a critic pass a step
    result = eval::EvaluateCheckpoint(files.Checkpoint(), e);
  }
  if (!result.ok()) return result.status();
  PeriodicEval p = Summarize(*result, learner->updates(), curriculum.StageAt(learner->updates()),
                             curriculum.stages().back().detection_scale);
  if (BetterEvaluation(p, best ? &*best : nullptr, LastStage())) {
    if (auto s = files.CopyCheckpointToBest(); !s.ok()) return s;
    p.best = true;
    best = p;
    // Records the new best; the replay written above is of this update still.
    if (auto s = SaveCheckpoint(seconds, /*with_replay=*/false); !s.ok()) return s;
  }
  p.seconds = Seconds(Clock::now() - start);
  if (p.best) best->seconds = p.seconds;
  return p;
}

std::optional<eval::EvalResult> Trainer::Impl::EvaluateByActors(int64_t count, uint64_t seed) {
  const int64_t update = learner->updates();
  const auto start = Clock::now();
  {
    absl::MutexLock lock(&eval_mu);
    // Random, so that no actor takes it for one it answered (an update can be
    // evaluated twice: periodically and finally, or again after a resume).
    const uint64_t now = static_cast<uint64_t>(std::chrono::system_clock::now().time_since_epoch().count());
    asked = actor::EvaluationRequest{static_cast<int64_t>(common::DeriveSeed({options.learner.seed, now}) >> 1) | 1,
                                     count, seed};
    answer.reset();
  }
  Publish(/*finished=*/false);
  spdlog::info("update {}: the actors are asked for {} evaluation episodes (seed {}): env {} is theirs to step", update,
               count, seed, options.env.name);
  // An actor sees the request between two steps; one held in a blocked insert
  // (the rate limiter waits for samples) is freed by batches drawn and
  // dropped while no answer has come, which spend at most the limiter's
  // allowance (its error buffer and the held chunks' share) without an update.
  const auto deadline = start + std::chrono::seconds(options.eval_wait_seconds);
  replay::Transitions dropped;
  std::optional<std::vector<env::EpisodeRecord>> episodes;
  int by = -1;
  for (bool first = true;; first = false) {
    {
      absl::MutexLock lock(&eval_mu);
      const auto ready = [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(eval_mu) { return answer.has_value() || stopping; };
      // A free actor answers within the first wait; from then on the drain runs.
      eval_mu.AwaitWithTimeout(absl::Condition(&ready), first ? absl::FromChrono(kEvalPoll) : absl::ZeroDuration());
      if (answer || stopping || Clock::now() >= deadline) {
        episodes = std::move(answer);
        by = answered_by;
        asked.reset();
        answer.reset();
        break;
      }
    }
    const absl::Status sampled =
        source->Sample(options.learner.batch_size, &dropped, std::min(deadline, Clock::now() + kEvalPoll));
    if (!sampled.ok() && !absl::IsDeadlineExceeded(sampled)) {  // closed or failing: no answer is coming
      absl::MutexLock lock(&eval_mu);
      asked.reset();
      answer.reset();
      break;
    }
  }
  if (!episodes) return std::nullopt;
  spdlog::info("update {}: evaluation answered by actor {} in {:.1f} s", update, by, Seconds(Clock::now() - start));
  return eval::ResultOfEpisodes(std::move(*episodes), env::IsRadar(options.env));
}

absl::Status Trainer::Impl::Evaluated(int actor_id, int64_t id, const std::vector<env::EpisodeRecord>& episodes) {
  absl::MutexLock lock(&eval_mu);
  if (!asked || asked->id != id || answer) {
    spdlog::info("actor {}: its answer to evaluation request {} came after another's or after the wait; ignored",
                 actor_id, id);
    return absl::OkStatus();
  }
  if (static_cast<int64_t>(episodes.size()) != asked->episodes) {
    return absl::InvalidArgumentError(
        fmt::format("evaluation request {}: {} episodes, {} were asked", id, episodes.size(), asked->episodes));
  }
  answer = episodes;
  answered_by = actor_id;
  return absl::OkStatus();
}

// The last checkpoint and best.pt on episodes neither training nor the
// periodic evaluations (which chose best.pt) have seen. For an environment
// only actors step, the last checkpoint's comes from them and best.pt keeps
// its periodic evaluation.
absl::Status Trainer::Impl::FinalEvaluation(const eval::EvalResult* by_actors) {
  if (options.eval_episodes == 0) return absl::OkStatus();
  const eval::EvalOptions e = EvaluationOptions(options.eval_episodes, kFinalEvalSeedOffset);
  if (env::IsExternal(options.env)) {
    if (by_actors == nullptr) {
      spdlog::warn("no actor answered the final evaluation within {} s: no eval.json", options.eval_wait_seconds);
      return absl::OkStatus();
    }
    return files.WriteFinalEvaluation(e, learner->updates(), *by_actors, best ? &*best : nullptr, nullptr);
  }
  absl::StatusOr<eval::EvalResult> last = eval::EvaluateCheckpoint(files.Checkpoint(), e);
  if (!last.ok()) return last.status();
  std::optional<eval::EvalResult> best_result;
  if (best) {
    absl::StatusOr<eval::EvalResult> b = eval::EvaluateCheckpoint(files.Best(), e);
    if (!b.ok()) return b.status();
    best_result = std::move(*b);
  }
  return files.WriteFinalEvaluation(e, learner->updates(), *last, best ? &*best : nullptr,
                                    best_result ? &*best_result : nullptr);
}

// A batch, waiting as long as the source needs; Cancelled once closed;
// DataLoss for one whose values the environment cannot produce. A version
// newer than the learner's is another run's (a replay shared with an earlier
// learner) or this run's before a restart from an older checkpoint: the
// learner's versions go on above it and are published at once, so actors
// that hold it follow this learner.
absl::Status Trainer::Impl::NextBatch(replay::Transitions* batch) {
  const Clock::time_point start = Clock::now();
  loop->WaitStarted(start);
  absl::Status sampled;
  // A wait of more than a few seconds is logged, so a frozen replay shows.
  for (Clock::time_point next_log = start + kWaitLogEvery;; next_log += kWaitLogEvery) {
    sampled = source->Sample(options.learner.batch_size, batch, next_log);
    if (!absl::IsDeadlineExceeded(sampled)) break;
    spdlog::warn("learner: waiting {:.0f} s for a batch from {} (its last info: {} transitions, {} waiting inserts)",
                 Seconds(Clock::now() - start), source->Name(), source->Info().size, source->Info().blocked_inserts);
  }
  loop->WaitEnded(Clock::now());
  if (!sampled.ok()) return sampled;
  if (auto valid = replay::ValidateTransitions(*batch, bounds); !valid.ok()) {
    return absl::DataLossError(fmt::format("batch from the replay refused: {}", std::string(valid.message())));
  }
  const int64_t newest = *std::max_element(batch->versions.begin(), batch->versions.end());
  if (newest > learner->policy_version()) {
    spdlog::warn(
        "learner: the replay holds transitions of weights version {}, newer than this learner's {} (another run's, "
        "or this one's before a restart from an older checkpoint); versions go on above it",
        newest, learner->policy_version());
    learner->RaiseVersionsAbove(newest);
    Publish(/*finished=*/false);
  }
  return absl::OkStatus();
}

absl::Status Trainer::Impl::Skip(const absl::Status& why, bool refused_batch) {
  (refused_batch ? refused_batches : skipped_updates).fetch_add(1);
  ++skipped_in_a_row;
  spdlog::error("{}; {} skipped ({} in a row, the run stops at {})", std::string(why.message()),
                refused_batch ? "the batch is" : "the update is", skipped_in_a_row, options.max_skipped_in_a_row);
  if (skipped_in_a_row < options.max_skipped_in_a_row) return absl::OkStatus();
  return absl::FailedPreconditionError(fmt::format(
      "stopping after {} updates in a row skipped for a refused batch or a non-finite value (max_skipped_in_a_row); "
      "the last: {}",
      skipped_in_a_row, std::string(why.message())));
}

TrainProgress Trainer::Impl::Progress(const Interval& interval, const learner::UpdateReport& last, double seconds) {
  SettleActors();
  const double length = Seconds(Clock::now() - interval.start);
  TrainProgress p;
  p.updates = last.update;
  p.total_updates = options.updates;
  p.env_steps = env_steps.load();
  p.seconds = seconds;
  p.updates_per_second = interval.updates / length;
  p.env_steps_per_second = (p.env_steps - interval.env_steps_at_start) / length;
  p.eta_seconds = (options.updates - last.update) / std::max(p.updates_per_second, 1e-9);
  const EpisodeWindow::Recent recent = episodes.Summary();
  p.episodes = recent.episodes;
  p.recent_return = recent.return_mean;
  p.recent_detection_rate = recent.detection_rate;
  p.curriculum_stage = curriculum.StageAt(last.update);
  p.detection_scale = curriculum.ScaleAt(last.update);
  interval.Fill(last, &p);
  return p;
}

Trainer::Trainer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Trainer::~Trainer() = default;

absl::StatusOr<TrainOptions> Trainer::RunOptions(const TrainOptions& requested, const std::string& out_dir, bool resume,
                                                 bool remote) {
  if (!resume) return requested;
  absl::StatusOr<RunState> state = RunFiles(out_dir).ReadRunState();
  if (!state.ok()) return state.status();
  // The run's own options win, except how many threads this machine gives it.
  TrainOptions saved = state->options;
  saved.learner.workers = requested.learner.workers;
  saved.eval_threads = requested.eval_threads;
  saved.actor_threads = remote ? 0 : std::max(saved.actor_threads, 1);
  return saved;
}

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const TrainOptions& requested, const std::string& out_dir,
                                                         bool resume, std::unique_ptr<replay::BatchSource> remote) {
  auto impl = std::make_unique<Impl>();
  impl->files = RunFiles(out_dir);
  absl::StatusOr<TrainOptions> options = RunOptions(requested, out_dir, resume, remote != nullptr);
  if (!options.ok()) return options.status();
  impl->options = *options;
  if (const int stale = impl->files.RemoveStaleTemporaries(); stale > 0) {
    spdlog::info("{}: removed {} half-written file(s) an earlier crash left", out_dir, stale);
  }
  if (resume) {
    absl::StatusOr<RunState> state = impl->files.ReadRunState();
    if (!state.ok()) return state.status();
    impl->env_steps = state->env_steps;
    impl->episodes.Restore(state->episodes, state->recent_episodes);
    impl->previous_seconds = state->seconds;
    impl->best = state->best_eval;
    absl::StatusOr<std::unique_ptr<learner::Learner>> learner =
        learner::Learner::Load(impl->files.Checkpoint(), impl->options.learner);
    if (!learner.ok()) return learner.status();
    impl->learner = std::move(*learner);
    if (auto s = impl->files.TruncateMetrics(impl->learner->updates()); !s.ok()) return s;
    if (const std::optional<int64_t> published = impl->files.PublishedVersion()) {
      impl->learner->RaiseVersionsAbove(*published);
    }
  } else {
    if (auto s = requested.Validate(); !s.ok()) return s;
    if (env::IsExternal(requested.env) && remote == nullptr) {
      return absl::InvalidArgumentError(fmt::format(
          "env {} comes from a spec file and only Python actors step it: run desac replay and desac learner with "
          "--env-spec and python3 -m desac.actor (docs/ENVIRONMENTS.md), not desac train",
          requested.env.name));
    }
    if ((requested.actor_threads == 0) != (remote != nullptr)) {
      return absl::InvalidArgumentError("actor_threads must be 0 exactly when batches come from a remote replay");
    }
    if (auto s = impl->files.CreateForNewRun(); !s.ok()) return s;
    absl::StatusOr<std::unique_ptr<learner::Learner>> learner = learner::Learner::Create(requested.learner);
    if (!learner.ok()) return learner.status();
    impl->learner = std::move(*learner);
  }
  if (auto s = impl->files.WriteConfig(impl->options, impl->learner->updates()); !s.ok()) return s;
  impl->updates = impl->learner->updates();
  impl->first_version = impl->learner->policy_version();
  impl->loop = std::make_unique<LoopStats>(impl->learner->alpha());
  impl->curriculum = *env::Curriculum::Parse(impl->options.curriculum);
  impl->bounds = TransitionBoundsFor(impl->options.Bounds());
  if (remote) {
    impl->source = std::move(remote);
  } else {
    replay::ReplayBufferOptions replay_options = impl->options.ReplayOptions();
    replay_options.sample_when_saturated = true;  // reproducible runs
    absl::StatusOr<std::unique_ptr<replay::ReplayBuffer>> replay = replay::ReplayBuffer::Create(replay_options);
    if (!replay.ok()) return replay.status();
    impl->local_replay = std::move(*replay);
    impl->source = impl->local_replay;
    if (resume) {
      absl::StatusOr<bool> restored = impl->files.RestoreReplay(impl->local_replay.get());
      if (!restored.ok()) return restored.status();
      const replay::ReplayInfo info = impl->local_replay->Info();
      if (*restored) {
        spdlog::info("{}: replay restored, {} transitions", impl->files.ReplaySnapshot(), info.size);
      } else {
        spdlog::warn("{}: no replay snapshot beside the checkpoint; the replay refills from empty",
                     impl->files.ReplaySnapshot());
      }
    }
  }
  impl->Publish(/*finished=*/false);
  return std::unique_ptr<Trainer>(new Trainer(std::move(impl)));
}

void Trainer::Stop() {
  impl_->stop.store(true);
  {
    absl::MutexLock lock(&impl_->eval_mu);
    impl_->stopping = true;
  }
  impl_->source->Close();
  impl_->board.Close();
}

void Trainer::ReportEpisodes(int actor_id, int64_t env_steps, const std::vector<env::EpisodeRecord>& episodes) {
  impl_->CountSteps(actor_id, env_steps, episodes);
}

absl::Status Trainer::ReportEvaluation(int actor_id, int64_t id, const std::vector<env::EpisodeRecord>& episodes) {
  return impl_->Evaluated(actor_id, id, episodes);
}

replay::ReplayInfo Trainer::ReplayInfo() const { return impl_->source->Info(); }

std::vector<ActorActivity> Trainer::Actors() const {
  const Clock::time_point now = Clock::now();
  std::vector<ActorActivity> out;
  absl::MutexLock lock(&impl_->actors_mu);
  for (const auto& [id, a] : impl_->actor_counts) {
    ActorActivity activity;
    activity.actor_id = id;
    activity.env_steps = a.steps();
    activity.seconds_since_report = a.SecondsSinceReport(now);
    activity.env_steps_per_second = a.PerSecond(now);
    out.push_back(activity);
  }
  return out;
}

TrainStatus Trainer::Status() const {
  Impl& m = *impl_;
  TrainStatus s;
  s.algo = std::string(model::AlgoName(m.options.learner.network.algo));
  s.updates = m.updates.load();
  s.total_updates = m.options.updates;
  s.env_steps = m.env_steps.load();
  const actor::Policy p = m.board.Latest();
  s.policy_version = p.weights ? p.weights->version : 0;
  s.actors_connected = m.options.actor_threads;
  const replay::ReplayInfo info = m.source->Info();
  s.replay_size = info.size;
  s.replay_capacity = info.capacity;
  s.curriculum_stage = m.curriculum.StageAt(s.updates);
  s.detection_scale = m.curriculum.ScaleAt(s.updates);
  const EpisodeWindow::Recent recent = m.episodes.Summary();
  s.episodes = recent.episodes;
  s.recent_return_mean = recent.return_mean;
  s.recent_detection_rate = recent.detection_rate;
  const auto now = Clock::now();
  s.uptime_seconds = Seconds(now - m.created);
  m.loop->Fill(now, s.updates, s.env_steps, &s);
  s.skipped_updates = m.skipped_updates.load();
  s.refused_batches = m.refused_batches.load();
  return s;
}

const PolicyBoard& Trainer::board() const { return impl_->board; }

const TrainOptions& Trainer::options() const { return impl_->options; }

namespace {

// A checkpoint that could not be written (a full disk) costs at most the
// updates until the next one: the old file is whole, training goes on.
void SaveFailed(const absl::Status& s, int64_t update, int64_t checkpoint_every) {
  spdlog::error("update {}: {}; training goes on, the next try in {} updates", update, std::string(s.message()),
                checkpoint_every);
}

}  // namespace

absl::Status Trainer::Run(const std::function<void(const TrainProgress&)>& on_progress,
                          const std::function<void(const PeriodicEval&)>& on_eval) {
  Impl& m = *impl_;
  const TrainOptions& o = m.options;
  absl::StatusOr<std::ofstream> metrics = m.files.OpenMetrics();
  if (!metrics.ok()) return metrics.status();
  std::vector<std::thread> actors;
  for (int a = 0; a < o.actor_threads; ++a) actors.emplace_back(&Impl::ActorThread, &m, a);

  const auto start = Clock::now();
  // The run's training time so far, earlier sessions included.
  const auto elapsed = [&] { return m.previous_seconds + Seconds(Clock::now() - start); };
  Interval interval(start, m.env_steps.load());
  replay::Transitions batch;
  absl::Status status;
  while (m.learner->updates() < o.updates && !m.stop.load()) {
    m.loop->Tick(Clock::now(), m.updates.load(), m.env_steps.load());
    status = m.NextBatch(&batch);
    const auto update_start = Clock::now();
    absl::StatusOr<learner::UpdateReport> report =
        status.ok() ? m.learner->Update(batch) : absl::StatusOr<learner::UpdateReport>(status);
    if (absl::IsDataLoss(report.status())) {  // a refused batch or a non-finite value
      if (status = m.Skip(report.status(), /*refused_batch=*/!status.ok()); !status.ok()) break;
      continue;
    }
    if (!report.ok()) {
      status = report.status();
      break;
    }
    m.skipped_in_a_row = 0;
    const double lag = PolicyLag(batch, m.learner->policy_version());
    m.updates.store(report->update);
    m.loop->Updated(*report, lag, Seconds(Clock::now() - update_start));
    interval.Add(*report, lag);
    const int64_t u = report->update;
    if (u % o.push_every == 0) m.Publish(/*finished=*/false);
    if (u % o.log_every == 0 || u == o.updates) {
      const TrainProgress p = m.Progress(interval, *report, elapsed());
      *metrics << MetricsRow(p).dump() << std::endl;
      if (on_progress) on_progress(p);
      interval = Interval(Clock::now(), p.env_steps);
    }
    if (o.eval_every > 0 && u % o.eval_every == 0) {  // saves the checkpoint too
      absl::StatusOr<PeriodicEval> e = m.EvaluatePeriodically(elapsed());
      if (absl::IsUnavailable(e.status())) {
        SaveFailed(e.status(), u, o.checkpoint_every);
        continue;
      }
      if (absl::IsDeadlineExceeded(e.status())) {  // the actors did not answer
        spdlog::warn("update {}: {}; training goes on without it", u, std::string(e.status().message()));
        interval = Interval(Clock::now(), m.env_steps.load());
        continue;
      }
      if (!e.ok()) {
        status = e.status();
        break;
      }
      *metrics << PeriodicEvalRow(*e).dump() << std::endl;
      if (on_eval) on_eval(*e);
      // The interval's rates count training, not the evaluation.
      interval.start += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(e->seconds));
    } else if (u % o.checkpoint_every == 0) {
      if (auto s = m.SaveCheckpoint(elapsed()); !s.ok()) SaveFailed(s, u, o.checkpoint_every);
    }
  }
  if (absl::IsCancelled(status)) status = absl::OkStatus();  // closed by Stop()
  const bool finished = status.ok() && m.learner->updates() >= o.updates;
  std::optional<eval::EvalResult> final_by_actors;
  if (finished && env::IsExternal(o.env) && o.eval_episodes > 0) {  // before the actors stop
    final_by_actors = m.EvaluateByActors(o.eval_episodes, o.learner.seed + kFinalEvalSeedOffset);
  }
  if (finished) {
    m.Publish(/*finished=*/true);  // remote actors stop
    m.loop->Done();
  }
  m.SettleActors();
  m.stop.store(true);
  m.source->Close();
  for (std::thread& t : actors) t.join();
  {
    absl::MutexLock lock(&m.actor_error_mu);
    if (status.ok() && !m.actor_error.ok()) status = m.actor_error;
  }
  // A fresh run stopped by an error before its first update has learned
  // nothing: no checkpoint that a --resume would take for a run.
  const bool nothing_learned = !status.ok() && m.learner->updates() == 0;
  if (!nothing_learned) {
    if (auto s = m.SaveCheckpoint(elapsed()); !s.ok() && status.ok()) status = s;
  }
  if (!status.ok()) return status;
  if (finished) return m.FinalEvaluation(final_by_actors ? &*final_by_actors : nullptr);
  return absl::OkStatus();
}

}  // namespace desac::job
