// The order in which a distributed executor hands out runs: the most expensive first (longest
// processing time first), so the costliest runs do not start last and leave ranks idle at the
// end (docs/batch.md, "MPI").
#pragma once

#include <vector>

#include "wiresim/scenario.hpp"
#include "wiresim/study.hpp"

namespace wiresim {

/// A run's predicted relative cost: its horizon, times 1 + f_c / 10 for a sampled robust
/// controller (one CVODE restart per controller sample: at f_c = 1 kHz the sampled runs of
/// gait_sweep cost about 100 times a Filippov run of the same horizon). Only the ranking matters.
double predicted_cost(const Scenario& scenario);

/// The run indices of `todo`, most expensive first; equal costs keep their order in `todo`, so the
/// order is a pure function of the study (the same on every rank).
std::vector<int> order_by_predicted_cost(const Study& study, const std::vector<int>& todo);

}  // namespace wiresim
