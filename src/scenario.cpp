#include "wiresim/scenario.hpp"

#include <cmath>
#include <numbers>

#include "wiresim/elastic.hpp"  // rig_geometry (MODEL.md §11)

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

Scenario rig_scenario(ControllerKind kind, SwitchRealisation realisation) {
  // MODEL.md §11, as given: the body, reference and horizon of §9 on the rig's rails, the
  // harmonic walking-assist load, the estimates at the load at t = 0, §11's low gains, and the
  // elastic plant with §10's defaults. studies/rig.toml is the same scenario as a study file.
  Scenario s = paper_scenario();
  s.name = "rig";
  s.geometry = rig_geometry();
  s.loads.model = LoadModel::harmonic;
  s.loads.force_mean = Vec3(33.45, 37.16, 450.0);
  s.loads.force_amplitude = Vec3(0.0, 0.0, 150.0);
  s.loads.torque_mean = Vec3(5.0, 5.0, 0.0);
  s.loads.torque_amplitude = Vec3::Zero();
  s.loads.frequency = std::numbers::pi;
  ControllerSpec& c = s.controller;
  c.kind = kind;
  c.realisation = realisation;
  c.layout = ParameterLayout::paper18;
  c.initial_estimate = {8.0, Vec3(33.45, 37.16, 450.0), Vec3(5.0, 5.0, 0.0), 0.5};
  c.nominal = {8.0, Vec3(33.45, 37.16, 450.0), Vec3(5.0, 5.0, 0.0), 0.0};
  c.bound = {3.0, Vec3(50.0, 50.0, 200.0), Vec3(10.0, 10.0, 10.0), 0.0};
  c.bounds_source = RobustBoundsSource::explicit_;
  c.lambda = Vec6::Constant(5.0);
  c.kd << 300, 300, 300, 8, 8, 8;
  c.adaptation_rate = {10.0, Vec3::Constant(1e3), Vec3::Constant(20.0), 0.1};
  c.eta << 5, 5, 5, 1, 1, 1;
  c.boundary_layer << 0.2, 0.2, 0.2, 2.0, 2.0, 2.0;
  s.plant.kind = PlantKind::elastic;
  return s;
}

}  // namespace wiresim
