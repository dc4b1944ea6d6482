#include "rpc/convert.h"

#include <cmath>
#include <cstring>
#include <string>
#include <type_traits>

#include "fmt/format.h"

namespace desac::rpc {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "tensors travel as the host's float bytes");

replay::Transitions FromProto(const v1::TransitionChunk& c) {
  replay::Transitions t;
  t.observation_size = c.observation_size();
  t.action_size = c.action_size();
  t.observations.assign(c.observations().begin(), c.observations().end());
  t.actions.assign(c.actions().begin(), c.actions().end());
  t.rewards.assign(c.rewards().begin(), c.rewards().end());
  t.next_observations.assign(c.next_observations().begin(), c.next_observations().end());
  t.terminated.assign(c.terminated().begin(), c.terminated().end());
  t.versions.assign(c.versions().begin(), c.versions().end());
  return t;
}

void ToProto(const replay::Transitions& t, v1::TransitionChunk* c) {
  c->Clear();
  c->set_observation_size(t.observation_size);
  c->set_action_size(t.action_size);
  c->mutable_observations()->Add(t.observations.begin(), t.observations.end());
  c->mutable_actions()->Add(t.actions.begin(), t.actions.end());
  c->mutable_rewards()->Add(t.rewards.begin(), t.rewards.end());
  c->mutable_next_observations()->Add(t.next_observations.begin(), t.next_observations.end());
  for (uint8_t v : t.terminated) c->add_terminated(v != 0);
  c->mutable_versions()->Add(t.versions.begin(), t.versions.end());
}

void ToProto(const actor::Policy& p, const model::NetworkOptions& network, v1::Weights* out) {
  out->Clear();
  out->set_version(p.weights ? p.weights->version : 0);
  out->set_curriculum_stage(p.curriculum_stage);
  out->mutable_env_parameters()->insert(p.env_parameters.begin(), p.env_parameters.end());
  out->set_random_actions(p.random_actions);
  out->set_done(p.done);
  if (p.evaluation) {
    out->mutable_evaluation()->set_id(p.evaluation->id);
    out->mutable_evaluation()->set_episodes(static_cast<int32_t>(p.evaluation->episodes));
    out->mutable_evaluation()->set_seed(p.evaluation->seed);
  }
  out->mutable_network()->set_algo(std::string(model::AlgoName(network.algo)));
  out->mutable_network()->set_hidden(network.hidden);
  out->mutable_network()->set_layers(network.layers);
  out->mutable_network()->set_observation_size(network.observation_size);
  out->mutable_network()->set_action_size(network.action_size);
  if (!p.weights) return;
  for (const model::NamedTensor& t : p.weights->tensors) {
    v1::Tensor* w = out->add_tensors();
    w->set_name(t.name);
    w->mutable_shape()->Add(t.shape.begin(), t.shape.end());
    w->set_dtype("float32");
    w->set_data(t.values.data(), t.values.size() * sizeof(float));
  }
}

absl::StatusOr<model::WeightsSnapshot> WeightsFromProto(const v1::Weights& w) {
  model::WeightsSnapshot snapshot;
  snapshot.version = w.version();
  for (const v1::Tensor& t : w.tensors()) {
    if (t.dtype() != "float32") {
      return absl::InvalidArgumentError(fmt::format("tensor '{}': dtype '{}', expected float32", t.name(), t.dtype()));
    }
    int64_t elements = 1;
    for (int64_t d : t.shape()) {
      if (d < 0) return absl::InvalidArgumentError(fmt::format("tensor '{}': negative dimension {}", t.name(), d));
      elements *= d;
    }
    if (t.data().size() != static_cast<size_t>(elements) * sizeof(float)) {
      return absl::InvalidArgumentError(
          fmt::format("tensor '{}': {} bytes for {} float32 values", t.name(), t.data().size(), elements));
    }
    model::NamedTensor& out = snapshot.tensors.emplace_back();
    out.name = t.name();
    out.shape.assign(t.shape().begin(), t.shape().end());
    out.values.resize(elements);
    std::memcpy(out.values.data(), t.data().data(), t.data().size());
  }
  return snapshot;
}

absl::StatusOr<model::NetworkOptions> NetworkFromProto(const v1::NetworkShape& shape) {
  absl::StatusOr<model::Algo> algo = model::ParseAlgo(shape.algo());
  if (!algo.ok()) return algo.status();
  model::NetworkOptions network;
  network.algo = *algo;
  network.hidden = shape.hidden();
  network.layers = shape.layers();
  network.observation_size = shape.observation_size();
  network.action_size = shape.action_size();
  if (auto s = network.Validate(); !s.ok()) return s;
  return network;
}

void ToProto(int actor_id, int64_t env_steps, const std::vector<env::EpisodeRecord>& episodes, v1::EpisodeReport* out) {
  out->Clear();
  out->set_actor_id(actor_id);
  out->set_env_steps(env_steps);
  for (const env::EpisodeRecord& e : episodes) {
    v1::Episode* p = out->add_episodes();
    p->set_episode_return(e.episode_return);
    p->set_length(e.length);
    p->set_outcome(static_cast<v1::Outcome>(e.outcome));  // the same numbers
  }
}

