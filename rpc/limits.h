// The limits and waits the service's processes share, each defined once.
#pragma once

#include <chrono>

namespace desac::rpc {

// The largest gRPC message a process sends or receives by default (chunks of
// transitions, sampled batches, weights): the replay's cap, which actors'
// chunks and learners' batches must fit. `--max-message-bytes` changes it.
inline constexpr int kDefaultMaxMessageBytes = 16 << 20;

// How long a one-shot call may take (the replay's Info poll, an actor's
// episode report) before it counts as failed and is tried again later.
inline constexpr std::chrono::seconds kUnaryCallDeadline{2};
// How long an actor keeps trying to hand its learner an evaluation's episodes
// (the learner waits for them; TrainOptions::eval_wait_seconds is its side).
inline constexpr std::chrono::seconds kEvaluationReportPatience{60};
// How long a stopping server lets open calls finish before it cancels them.
inline constexpr std::chrono::seconds kShutdownGrace{2};
// How long a finished learner waits for its actors to read the final
// publication before its server goes.
inline constexpr std::chrono::seconds kFinalPublicationWait{2};

}  // namespace desac::rpc
