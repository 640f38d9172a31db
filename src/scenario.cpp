#include "wiresim/scenario.hpp"

#include <cmath>

namespace wiresim {

Geometry paper_geometry() {
  // MODEL.md §9: rails at ceiling height z = -1.5 m (z down), attachments 0.3 m below the CoM.
  Geometry g;
  const double r2 = std::sqrt(0.5);
  g.rails[0] = {Vec3(0.0, 0.0, -1.5), Vec3(1.0, 0.0, 0.0), -3.0, 10.0};
  g.rails[1] = {Vec3(-0.5, 0.0, -1.5), Vec3(0.0, 1.0, 0.0), -3.0, 10.0};
  g.rails[2] = {Vec3(0.0, 7.0, -1.5), Vec3(r2, r2, 0.0), -3.0, 10.0};
  g.attachments = {Vec3(0.866, 0.5, 0.3), Vec3(-0.866, 0.5, 0.3), Vec3(0.0, -1.0, 0.3)};
  return g;
}

Scenario paper_scenario() {
  Scenario s;
  s.name = "paper";
  s.geometry = paper_geometry();
  s.body = Body{};
  s.reference.start << 0.5, 1.0, 1.0, 0.0, 0.0, 0.0;
  s.reference.goal << 5.0, 6.0, 1.0, 0.1, 0.3, 0.7;
  s.reference.duration = 8.0;
  s.loads.model = LoadModel::paper;
  s.loads.body_weight = 1000.0;
  return s;
}

}  // namespace wiresim
