// Transitions between their wire form (desac.v1.TransitionChunk) and the
// replay library's arrays. Nothing is checked here: replay::ValidateTransitions
// checks lengths and values of what arrives.
#pragma once

#include "desac.pb.h"
#include "replay/transitions.h"

namespace desac::rpc {

replay::Transitions FromProto(const v1::TransitionChunk& chunk);
void ToProto(const replay::Transitions& t, v1::TransitionChunk* chunk);

}  // namespace desac::rpc
