#include "learner/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <optional>
#include <thread>

#include "actor/actor_core.h"
#include "common/random.h"
#include "env/curriculum.h"
#include "fmt/format.h"
#include "learner/evaluation.h"
#include "learner/json_fields.h"
#include "nlohmann/json.hpp"
#include "replay/replay_buffer.h"

namespace desac::learner {
namespace {

using Clock = std::chrono::steady_clock;
constexpr uint64_t kReplayStream = 0x7265706c6179ULL;
constexpr int kRecentEpisodes = 100;
constexpr auto kWaitSlice = std::chrono::milliseconds(200);  // how often blocked loops look at stop
constexpr auto kRateWindow = std::chrono::seconds(10);       // of the status' rates
// Evaluation seeds, apart from each other and from the actors' EnvSeed(seed, id, ...).
constexpr uint64_t kFinalEvalSeedOffset = 1'000'000;
constexpr uint64_t kPeriodicEvalSeedOffset = 2'000'000;

template <typename F>
void ForEachTrainField(TrainOptions& o, F&& f) {
  f("updates", o.updates);
  f("replay_capacity", o.replay_capacity);
  f("warmup_steps", o.warmup_steps);
  f("samples_per_insert", o.samples_per_insert);
  f("min_replay_size", o.min_replay_size);
  f("error_buffer", o.error_buffer);
  f("actor_threads", o.actor_threads);
  f("envs_per_actor", o.envs_per_actor);
  f("push_every", o.push_every);
  f("log_every", o.log_every);
  f("checkpoint_every", o.checkpoint_every);
  f("eval_episodes", o.eval_episodes);
  f("eval_threads", o.eval_threads);
  f("eval_every", o.eval_every);
  f("eval_episodes_periodic", o.eval_episodes_periodic);
  f("time_limit", o.env.time_limit);
}

int Cores() { return std::max(1u, std::thread::hardware_concurrency()); }

nlohmann::json PeriodicEvalJson(const PeriodicEval& e) {
  return {{"update", e.update},
          {"curriculum_stage", e.curriculum_stage},
          {"detection_scale", e.detection_scale},
          {"episodes", e.episodes},
          {"detected", e.detected},
          {"detection_rate", e.detection_rate},
          {"detection_upper95", e.detection_upper95},
          {"return_mean", e.return_mean},
          {"target_rate", e.target_rate},
          {"timeout_rate", e.timeout_rate},
          {"seconds", e.seconds}};
}

PeriodicEval PeriodicEvalFromJson(const nlohmann::json& j) {
  PeriodicEval e;
  e.update = j.at("update").get<int64_t>();
  e.curriculum_stage = j.at("curriculum_stage").get<int>();
  e.detection_scale = j.at("detection_scale").get<float>();
  e.episodes = j.at("episodes").get<int64_t>();
  e.detected = j.at("detected").get<int64_t>();
  e.detection_rate = j.at("detection_rate").get<double>();
  e.detection_upper95 = j.at("detection_upper95").get<double>();
  e.return_mean = j.at("return_mean").get<double>();
  e.target_rate = j.at("target_rate").get<double>();
  e.timeout_rate = j.at("timeout_rate").get<double>();
  e.seconds = j.at("seconds").get<double>();
  return e;
}

// Keeps the metrics rows of updates <= `updates`: after a crash, the rows
// written since the last checkpoint come again when the run resumes.
absl::Status TruncateMetrics(const std::string& out_dir, int64_t updates) {
  const std::string path = out_dir + "/metrics.jsonl", tmp = path + ".tmp";
  std::ifstream in(path);
  if (!in) return absl::OkStatus();  // no rows yet
  std::ofstream out(tmp, std::ios::trunc);
  for (std::string line; std::getline(in, line);) {
    const nlohmann::json row = nlohmann::json::parse(line, nullptr, /*allow_exceptions=*/false);
    if (row.is_object() && row.value("update", int64_t{0}) <= updates) out << line << "\n";
  }
  out.close();
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (!out || ec) return absl::UnavailableError(fmt::format("cannot rewrite '{}'", path));
  return absl::OkStatus();
}

// The train options in the checkpoint of the run in out_dir, and (*extra) all
// the run's counters stored beside them.
absl::StatusOr<TrainOptions> ReadCheckpointExtra(const std::string& out_dir, nlohmann::json* extra) {
  absl::StatusOr<std::string> text = Learner::ReadExtra(out_dir + "/checkpoint.pt");
  if (!text.ok()) return text.status();
  *extra = nlohmann::json::parse(*text, nullptr, /*allow_exceptions=*/false);
  if (!extra->is_object() || !extra->contains("train_options")) {
    return absl::InvalidArgumentError(fmt::format("'{}/checkpoint.pt' holds no train options", out_dir));
  }
  TrainOptions saved;
  if (auto s = FromJson(extra->at("train_options"), &saved); !s.ok()) return s;
  return saved;
}

}  // namespace

absl::Status TrainOptions::Validate() const {
  if (auto s = learner.Validate(); !s.ok()) return s;
  if (auto s = env.Validate(); !s.ok()) return s;
  if (auto c = env::Curriculum::Parse(curriculum); !c.ok()) return c.status();
  const std::pair<bool, const char*> checks[] = {
      {updates >= 1, "updates must be >= 1"},
      {replay_capacity >= learner.batch_size, "replay_capacity must hold at least one batch"},
      {warmup_steps >= 0, "warmup_steps must be >= 0"},
      {min_replay_size >= learner.batch_size && min_replay_size <= replay_capacity,
       "min_replay_size must be in [batch_size, replay_capacity]"},
      {samples_per_insert >= 0, "samples_per_insert must be >= 0"},
      {error_buffer >= 0, "error_buffer must be >= 0 (0 = automatic)"},
      {actor_threads >= 0, "actor_threads must be >= 0 (0 = remote actors)"},
      {envs_per_actor >= 1, "envs_per_actor must be >= 1"},
      {push_every >= 1, "push_every must be >= 1"},
      {log_every >= 1, "log_every must be >= 1"},
      {checkpoint_every >= 1, "checkpoint_every must be >= 1"},
      {eval_episodes >= 0, "eval_episodes must be >= 0"},
      {eval_threads >= 0, "eval_threads must be >= 0 (0 = cores)"},
      {eval_every >= 0, "eval_every must be >= 0 (0 = no periodic evaluation)"},
      {eval_episodes_periodic >= 1, "eval_episodes_periodic must be >= 1"},
  };
  for (const auto& [ok, what] : checks) {
    if (!ok) return absl::InvalidArgumentError(fmt::format("train option {}", what));
  }
  if (ResolvedErrorBuffer() < learner.batch_size + samples_per_insert * envs_per_actor &&
      samples_per_insert > 0) {
    return absl::InvalidArgumentError(fmt::format(
        "train option error_buffer ({}) must cover one batch ({}) plus one actor step "
        "(samples_per_insert x envs_per_actor = {})",
        ResolvedErrorBuffer(), learner.batch_size, samples_per_insert * envs_per_actor));
  }
  return absl::OkStatus();
}

double TrainOptions::ResolvedErrorBuffer() const {
  if (error_buffer > 0) return error_buffer;
  return 16.0 * std::max<double>(learner.batch_size, samples_per_insert * envs_per_actor);
}

replay::TransitionBounds TransitionBoundsFor(const env::RadarEnvOptions& env) {
  const env::OutputBounds b = env::OutputBoundsOf(env);
  replay::TransitionBounds t;
  t.min_reward = -1e-6f;
  t.max_reward = static_cast<float>(b.max_reward * 1.001);
  t.max_abs_observation = static_cast<float>(b.max_abs_observation * 1.001);
  return t;
}

void to_json(nlohmann::json& j, const TrainStatus& s) {
  j = nlohmann::json::object();
  ForEachStatusField(s, [&](const char* name, const auto& field) { j[name] = field; });
}

bool BetterEvaluation(const PeriodicEval& candidate, const PeriodicEval* best, int last_stage) {
  if (candidate.curriculum_stage != last_stage) return false;
  if (best == nullptr) return true;
  if (candidate.detection_upper95 != best->detection_upper95) {
    return candidate.detection_upper95 < best->detection_upper95;
  }
  return candidate.return_mean > best->return_mean;
}

absl::StatusOr<TrainOptions> PresetOptions(std::string_view name) {
  TrainOptions o;
  o.preset = std::string(name);
  if (name == "paper") return o;  // every default is the paper's
  if (name == "fast" || name == "fast-paper-lr") {
    // Chosen by measurement for a DESAC run of about 15 minutes on 2 cores;
    // docs/RESULTS.md has the runs behind each choice.
    o.learner.actor_lr = 3e-4;
    o.learner.critic_lr = 1e-3;  // values of ~100 need a faster critic than 1e-4
    o.learner.alpha_lr = 3e-4;
    o.learner.tau = 0.02;        // the terminal reward propagates 4x faster
    o.learner.quantiles = 16;    // half the cost of K = 32
    o.learner.target_quantiles = 16;
    // u_a reaches ~1,000 here: at -1e-3 the penalty (-1 a step) outweighs the
    // distance reward 20x and the agent learns to loiter.
    o.learner.epistemic_weight = 1e-4;
    o.learner.aleatoric_weight = -1e-5;
    o.updates = 50'000;
    o.curriculum = "1@0,4@12500,9@25000";
    o.samples_per_insert = 64.0;  // 4 env steps per update
    o.log_every = 500;
    o.checkpoint_every = 5'000;
    o.eval_every = 2'500;
    if (name == "fast-paper-lr") {
      // The fast budget with Table 2's learning rates and tau: does slow
      // learning on a short budget make the paper's SAC unsafe?
      const LearnerOptions paper;
      o.learner.actor_lr = paper.actor_lr;
      o.learner.critic_lr = paper.critic_lr;
      o.learner.alpha_lr = paper.alpha_lr;
      o.learner.tau = paper.tau;
    }
    return o;
  }
  return absl::InvalidArgumentError(
      fmt::format("unknown preset '{}': expected fast, fast-paper-lr or paper", name));
}

void to_json(nlohmann::json& j, const TrainOptions& options) {
  TrainOptions o = options;
  j = nlohmann::json::object();
  j["preset"] = o.preset;
  j["curriculum"] = o.curriculum;
  ForEachTrainField(o, [&](const char* name, auto& field) { j[name] = field; });
  j["learner"] = o.learner;
}

absl::Status FromJson(const nlohmann::json& j, TrainOptions* o) {
  if (!j.is_object()) return absl::InvalidArgumentError("train options must be a JSON object");
  for (const auto& [key, value] : j.items()) {
    if (key == "learner") {
      if (auto s = FromJson(value, &o->learner); !s.ok()) return s;
      continue;
    }
    if (key == "preset" || key == "curriculum") {
      if (!value.is_string()) return absl::InvalidArgumentError(fmt::format("train option {} must be a string", key));
      (key == "preset" ? o->preset : o->curriculum) = value.get<std::string>();
      continue;
    }
    const absl::Status s = internal::AssignNumber(
        [&](auto&& f) { ForEachTrainField(*o, f); }, key, value, "train");
    if (!s.ok()) return absl::InvalidArgumentError(s.message());
  }
  return o->Validate();
}

struct Trainer::Impl {
  TrainOptions options;
  std::string out_dir;
  env::Curriculum curriculum;
  std::unique_ptr<Learner> learner;
  std::unique_ptr<replay::BatchSource> source;  // the local buffer, or the remote one
  replay::ReplayBuffer* local_replay = nullptr;  // = source in embedded mode, for the actor threads
  PolicyBoard board;
  std::atomic<bool> stop{false};
  std::atomic<int64_t> env_steps{0};
  std::atomic<int64_t> updates{0};  // a copy of learner->updates() for Status()
  double previous_seconds = 0;      // of earlier sessions of a resumed run
  double initial_alpha = 0;         // the status' alpha before the first update
  const Clock::time_point created = Clock::now();

