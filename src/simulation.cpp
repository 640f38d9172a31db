// simulate(): the scenario's plant (plants.hpp), resolved once per run, on the simulator
// (simulator.hpp).
#include "wiresim/simulation.hpp"

#include <variant>

#include "wiresim/plants.hpp"
#include "wiresim/simulator.hpp"

namespace wiresim {

RunResult simulate(const Scenario& s, const RunOptions& opt) {
  return std::visit([&](auto plant) { return simulate_on(s, std::move(plant), opt); },
                    make_plant(s));
}

SensitivityResult simulate_sensitivities(const Scenario& s, const std::vector<std::string>& keys,
                                         const RunOptions& opt,
                                         const SensitivityResult::Settings& settings) {
  return std::visit(
      [&](auto plant) {
        return simulate_sensitivities_on(s, std::move(plant), keys, opt, settings);
      },
      make_plant(s));
}

}  // namespace wiresim
