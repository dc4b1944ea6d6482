#include "rpc/convert.h"

namespace desac::rpc {

replay::Transitions FromProto(const v1::TransitionChunk& c) {
  replay::Transitions t;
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
  c->mutable_observations()->Add(t.observations.begin(), t.observations.end());
  c->mutable_actions()->Add(t.actions.begin(), t.actions.end());
  c->mutable_rewards()->Add(t.rewards.begin(), t.rewards.end());
  c->mutable_next_observations()->Add(t.next_observations.begin(), t.next_observations.end());
  for (uint8_t v : t.terminated) c->add_terminated(v != 0);
  c->mutable_versions()->Add(t.versions.begin(), t.versions.end());
}

}  // namespace desac::rpc
