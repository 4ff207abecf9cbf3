#include "guidance.hpp"

#include <cmath>

namespace leadthrough {

VotingSystem::VotingSystem(int buffer, int maj_set, int maj_reset, double force_deadband, double moment_deadband)
    : size_(buffer), maj_set_(maj_set), maj_reset_(maj_reset), deadband_{force_deadband, moment_deadband},
      slots_(buffer, EMPTY) {
  reset();
}

void VotingSystem::reset() {
  std::fill(slots_.begin(), slots_.end(), EMPTY);
  counts.fill(0);
  counts[EMPTY] = size_;
  head_ = 0;
  majority = NO_AXIS;
  vote = NO_AXIS;
}

int VotingSystem::update(const double* mu, bool orient) {
  if (orient != orientation) {
    orientation = orient;
    reset();
  }
  const int o = orient ? 3 : 0;
  const double a0 = std::fabs(mu[o]), a1 = std::fabs(mu[o + 1]), a2 = std::fabs(mu[o + 2]);
  int code;
  double largest;
  if (a0 >= a1) { code = 0; largest = a0; } else { code = 1; largest = a1; }
  if (a2 > largest) { code = 2; largest = a2; }
  if (!(largest > deadband_[orient ? 1 : 0] && std::isfinite(a0 + a1 + a2))) code = BLANK;

  counts[slots_[head_]] -= 1;
  slots_[head_] = code;
  counts[code] += 1;
  head_ = head_ + 1 < size_ ? head_ + 1 : 0;
  vote = code != BLANK ? code : NO_AXIS;

  if (majority != NO_AXIS && counts[majority] < maj_reset_) majority = NO_AXIS;
  if (majority == NO_AXIS) {
    int best = counts[0] >= counts[1] ? 0 : 1;
    if (counts[2] > counts[best]) best = 2;
    if (counts[best] >= maj_set_) majority = best;
  }
  return majority;
}

AxisStateMachine::AxisStateMachine(int max_events) : events_(max_events > 0 ? max_events : 1) { reset(); }

void AxisStateMachine::reset() {
  state = DISABLED;
  axis = NO_AXIS;
  mode = 0;
  entered_axis = false;
  rotation_ = false;
  n.fill(0.0);
}

int AxisStateMachine::update(bool enabled, bool orientation, int majority, bool at_rest, double t, int disable_cause) {
  entered_axis = false;
  if (!enabled) {
    if (state != DISABLED) go(DISABLED, disable_cause, t);
  } else if (state == DISABLED) {
    go(STOP, ENABLED, t);
  } else if (state == STOP) {
    if (majority != NO_AXIS && at_rest) {
      go(TRANSLATE_X + 3 * (orientation ? 1 : 0) + majority, MAJORITY, t);
      entered_axis = true;
    }
  } else if (orientation != rotation_) {
    go(STOP, ORIENTATION_CHANGED, t);
  } else if (majority == NO_AXIS) {
    go(STOP, MAJORITY_LOST, t);
  } else if (majority != axis) {
    go(STOP, MAJORITY_CHANGED, t);
  }
  return state;
}

void AxisStateMachine::record(double t, int from_state, int to_state, int cause) {
  // a bounded deque: the oldest transition is dropped when full (deque(maxlen=...))
  const int cap = static_cast<int>(events_.size());
  if (count_ == cap) { first_ = (first_ + 1) % cap; --count_; }
  events_[(first_ + count_) % cap] = Transition{t, from_state, to_state, cause};
  ++count_;
}

void AxisStateMachine::go(int next, int cause, double t) {
  record(t, state, next, cause);
  state = next;
  n.fill(0.0);
  if (next >= TRANSLATE_X) {
    rotation_ = next >= ROTATE_X;
    axis = (next - TRANSLATE_X) % 3;
    mode = rotation_ ? 2 : 1;
    n[axis + 3 * (rotation_ ? 1 : 0)] = 1.0;
  } else {
    axis = NO_AXIS;
    mode = 0;
  }
}

}  // namespace leadthrough
