// The wire forms of proto/desac.proto and the project's own types. Transitions
// are not checked here (replay::ValidateTransitions checks what arrives);
// weights and episode reports are, since nothing downstream checks them.
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "actor/actor_loop.h"
#include "desac.pb.h"
#include "env/rollout.h"
#include "job/train_status.h"
#include "model/model_options.h"
#include "model/weights.h"
#include "replay/batch_source.h"
#include "replay/transitions.h"

namespace desac::rpc {

replay::Transitions FromProto(const v1::TransitionChunk& chunk);
void ToProto(const replay::Transitions& t, v1::TransitionChunk* chunk);

void ToProto(const replay::ReplayInfo& info, v1::ReplayInfo* out);
replay::ReplayInfo FromProto(const v1::ReplayInfo& info);

// Tensors as float32 raw little-endian bytes.
void ToProto(const actor::Policy& p, const model::NetworkOptions& network, v1::Weights* out);
// InvalidArgument naming the tensor if a dtype is not float32 or the bytes do
// not match the shape.
absl::StatusOr<model::WeightsSnapshot> WeightsFromProto(const v1::Weights& w);
// InvalidArgument for an unknown algo or bad sizes.
absl::StatusOr<model::NetworkOptions> NetworkFromProto(const v1::NetworkShape& shape);

void ToProto(int actor_id, int64_t env_steps, const std::vector<env::EpisodeRecord>& episodes, v1::EpisodeReport* out);
// InvalidArgument naming the field: env_steps outside [0, 10^9] or (a
// training report, evaluation_id 0) fewer than the episodes that ended in
// them, a negative evaluation_id, an outcome that is not an end, a length
// outside [1, T], a return outside [min_return, max_return] (each widened by 0.1% and 1e-6) of `bounds`.
absl::StatusOr<std::vector<env::EpisodeRecord>> EpisodesFromProto(const v1::EpisodeReport& report,
                                                                  const env::OutputBounds& bounds);

// Field by field through job::ForEachStatusField, by name (the proto's
// names are the list's).
void ToProto(const job::TrainStatus& s, v1::Status* out);
job::TrainStatus FromProto(const v1::Status& s);

}  // namespace desac::rpc