absl::StatusOr<std::vector<env::EpisodeRecord>> EpisodesFromProto(const v1::EpisodeReport& report,
                                                                  const env::OutputBounds& bounds) {
  // Far more than an actor steps between two reports (seconds apart), far
  // less than what would wrap the learner's counter.
  constexpr int64_t kMaxEnvStepsPerReport = 1'000'000'000;
  if (report.actor_id() < 0) {
    return absl::InvalidArgumentError(fmt::format("actor_id must be >= 0, got {}", report.actor_id()));
  }
  if (report.env_steps() < 0 || report.env_steps() > kMaxEnvStepsPerReport) {
    return absl::InvalidArgumentError(
        fmt::format("env_steps must be in [0, {}], got {}", kMaxEnvStepsPerReport, report.env_steps()));
  }
  if (report.evaluation_id() < 0) {
    return absl::InvalidArgumentError(fmt::format("evaluation_id must be >= 0, got {}", report.evaluation_id()));
  }
  // An evaluation's steps are not training steps: it reports none.
  if (report.evaluation_id() == 0 && report.episodes_size() > report.env_steps()) {
    return absl::InvalidArgumentError(fmt::format("episodes: {} ended in {} env_steps (each takes a step)",
                                                  report.episodes_size(), report.env_steps()));
  }
  std::vector<env::EpisodeRecord> episodes;
  episodes.reserve(report.episodes_size());
  for (int i = 0; i < report.episodes_size(); ++i) {
    const v1::Episode& e = report.episodes(i);
    if (e.outcome() != v1::OUTCOME_TARGET && e.outcome() != v1::OUTCOME_DETECTED &&
        e.outcome() != v1::OUTCOME_TIMEOUT && e.outcome() != v1::OUTCOME_TERMINATED) {
      return absl::InvalidArgumentError(fmt::format(
          "episode {}: outcome {} is not target, detected, timeout or terminated", i, static_cast<int>(e.outcome())));
    }
    if (e.length() < 1 || e.length() > bounds.time_limit) {
      return absl::InvalidArgumentError(
          fmt::format("episode {}: length {} is outside [1, {}]", i, e.length(), bounds.time_limit));
    }
    const double low = bounds.min_return - 0.001 * std::abs(bounds.min_return) - 1e-6,
                 high = bounds.max_return + 0.001 * std::abs(bounds.max_return) + 1e-6;
    if (!(e.episode_return() >= low && e.episode_return() <= high)) {
      return absl::InvalidArgumentError(fmt::format("episode {}: return {} is outside [{}, {}]", i, e.episode_return(),
                                                    bounds.min_return, bounds.max_return));
    }
    episodes.push_back({e.episode_return(), e.length(), static_cast<env::Outcome>(e.outcome())});
  }
  return episodes;
}

namespace {

using google::protobuf::FieldDescriptor;

// Copies each field that ForEach lists into the proto field of the same name
// (a test checks that every one exists with its type), and back.
template <typename Struct, typename ForEach>
void StructToProto(const Struct& s, google::protobuf::Message* out, ForEach&& for_each) {
  out->Clear();
  const google::protobuf::Reflection* r = out->GetReflection();
  for_each(s, [&](const char* name, const auto& v) {
    const FieldDescriptor* fd = out->GetDescriptor()->FindFieldByName(name);
    using T = std::decay_t<decltype(v)>;
    if constexpr (std::is_same_v<T, std::string>)
      r->SetString(out, fd, v);
    else if constexpr (std::is_same_v<T, bool>)
      r->SetBool(out, fd, v);
    else if constexpr (std::is_same_v<T, int>)
      r->SetInt32(out, fd, v);
    else if constexpr (std::is_same_v<T, int64_t>)
      r->SetInt64(out, fd, v);
    else if constexpr (std::is_same_v<T, float>)
      r->SetFloat(out, fd, v);
    else
      r->SetDouble(out, fd, v);
  });
}

template <typename Struct, typename ForEach>
Struct StructFromProto(const google::protobuf::Message& in, ForEach&& for_each) {
  Struct s;
  const google::protobuf::Reflection* r = in.GetReflection();
  for_each(s, [&](const char* name, auto& v) {
    const FieldDescriptor* fd = in.GetDescriptor()->FindFieldByName(name);
    using T = std::decay_t<decltype(v)>;
    if constexpr (std::is_same_v<T, std::string>)
      v = r->GetString(in, fd);
    else if constexpr (std::is_same_v<T, bool>)
      v = r->GetBool(in, fd);
    else if constexpr (std::is_same_v<T, int>)
      v = r->GetInt32(in, fd);
    else if constexpr (std::is_same_v<T, int64_t>)
      v = r->GetInt64(in, fd);
    else if constexpr (std::is_same_v<T, float>)
      v = r->GetFloat(in, fd);
    else
      v = r->GetDouble(in, fd);
  });
  return s;
}

constexpr auto kStatusFields = [](auto& s, auto&& f) { job::ForEachStatusField(s, f); };
constexpr auto kReplayInfoFields = [](auto& i, auto&& f) { replay::ForEachReplayInfoField(i, f); };

}  // namespace

void ToProto(const job::TrainStatus& s, v1::Status* out) { StructToProto(s, out, kStatusFields); }

job::TrainStatus FromProto(const v1::Status& in) { return StructFromProto<job::TrainStatus>(in, kStatusFields); }

void ToProto(const replay::ReplayInfo& i, v1::ReplayInfo* out) { StructToProto(i, out, kReplayInfoFields); }

replay::ReplayInfo FromProto(const v1::ReplayInfo& in) {
  return StructFromProto<replay::ReplayInfo>(in, kReplayInfoFields);
}

}  // namespace desac::rpc
