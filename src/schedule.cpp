#include "wiresim/schedule.hpp"

#include <algorithm>

namespace wiresim {

double predicted_cost(const Scenario& s) {
  const bool sampled = s.controller.kind == ControllerKind::robust &&
                       s.controller.realisation == SwitchRealisation::sampled;
  return s.solver.horizon * (sampled ? 1.0 + 0.1 * s.controller.sample_rate : 1.0);
}

std::vector<int> order_by_predicted_cost(const Study& study, const std::vector<int>& todo) {
  std::vector<std::pair<double, int>> keyed;
  keyed.reserve(todo.size());
  for (int i : todo) keyed.emplace_back(predicted_cost(study.runs.at(i).scenario), i);
  std::stable_sort(keyed.begin(), keyed.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<int> out;
  out.reserve(keyed.size());
  for (const auto& k : keyed) out.push_back(k.second);
  return out;
}

}  // namespace wiresim