  std::mutex episodes_mu;
  std::deque<env::EpisodeRecord> recent;  // guarded by episodes_mu
  int64_t episodes = 0;                   // guarded by episodes_mu

  // What Status() reports beyond the counters.
  struct Sample {
    Clock::time_point when;
    int64_t updates, env_steps;
    double loop_seconds, wait_seconds;
  };
  mutable std::mutex status_mu;
  UpdateReport last_report;         // guarded by status_mu
  std::deque<Sample> rate_samples;  // guarded by status_mu; one a second over kRateWindow
  double loop_seconds = 0, wait_seconds = 0;  // guarded by status_mu
  double last_policy_lag = 0;                 // guarded by status_mu
  bool done = false;                          // guarded by status_mu
  std::optional<PeriodicEval> best;           // learner thread only

  std::string CheckpointPath() const { return out_dir + "/checkpoint.pt"; }
  std::string BestPath() const { return out_dir + "/best.pt"; }
  int LastStage() const { return static_cast<int>(curriculum.stages().size()) - 1; }
  bool InWarmup() const { return env_steps.load() < options.warmup_steps; }
  void Publish(bool finished);
  void RecordEpisodes(const std::vector<env::EpisodeRecord>& ended);
  void RecentEpisodes(int64_t* count, double* return_mean, double* detection_rate);
  void ActorLoop(int actor_id);
  absl::Status SaveCheckpoint(double seconds);
  EvalOptions EvaluationOptions(int64_t episodes, uint64_t seed_offset) const;
  absl::StatusOr<PeriodicEval> EvaluatePeriodically(double seconds);
  absl::Status FinalEvaluation();
};

void Trainer::Impl::Publish(bool finished) {
  PolicyPublication p;
  p.weights = std::make_shared<const model::WeightsSnapshot>(learner->PolicyWeights());
  p.curriculum_stage = curriculum.StageAt(learner->updates());
  p.detection_scale = curriculum.ScaleAt(learner->updates());
  p.random_actions = InWarmup();
  p.done = finished;
  board.Publish(std::move(p));
}

void Trainer::Impl::RecordEpisodes(const std::vector<env::EpisodeRecord>& ended) {
  std::lock_guard<std::mutex> lock(episodes_mu);
  for (const env::EpisodeRecord& e : ended) {
    recent.push_back(e);
    if (recent.size() > kRecentEpisodes) recent.pop_front();
    ++episodes;
  }
}

void Trainer::Impl::RecentEpisodes(int64_t* count, double* return_mean, double* detection_rate) {
  std::lock_guard<std::mutex> lock(episodes_mu);
  *count = episodes;
  double returns = 0, detected = 0;
  for (const env::EpisodeRecord& e : recent) {
    returns += e.episode_return;
    detected += e.outcome == env::Outcome::kDetected;
  }
  *return_mean = recent.empty() ? 0.0 : returns / recent.size();
  *detection_rate = recent.empty() ? 0.0 : detected / recent.size();
}

void Trainer::Impl::ActorLoop(int actor_id) {
  model::SetTorchThreads(1);
  actor::ActorCoreOptions core_options;
  core_options.network = options.learner.network;
  core_options.env = options.env;
  core_options.envs = options.envs_per_actor;
  core_options.seed = options.learner.seed;
  core_options.id = actor_id;
  std::unique_ptr<actor::ActorCore> core = *actor::ActorCore::Create(core_options);  // validated with options
  int64_t applied = 0;
  replay::Transitions chunk;
  std::vector<env::EpisodeRecord> ended;
  while (!stop.load()) {
    if (board.serial() != applied) {
      const PolicyPublication p = board.Latest();
      (void)core->SetPolicy(*p.weights, p.detection_scale);  // the learner's own network: cannot fail
      applied = p.serial;
    }
    chunk.Clear();
    ended.clear();
    core->Step(InWarmup(), &chunk, &ended);
    env_steps.fetch_add(core->envs());
    if (!ended.empty()) RecordEpisodes(ended);
    int64_t done = 0;
    while (done < chunk.size()) {
      int64_t inserted = 0;
      const absl::Status s = local_replay->Insert(done == 0 ? chunk : chunk.Tail(done),
                                                  Clock::now() + kWaitSlice, &inserted);
      done += inserted;
      if (s.ok() || absl::IsCancelled(s) || stop.load()) break;
    }
  }
}

absl::Status Trainer::Impl::SaveCheckpoint(double seconds) {
  int64_t episode_count;
  {
    std::lock_guard<std::mutex> lock(episodes_mu);
    episode_count = episodes;
  }
  nlohmann::json extra = {{"train_options", options},
                          {"env_steps", env_steps.load()},
                          {"episodes", episode_count},
                          {"seconds", seconds}};
  if (best) extra["best_eval"] = PeriodicEvalJson(*best);
  return learner->Save(CheckpointPath(), extra.dump());
}

EvalOptions Trainer::Impl::EvaluationOptions(int64_t episodes, uint64_t seed_offset) const {
  EvalOptions eval;
  eval.env = options.env;
  eval.env.detection_scale = curriculum.stages().back().detection_scale;
  eval.episodes = episodes;
  eval.seed = options.learner.seed + seed_offset;
  eval.threads = options.eval_threads > 0 ? options.eval_threads : Cores();
  return eval;
}

// Saves the checkpoint, flies it, and copies it to best.pt when it wins.
absl::StatusOr<PeriodicEval> Trainer::Impl::EvaluatePeriodically(double seconds) {
  const auto start = Clock::now();
  if (auto s = SaveCheckpoint(seconds); !s.ok()) return s;
  EvalOptions eval = EvaluationOptions(options.eval_episodes_periodic, kPeriodicEvalSeedOffset);
  eval.uncertainty = false;  // not needed for the criterion; costs a critic pass a step
  absl::StatusOr<EvalResult> result = EvaluateCheckpoint(CheckpointPath(), eval);
  if (!result.ok()) return result.status();
  PeriodicEval e;
  e.update = learner->updates();
  e.curriculum_stage = curriculum.StageAt(e.update);
  e.detection_scale = eval.env.detection_scale;
  e.episodes = result->stats.episodes;
  e.detected = result->stats.detected;
  e.detection_rate = result->stats.detection_rate();
  e.detection_upper95 = result->detection_ci95.second;
  e.return_mean = result->stats.returns.mean;
  e.target_rate = result->stats.target_rate();
  e.timeout_rate = result->stats.timeout_rate();
  if (BetterEvaluation(e, best ? &*best : nullptr, LastStage())) {
    const std::string tmp = BestPath() + ".tmp";
    std::error_code ec;
    std::filesystem::copy_file(CheckpointPath(), tmp, std::filesystem::copy_options::overwrite_existing, ec);
    if (!ec) std::filesystem::rename(tmp, BestPath(), ec);
    if (ec) return absl::UnavailableError(fmt::format("cannot write '{}': {}", BestPath(), ec.message()));
    e.best = true;
    best = e;
    if (auto s = SaveCheckpoint(seconds); !s.ok()) return s;  // records the new best
  }
  e.seconds = std::chrono::duration<double>(Clock::now() - start).count();
  if (e.best) best->seconds = e.seconds;
  return e;
}

// The last checkpoint and best.pt on episodes neither training nor the
// periodic evaluations (which chose best.pt) have seen.
absl::Status Trainer::Impl::FinalEvaluation() {
  if (options.eval_episodes == 0) return absl::OkStatus();
  const EvalOptions eval = EvaluationOptions(options.eval_episodes, kFinalEvalSeedOffset);
  absl::StatusOr<EvalResult> last = EvaluateCheckpoint(CheckpointPath(), eval);
  if (!last.ok()) return last.status();
  nlohmann::json j = EvalResultToJson(*last);
  j["checkpoint"] = CheckpointPath();
  j["update"] = learner->updates();
  j["detection_scale"] = eval.env.detection_scale;
  j["seed"] = eval.seed;
  std::vector<std::pair<std::string, EvalResult>> columns = {
      {fmt::format("last (update {})", learner->updates()), *last}};
  if (best) {
    absl::StatusOr<EvalResult> best_result = EvaluateCheckpoint(BestPath(), eval);
    if (!best_result.ok()) return best_result.status();
    nlohmann::json b = EvalResultToJson(*best_result);
    b["checkpoint"] = BestPath();
    b["update"] = best->update;
    b["periodic_eval"] = PeriodicEvalJson(*best);
    j["best"] = b;
    columns.emplace_back(fmt::format("best.pt (update {})", best->update), *best_result);
  }
  std::ofstream(out_dir + "/eval.json") << j.dump(2) << "\n";
  std::ofstream(out_dir + "/eval.md") << EvalResultToMarkdown(columns) << "\n";
  return absl::OkStatus();
}

Trainer::Trainer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Trainer::~Trainer() = default;

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const TrainOptions& requested,
                                                         const std::string& out_dir, bool resume,
                                                         std::unique_ptr<replay::BatchSource> remote) {
  auto impl = std::make_unique<Impl>();
  impl->out_dir = out_dir;
  impl->options = requested;
  if (resume) {
    nlohmann::json j;
    absl::StatusOr<TrainOptions> read = ReadCheckpointExtra(out_dir, &j);
    if (!read.ok()) return read.status();
    TrainOptions saved = *read;
    // The run's own options win, except how many threads this machine gives it.
    saved.learner.workers = requested.learner.workers;
    saved.eval_threads = requested.eval_threads;
    saved.actor_threads = remote ? 0 : std::max(saved.actor_threads, 1);
    impl->options = saved;
    impl->env_steps = j.at("env_steps").get<int64_t>();
    impl->episodes = j.at("episodes").get<int64_t>();
    impl->previous_seconds = j.at("seconds").get<double>();
    if (j.contains("best_eval")) impl->best = PeriodicEvalFromJson(j.at("best_eval"));
    absl::StatusOr<std::unique_ptr<Learner>> learner =
        Learner::Load(impl->CheckpointPath(), impl->options.learner);
    if (!learner.ok()) return learner.status();
    impl->learner = std::move(*learner);
    if (auto s = TruncateMetrics(out_dir, impl->learner->updates()); !s.ok()) return s;
  } else {
    if (auto s = requested.Validate(); !s.ok()) return s;
    if (std::filesystem::exists(impl->CheckpointPath())) {
      return absl::FailedPreconditionError(fmt::format(
          "'{}' already holds a run ({}); continue it with --resume {} (or --resume-if-exists), or choose "
          "another --out",
          out_dir, impl->CheckpointPath(), out_dir));
    }
    if ((requested.actor_threads == 0) != (remote != nullptr)) {
      return absl::InvalidArgumentError("actor_threads must be 0 exactly when batches come from a remote replay");
    }
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    if (ec) {
      return absl::UnavailableError(fmt::format("cannot create output directory '{}': {}", out_dir, ec.message()));
    }
    absl::StatusOr<std::unique_ptr<Learner>> learner = Learner::Create(requested.learner);
    if (!learner.ok()) return learner.status();
    impl->learner = std::move(*learner);
  }
  impl->updates = impl->learner->updates();
  impl->initial_alpha = impl->learner->alpha();
  impl->curriculum = *env::Curriculum::Parse(impl->options.curriculum);
  if (remote) {
    impl->source = std::move(remote);
  } else {
    replay::ReplayBufferOptions replay_options;
    replay_options.capacity = impl->options.replay_capacity;
    replay_options.seed = common::DeriveSeed({impl->options.learner.seed, kReplayStream});
    replay_options.limiter.samples_per_insert = impl->options.samples_per_insert;
    replay_options.limiter.min_size_to_sample = impl->options.min_replay_size;
    replay_options.limiter.error_buffer = impl->options.ResolvedErrorBuffer();
    replay_options.bounds = TransitionBoundsFor(impl->options.env);
    absl::StatusOr<std::unique_ptr<replay::ReplayBuffer>> replay =
        replay::ReplayBuffer::Create(replay_options);
    if (!replay.ok()) return replay.status();
    impl->local_replay = replay->get();
    impl->source = std::move(*replay);
  }
  impl->Publish(/*finished=*/false);
  return std::unique_ptr<Trainer>(new Trainer(std::move(impl)));
}

