#include "learner/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "common/random.h"
#include "env/curriculum.h"
#include "env/vec_env.h"
#include "fmt/format.h"
#include "learner/evaluation.h"
#include "learner/json_fields.h"
#include "model/agent.h"
#include "nlohmann/json.hpp"
#include "replay/replay_buffer.h"

namespace desac::learner {
namespace {

using Clock = std::chrono::steady_clock;
constexpr uint64_t kActorStream = 0x6163746f72ULL;
constexpr uint64_t kReplayStream = 0x7265706c6179ULL;
constexpr int kRecentEpisodes = 100;
constexpr auto kWaitSlice = std::chrono::milliseconds(200);  // how often blocked loops look at stop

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
  f("time_limit", o.env.time_limit);
}

int Cores() { return std::max(1u, std::thread::hardware_concurrency()); }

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
      {actor_threads >= 1, "actor_threads must be >= 1"},
      {envs_per_actor >= 1, "envs_per_actor must be >= 1"},
      {push_every >= 1, "push_every must be >= 1"},
      {log_every >= 1, "log_every must be >= 1"},
      {checkpoint_every >= 1, "checkpoint_every must be >= 1"},
      {eval_episodes >= 0, "eval_episodes must be >= 0"},
      {eval_threads >= 0, "eval_threads must be >= 0 (0 = cores)"},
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

absl::StatusOr<TrainOptions> PresetOptions(std::string_view name) {
  TrainOptions o;
  o.preset = std::string(name);
  if (name == "paper") return o;  // every default is the paper's
  if (name == "fast") {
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
    return o;
  }
  return absl::InvalidArgumentError(fmt::format("unknown preset '{}': expected fast or paper", name));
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
  std::unique_ptr<replay::ReplayBuffer> replay;
  std::atomic<bool> stop{false};
  std::atomic<int64_t> env_steps{0};
  double previous_seconds = 0;  // of earlier sessions of a resumed run

  // The weights and curriculum stage the actors should use.
  std::mutex published_mu;
  std::shared_ptr<const model::WeightsSnapshot> published;  // guarded by published_mu
  float published_scale = 1.0f;                              // guarded by published_mu
  std::atomic<int64_t> published_version{-1};

  std::mutex episodes_mu;
  std::deque<env::EpisodeRecord> recent;  // guarded by episodes_mu
  int64_t episodes = 0;                   // guarded by episodes_mu

  std::string CheckpointPath() const { return out_dir + "/checkpoint.pt"; }
  void Publish();
  void ActorLoop(int actor_id);
  absl::Status SaveCheckpoint(double seconds);
  absl::Status FinalEvaluation();
};

void Trainer::Impl::Publish() {
  auto weights = std::make_shared<const model::WeightsSnapshot>(learner->PolicyWeights());
  std::lock_guard<std::mutex> lock(published_mu);
  published = weights;
  published_scale = curriculum.ScaleAt(learner->updates());
  published_version.store(weights->version);
}

void Trainer::Impl::ActorLoop(int actor_id) {
  model::SetTorchThreads(1);
  const uint64_t seed = options.learner.seed;
  const int k = options.envs_per_actor;
  std::unique_ptr<model::Agent> agent =
      *model::Agent::Create(options.learner.network,
                            common::DeriveSeed({seed, kActorStream, static_cast<uint64_t>(actor_id)}));
  env::VecEnv envs = *env::VecEnv::Create(options.env, k, seed, static_cast<uint64_t>(actor_id));
  common::Random warmup_random(common::DeriveSeed({seed, kActorStream, static_cast<uint64_t>(actor_id), 1}));
  std::vector<float> actions(k), observations(k * kObservationSize);
  int64_t applied = -1;
  replay::Transitions chunk;
  while (!stop.load()) {
    if (published_version.load() != applied) {
      std::shared_ptr<const model::WeightsSnapshot> weights;
      float scale;
      {
        std::lock_guard<std::mutex> lock(published_mu);
        weights = published;
        scale = published_scale;
      }
      (void)agent->SetPolicyWeights(*weights);  // same network as the learner's: cannot fail
      envs.set_detection_scale(scale);
      applied = weights->version;
    }
    std::copy_n(envs.observations(), k * kObservationSize, observations.begin());
    if (env_steps.load() < options.warmup_steps) {
      for (float& a : actions) a = warmup_random.Uniform(-1.0f, 1.0f);
    } else {
      agent->Act(observations.data(), k, /*deterministic=*/false, actions.data());
    }
    envs.Step(actions.data());
    chunk.Clear();
    for (int i = 0; i < k; ++i) {
      const bool ended = envs.outcomes()[i] != env::Outcome::kRunning;
      const float* next = (ended ? envs.final_observations() : envs.observations()) + i * kObservationSize;
      chunk.Append(&observations[i * kObservationSize], actions[i], envs.rewards()[i], next,
                   envs.terminated()[i] != 0, applied);
    }
    env_steps.fetch_add(k);
    if (envs.episodes_ended() > 0) {
      std::lock_guard<std::mutex> lock(episodes_mu);
      for (int i = 0; i < k; ++i) {
        if (envs.outcomes()[i] == env::Outcome::kRunning) continue;
        recent.push_back({envs.final_returns()[i], envs.final_lengths()[i], envs.outcomes()[i]});
        if (recent.size() > kRecentEpisodes) recent.pop_front();
        ++episodes;
      }
    }
    int64_t done = 0;
    while (done < chunk.size()) {
      int64_t inserted = 0;
      const absl::Status s = replay->Insert(done == 0 ? chunk : chunk.Tail(done),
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
  const nlohmann::json extra = {{"train_options", options},
                                {"env_steps", env_steps.load()},
                                {"episodes", episode_count},
                                {"seconds", seconds}};
  return learner->Save(CheckpointPath(), extra.dump());
}

absl::Status Trainer::Impl::FinalEvaluation() {
  if (options.eval_episodes == 0) return absl::OkStatus();
  EvalOptions eval;
  eval.env = options.env;
  eval.env.detection_scale = curriculum.stages().back().detection_scale;
  eval.episodes = options.eval_episodes;
  eval.seed = options.learner.seed + 1'000'000;  // episodes unseen in training
  eval.threads = options.eval_threads > 0 ? options.eval_threads : Cores();
  absl::StatusOr<EvalResult> result = EvaluateCheckpoint(CheckpointPath(), eval);
  if (!result.ok()) return result.status();
  nlohmann::json j = EvalResultToJson(*result);
  j["checkpoint"] = CheckpointPath();
  j["detection_scale"] = eval.env.detection_scale;
  j["seed"] = eval.seed;
  std::ofstream(out_dir + "/eval.json") << j.dump(2) << "\n";
  std::ofstream(out_dir + "/eval.md") << EvalResultToMarkdown({{"this run", *result}}) << "\n";
  return absl::OkStatus();
}

Trainer::Trainer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Trainer::~Trainer() = default;

absl::StatusOr<std::unique_ptr<Trainer>> Trainer::Create(const TrainOptions& requested,
                                                         const std::string& out_dir, bool resume) {
  auto impl = std::make_unique<Impl>();
  impl->out_dir = out_dir;
  impl->options = requested;
  if (resume) {
    absl::StatusOr<std::string> extra = Learner::ReadExtra(impl->CheckpointPath());
    if (!extra.ok()) return extra.status();
    const nlohmann::json j = nlohmann::json::parse(*extra);
    TrainOptions saved;
    if (auto s = FromJson(j.at("train_options"), &saved); !s.ok()) return s;
    // The run's own options win, except how many threads this machine gives it.
    saved.learner.workers = requested.learner.workers;
    saved.learner.intra_op_threads = requested.learner.intra_op_threads;
    saved.eval_threads = requested.eval_threads;
    impl->options = saved;
    impl->env_steps = j.at("env_steps").get<int64_t>();
    impl->episodes = j.at("episodes").get<int64_t>();
    impl->previous_seconds = j.at("seconds").get<double>();
    absl::StatusOr<std::unique_ptr<Learner>> learner =
        Learner::Load(impl->CheckpointPath(), impl->options.learner);
    if (!learner.ok()) return learner.status();
    impl->learner = std::move(*learner);
  } else {
    if (auto s = requested.Validate(); !s.ok()) return s;
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    if (ec) {
      return absl::UnavailableError(fmt::format("cannot create output directory '{}': {}", out_dir, ec.message()));
    }
    absl::StatusOr<std::unique_ptr<Learner>> learner = Learner::Create(requested.learner);
    if (!learner.ok()) return learner.status();
    impl->learner = std::move(*learner);
  }
  impl->curriculum = *env::Curriculum::Parse(impl->options.curriculum);
  replay::ReplayBufferOptions replay_options;
  replay_options.capacity = impl->options.replay_capacity;
  replay_options.seed = common::DeriveSeed({impl->options.learner.seed, kReplayStream});
  replay_options.limiter.samples_per_insert = impl->options.samples_per_insert;
  replay_options.limiter.min_size_to_sample = impl->options.min_replay_size;
  replay_options.limiter.error_buffer = impl->options.ResolvedErrorBuffer();
  absl::StatusOr<std::unique_ptr<replay::ReplayBuffer>> replay =
      replay::ReplayBuffer::Create(replay_options);
  if (!replay.ok()) return replay.status();
  impl->replay = std::move(*replay);
  return std::unique_ptr<Trainer>(new Trainer(std::move(impl)));
}

void Trainer::Stop() {
  impl_->stop.store(true);
  impl_->replay->Close();
}

const TrainOptions& Trainer::options() const { return impl_->options; }

absl::Status Trainer::Run(const std::function<void(const TrainProgress&)>& on_progress) {
  Impl& m = *impl_;
  const TrainOptions& o = m.options;
  std::ofstream metrics(m.out_dir + "/metrics.jsonl", std::ios::app);
  if (!metrics) return absl::UnavailableError(fmt::format("cannot write '{}/metrics.jsonl'", m.out_dir));
  m.Publish();
  std::vector<std::thread> actors;
  for (int a = 0; a < o.actor_threads; ++a) actors.emplace_back(&Impl::ActorLoop, &m, a);

  const auto start = Clock::now();
  auto interval_start = start;
  int64_t interval_updates = 0, interval_env_start = m.env_steps.load();
  UpdateReport sum;
  replay::Transitions batch;
  absl::Status status;
  while (m.learner->updates() < o.updates && !m.stop.load()) {
    const absl::Status sampled = m.replay->Sample(o.learner.batch_size, &batch, Clock::now() + kWaitSlice);
    if (absl::IsDeadlineExceeded(sampled)) continue;
    if (!sampled.ok()) break;  // closed by Stop()
    absl::StatusOr<UpdateReport> report = m.learner->Update(batch);
    if (!report.ok()) {
      status = report.status();
      break;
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
    if (u % o.push_every == 0) m.Publish();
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
      {
        std::lock_guard<std::mutex> lock(m.episodes_mu);
        p.episodes = m.episodes;
        double returns = 0, detected = 0;
        for (const env::EpisodeRecord& e : m.recent) {
          returns += e.episode_return;
          detected += e.outcome == env::Outcome::kDetected;
        }
        if (!m.recent.empty()) {
          p.recent_return = returns / m.recent.size();
          p.recent_detection_rate = detected / m.recent.size();
        }
      }
      p.curriculum_stage = m.curriculum.StageAt(u);
      p.detection_scale = m.curriculum.ScaleAt(u);
      const double n = interval_updates;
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
    }
    if (u % o.checkpoint_every == 0) {
      const double seconds = m.previous_seconds + std::chrono::duration<double>(Clock::now() - start).count();
      if (auto s = m.SaveCheckpoint(seconds); !s.ok()) {
        status = s;
        break;
      }
    }
  }
  m.stop.store(true);
  m.replay->Close();
  for (std::thread& t : actors) t.join();
  const double seconds = m.previous_seconds + std::chrono::duration<double>(Clock::now() - start).count();
  if (auto s = m.SaveCheckpoint(seconds); !s.ok() && status.ok()) status = s;
  if (!status.ok()) return status;
  if (m.learner->updates() >= o.updates) return m.FinalEvaluation();
  return absl::OkStatus();
}

}  // namespace desac::learner
