// The run's event list (RunSummary::events), shared by the simulator, the observers and the
// plants (a plant records its own mode changes from Plant::on_witness).
#pragma once

#include "wiresim/results.hpp"

namespace wiresim {

class EventLog {
 public:
  EventLog(RunSummary& summary, int max_recorded) : sum_(summary), max_(max_recorded) {}
  /// Counts every event; keeps the first RunOptions::max_recorded_events.
  void add(double t, EventKind kind, int index, double value) {
    ++sum_.stats.recorded_events;
    if (static_cast<int>(sum_.events.size()) < max_) sum_.events.push_back({t, kind, index, value});
  }

 private:
  RunSummary& sum_;
  int max_;
};

}  // namespace wiresim