absl::StatusOr<TrainOptions> Trainer::ReadRunOptions(const std::string& out_dir) {
  nlohmann::json extra;
  return ReadCheckpointExtra(out_dir, &extra);
}

void Trainer::Stop() {
  impl_->stop.store(true);
  impl_->source->Close();
  impl_->board.Close();
}

void Trainer::ReportEpisodes(int64_t env_steps, const std::vector<env::EpisodeRecord>& episodes) {
  impl_->env_steps.fetch_add(env_steps);
  if (!episodes.empty()) impl_->RecordEpisodes(episodes);
}

TrainStatus Trainer::Status() const {
  Impl& m = *impl_;
  TrainStatus s;
  s.algo = std::string(model::AlgoName(m.options.learner.network.algo));
  s.train_steps = m.updates.load();
  s.total_train_steps = m.options.updates;
  s.env_steps = m.env_steps.load();
  const PolicyPublication p = m.board.Latest();
  s.weights_version = p.weights ? p.weights->version : 0;
  s.actors_connected = m.options.actor_threads;
  const replay::ReplayInfo info = m.source->Info();
  s.replay_size = info.size;
  s.replay_capacity = info.capacity;
  s.curriculum_stage = m.curriculum.StageAt(s.train_steps);
  s.detection_scale = m.curriculum.ScaleAt(s.train_steps);
  m.RecentEpisodes(&s.episodes, &s.recent_return_mean, &s.recent_detection_rate);
  s.uptime_seconds = std::chrono::duration<double>(Clock::now() - m.created).count();
  std::lock_guard<std::mutex> lock(m.status_mu);
  s.alpha = m.last_report.update > 0 ? m.last_report.alpha : m.initial_alpha;
  s.critic_loss = m.last_report.critic_loss;
  s.actor_loss = m.last_report.actor_loss;
  s.epistemic_mean = m.last_report.epistemic_mean;
  s.aleatoric_mean = m.last_report.aleatoric_mean;
  if (m.rate_samples.size() >= 2) {
    const Impl::Sample& a = m.rate_samples.front();
    const double dt = std::chrono::duration<double>(Clock::now() - a.when).count();
    s.updates_per_second = (s.train_steps - a.updates) / dt;
    s.env_steps_per_second = (s.env_steps - a.env_steps) / dt;
  }
  const Impl::Sample since = m.rate_samples.empty() ? Impl::Sample{} : m.rate_samples.front();
  const double looped = m.loop_seconds - since.loop_seconds;
  s.data_wait_share = looped > 0 ? (m.wait_seconds - since.wait_seconds) / looped : 0.0;
  s.policy_lag = m.last_policy_lag;
  s.done = m.done;
  return s;
}

