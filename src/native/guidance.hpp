// Voting system (Sec. 3.2) and the axis state machine (Fig. 3): the native twins of
// leadthrough/guidance/voting.py and state_machine.py (same names, same rules; those modules'
// docstrings are the specification). No allocation after construction.
#pragma once
#include <array>
#include <vector>

namespace leadthrough {

constexpr int NO_AXIS = -1;

class VotingSystem {
 public:
  VotingSystem(int buffer, int maj_set, int maj_reset, double force_deadband, double moment_deadband);
  void reset();
  int update(const double* mu, bool orientation);   // majority 0..2 or NO_AXIS
  int filled() const { return size_ - counts[EMPTY]; }

  int majority = NO_AXIS, vote = NO_AXIS;
  bool orientation = false;
  std::array<long, 5> counts{};   // X, Y, Z, blank, empty

 private:
  static constexpr int BLANK = 3, EMPTY = 4;
  int size_, maj_set_, maj_reset_;
  double deadband_[2];
  std::vector<int> slots_;
  int head_ = 0;
};

enum State : int { DISABLED = 0, STOP = 1, TRANSLATE_X = 2, TRANSLATE_Y = 3, TRANSLATE_Z = 4,
                   ROTATE_X = 5, ROTATE_Y = 6, ROTATE_Z = 7 };

// causes, indexed as CAUSES in leadthrough/guidance/native.py
enum Cause : int { ENABLE_RELEASED = 0, SUPERVISOR = 1, ENABLED = 2, MAJORITY = 3, MAJORITY_LOST = 4,
                   MAJORITY_CHANGED = 5, ORIENTATION_CHANGED = 6 };

struct Transition {
  double t;
  int from_state, to_state, cause;
};

class AxisStateMachine {
 public:
  explicit AxisStateMachine(int max_events = 1024);
  void reset();
  int update(bool enabled, bool orientation, int majority, bool at_rest, double t, int disable_cause);
  // transitions since the last pop, oldest first, into out (returns the count)
  int pending() const { return count_; }
  const Transition& event(int i) const { return events_[(first_ + i) % events_.size()]; }
  void clear_events() { first_ = 0; count_ = 0; }
  // a transition made outside the machine (plain mode, controller.cpp): queued like the
  // machine's own, the state is not changed
  void record(double t, int from_state, int to_state, int cause);

  int state = DISABLED, axis = NO_AXIS, mode = 0;   // mode: 0 none, 1 translation, 2 rotation
  bool entered_axis = false;
  std::array<double, 6> n{};

 private:
  void go(int next, int cause, double t);
  bool rotation_ = false;
  std::vector<Transition> events_;
  int first_ = 0, count_ = 0;
};

}  // namespace leadthrough
