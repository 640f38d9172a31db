// The closed set of plant models (MODEL.md §3-4 ideal; §10 elastic, issue 9). simulate()
// resolves the variant once per run and instantiates the closed loop on the plant's type, so
// nothing in the right-hand side dispatches at run time. Adding a plant: its own header, one
// alternative here and one case in make_plant (see docs/architecture.md).
#pragma once

#include <variant>

#include "wiresim/elastic_plant.hpp"
#include "wiresim/ideal_plant.hpp"

namespace wiresim {

using PlantModel = std::variant<IdealPlant, ElasticPlant>;

/// The plant the scenario asks for (plant.kind).
inline PlantModel make_plant(const Scenario& s) {
  if (s.plant.kind == PlantKind::elastic) return ElasticPlant(s);
  return IdealPlant(s);
}

}  // namespace wiresim