const PolicyBoard& Trainer::board() const { return impl_->board; }

const TrainOptions& Trainer::options() const { return impl_->options; }

absl::Status Trainer::Run(const std::function<void(const TrainProgress&)>& on_progress,
                          const std::function<void(const PeriodicEval&)>& on_eval) {
  Impl& m = *impl_;
  const TrainOptions& o = m.options;
  std::ofstream metrics(m.out_dir + "/metrics.jsonl", std::ios::app);
  if (!metrics) return absl::UnavailableError(fmt::format("cannot write '{}/metrics.jsonl'", m.out_dir));
  std::vector<std::thread> actors;
  for (int a = 0; a < o.actor_threads; ++a) actors.emplace_back(&Impl::ActorLoop, &m, a);

  const auto start = Clock::now();
  // The run's training time so far, earlier sessions included.
  const auto elapsed = [&] { return m.previous_seconds + std::chrono::duration<double>(Clock::now() - start).count(); };
  auto interval_start = start;
  auto last_rate_sample = start - std::chrono::seconds(1);
  int64_t interval_updates = 0, interval_env_start = m.env_steps.load();
  bool published_warmup = m.board.Latest().random_actions;
  UpdateReport sum;
  double sum_lag = 0;
  replay::Transitions batch;
  const replay::TransitionBounds bounds = TransitionBoundsFor(o.env);
  absl::Status status;
  while (m.learner->updates() < o.updates && !m.stop.load()) {
    const auto loop_start = Clock::now();
    if (loop_start - last_rate_sample >= std::chrono::seconds(1)) {
      std::lock_guard<std::mutex> lock(m.status_mu);
      m.rate_samples.push_back({loop_start, m.updates.load(), m.env_steps.load(), m.loop_seconds, m.wait_seconds});
      while (m.rate_samples.size() > 2 && loop_start - m.rate_samples.front().when > kRateWindow) {
        m.rate_samples.pop_front();
      }
      last_rate_sample = loop_start;
    }
    // Remote actors learn that the warm-up is over from a publication.
    if (published_warmup && !m.InWarmup()) {
      m.Publish(/*finished=*/false);
      published_warmup = false;
    }
    const absl::Status sampled = m.source->Sample(o.learner.batch_size, &batch, loop_start + kWaitSlice);
    const auto sampled_at = Clock::now();
    {
      std::lock_guard<std::mutex> lock(m.status_mu);
      const double waited = std::chrono::duration<double>(sampled_at - loop_start).count();
      m.wait_seconds += waited;
      m.loop_seconds += waited;
    }
    if (absl::IsDeadlineExceeded(sampled)) continue;
    if (absl::IsCancelled(sampled)) break;  // closed by Stop()
    if (!sampled.ok()) {
      status = sampled;
      break;
    }
    if (auto valid = replay::ValidateTransitions(batch, bounds); !valid.ok()) {  // a remote replay's, say
      status = absl::DataLossError(fmt::format("batch from the replay refused: {}", std::string(valid.message())));
      break;
    }
    absl::StatusOr<UpdateReport> report = m.learner->Update(batch);
    if (!report.ok()) {
      status = report.status();
      break;
    }
    m.updates.store(report->update);
    double lag = 0;
    for (int64_t v : batch.versions) lag += static_cast<double>(report->update - 1 - v);
    lag /= static_cast<double>(batch.size());
    sum_lag += lag;
    {
      std::lock_guard<std::mutex> lock(m.status_mu);
      m.last_report = *report;
      m.last_policy_lag = lag;
      m.loop_seconds += std::chrono::duration<double>(Clock::now() - sampled_at).count();
    }
    ++interval_updates;
    sum.critic_loss += report->critic_loss;
    sum.actor_loss += report->actor_loss;
    sum.epistemic_mean += report->epistemic_mean;
    sum.aleatoric_mean += report->aleatoric_mean;
    sum.q_mean += report->q_mean;
    sum.log_pi_mean += report->log_pi_mean;
    sum.seconds += report->seconds;
    const int64_t u = report->update;
    if (u % o.push_every == 0) {
      m.Publish(/*finished=*/false);
      published_warmup = m.InWarmup();
    }
    if (u % o.log_every == 0 || u == o.updates) {
      const auto now = Clock::now();
      const double interval = std::chrono::duration<double>(now - interval_start).count();
      TrainProgress p;
      p.updates = u;
      p.total_updates = o.updates;
      p.env_steps = m.env_steps.load();
      p.seconds = m.previous_seconds + std::chrono::duration<double>(now - start).count();
      p.updates_per_second = interval_updates / interval;
      p.env_steps_per_second = (p.env_steps - interval_env_start) / interval;
      p.eta_seconds = (o.updates - u) / std::max(p.updates_per_second, 1e-9);
      m.RecentEpisodes(&p.episodes, &p.recent_return, &p.recent_detection_rate);
      p.curriculum_stage = m.curriculum.StageAt(u);
      p.detection_scale = m.curriculum.ScaleAt(u);
      const double n = interval_updates;
      p.policy_lag = sum_lag / n;
      p.last = {u, sum.critic_loss / n, sum.actor_loss / n, report->alpha, sum.epistemic_mean / n,
                sum.aleatoric_mean / n, sum.q_mean / n, sum.log_pi_mean / n, sum.seconds / n};
      metrics << nlohmann::json{{"update", u},
                                {"env_steps", p.env_steps},
                                {"episodes", p.episodes},
                                {"seconds", p.seconds},
                                {"updates_per_second", p.updates_per_second},
                                {"env_steps_per_second", p.env_steps_per_second},
                                {"critic_loss", p.last.critic_loss},
                                {"actor_loss", p.last.actor_loss},
                                {"alpha", p.last.alpha},
                                {"epistemic_mean", p.last.epistemic_mean},
                                {"aleatoric_mean", p.last.aleatoric_mean},
                                {"q_mean", p.last.q_mean},
                                {"log_pi_mean", p.last.log_pi_mean},
                                {"update_ms", 1e3 * p.last.seconds},
                                {"policy_lag", p.policy_lag},
                                {"recent_return_mean", p.recent_return},
                                {"recent_detection_rate", p.recent_detection_rate},
                                {"detection_scale", p.detection_scale},
                                {"curriculum_stage", p.curriculum_stage}}
                     .dump()
              << std::endl;
      if (on_progress) on_progress(p);
      interval_start = now;
      interval_updates = 0;
      interval_env_start = p.env_steps;
      sum = UpdateReport{};
      sum_lag = 0;
    }
    if (o.eval_every > 0 && u % o.eval_every == 0) {  // saves the checkpoint too
      absl::StatusOr<PeriodicEval> e = m.EvaluatePeriodically(elapsed());
      if (!e.ok()) {
        status = e.status();
        break;
      }
      nlohmann::json row = PeriodicEvalJson(*e);
      row["kind"] = "eval";
      row["best"] = e->best;
      metrics << row.dump() << std::endl;
      if (on_eval) on_eval(*e);
      // The interval's rates count training, not the evaluation.
      interval_start += std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(e->seconds));
    } else if (u % o.checkpoint_every == 0) {
      if (auto s = m.SaveCheckpoint(elapsed()); !s.ok()) {
        status = s;
        break;
      }
    }
  }
  const bool finished = status.ok() && m.learner->updates() >= o.updates;
  if (finished) {
    m.Publish(/*finished=*/true);  // remote actors stop
    std::lock_guard<std::mutex> lock(m.status_mu);
    m.done = true;
  }
  m.stop.store(true);
  m.source->Close();
  for (std::thread& t : actors) t.join();
  if (auto s = m.SaveCheckpoint(elapsed()); !s.ok() && status.ok()) status = s;
  if (!status.ok()) return status;
  if (finished) return m.FinalEvaluation();
  return absl::OkStatus();
}

}  // namespace desac::learner
