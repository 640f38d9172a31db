// One name table per scenario enum: the study file's spellings, which are also the names the
// results file records (/parameters) and `wiresim keys` lists. The loader, the HDF5 writer and
// the key listing all read these tables; a value missing from its table is a programming error
// (std::logic_error), never a silent fallback to another name.
//
// Adding an enum: declare its table below and an `enum_names(E)` overload returning it.
#pragma once

#include <array>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <string_view>

#include "wiresim/loads.hpp"
#include "wiresim/regressor.hpp"
#include "wiresim/scenario.hpp"

namespace wiresim {

template <class E>
struct EnumName {
  E value;
  std::string_view name;
};

inline constexpr std::array<EnumName<ControllerKind>, 2> kControllerKindNames{{
    {ControllerKind::adaptive, "adaptive"},
    {ControllerKind::robust, "robust"},
}};
inline constexpr std::array<EnumName<SwitchRealisation>, 3> kSwitchRealisationNames{{
    {SwitchRealisation::filippov, "filippov"},
    {SwitchRealisation::boundary_layer, "boundary_layer"},
    {SwitchRealisation::sampled, "sampled"},
}};
inline constexpr std::array<EnumName<RobustBoundsSource>, 2> kRobustBoundsSourceNames{{
    {RobustBoundsSource::explicit_, "explicit"},
    {RobustBoundsSource::envelope, "envelope"},
}};
inline constexpr std::array<EnumName<IntegratorMethod>, 5> kIntegratorMethodNames{{
    {IntegratorMethod::automatic, "auto"},
    {IntegratorMethod::bdf, "bdf"},
    {IntegratorMethod::adams, "adams"},
    {IntegratorMethod::erk, "erk"},
    {IntegratorMethod::dirk, "dirk"},
}};
inline constexpr std::array<EnumName<LinearSolverKind>, 4> kLinearSolverKindNames{{
    {LinearSolverKind::automatic, "auto"},
    {LinearSolverKind::sundials, "sundials"},
    {LinearSolverKind::eigen, "eigen"},
    {LinearSolverKind::schur, "schur"},
}};
inline constexpr std::array<EnumName<WireSolveKind>, 2> kWireSolveKindNames{{
    {WireSolveKind::reduced, "reduced"},
    {WireSolveKind::full, "full"},
}};
inline constexpr std::array<EnumName<LoadModel>, 6> kLoadModelNames{{
    {LoadModel::paper, "paper"},
    {LoadModel::gait, "gait"},
    {LoadModel::passive, "passive"},
    {LoadModel::material, "material"},
    {LoadModel::table, "table"},
    {LoadModel::harmonic, "harmonic"},
}};
inline constexpr std::array<EnumName<ParameterLayout>, 2> kParameterLayoutNames{{
    {ParameterLayout::paper18, "paper18"},
    {ParameterLayout::minimal13, "minimal13"},
}};
inline constexpr std::array<EnumName<ParameterGroup>, 4> kParameterGroupNames{{
    {ParameterGroup::mass, "mass"},
    {ParameterGroup::force, "force"},
    {ParameterGroup::torque, "torque"},
    {ParameterGroup::inertia, "inertia"},
}};

inline constexpr std::array<EnumName<PlantKind>, 2> kPlantKindNames{{
    {PlantKind::ideal, "ideal"},
    {PlantKind::elastic, "elastic"},
}};
constexpr std::span<const EnumName<PlantKind>> enum_names(PlantKind) { return kPlantKindNames; }

inline constexpr std::array<EnumName<ComputationDelay>, 2> kComputationDelayNames{{
    {ComputationDelay::none, "none"},
    {ComputationDelay::one_sample, "one_sample"},
}};
constexpr std::span<const EnumName<ComputationDelay>> enum_names(ComputationDelay) {
  return kComputationDelayNames;
}

inline constexpr std::array<EnumName<SampleSwitching>, 2> kSampleSwitchingNames{{
    {SampleSwitching::sgn, "sgn"},
    {SampleSwitching::boundary_layer, "boundary_layer"},
}};
constexpr std::span<const EnumName<SampleSwitching>> enum_names(SampleSwitching) {
  return kSampleSwitchingNames;
}

constexpr std::span<const EnumName<ControllerKind>> enum_names(ControllerKind) {
  return kControllerKindNames;
}
constexpr std::span<const EnumName<SwitchRealisation>> enum_names(SwitchRealisation) {
  return kSwitchRealisationNames;
}
constexpr std::span<const EnumName<RobustBoundsSource>> enum_names(RobustBoundsSource) {
  return kRobustBoundsSourceNames;
}
constexpr std::span<const EnumName<IntegratorMethod>> enum_names(IntegratorMethod) {
  return kIntegratorMethodNames;
}
constexpr std::span<const EnumName<LinearSolverKind>> enum_names(LinearSolverKind) {
  return kLinearSolverKindNames;
}
constexpr std::span<const EnumName<WireSolveKind>> enum_names(WireSolveKind) {
  return kWireSolveKindNames;
}
constexpr std::span<const EnumName<LoadModel>> enum_names(LoadModel) { return kLoadModelNames; }
constexpr std::span<const EnumName<ParameterLayout>> enum_names(ParameterLayout) {
  return kParameterLayoutNames;
}
constexpr std::span<const EnumName<ParameterGroup>> enum_names(ParameterGroup) {
  return kParameterGroupNames;
}

/// The name of an enum value; a value absent from its table throws std::logic_error.
template <class E>
std::string_view enum_name(E value) {
  for (const EnumName<E>& n : enum_names(E{}))
    if (n.value == value) return n.name;
  throw std::logic_error("an enum value has no entry in its name table (enum_names.hpp)");
}

/// The value named `name`, if any.
template <class E>
std::optional<E> enum_value(std::string_view name) {
  for (const EnumName<E>& n : enum_names(E{}))
    if (n.name == name) return n.value;
  return std::nullopt;
}

/// "a, b, c": the valid names, for messages and `wiresim keys`.
template <class E>
std::string enum_choices() {
  std::string out;
  for (const EnumName<E>& n : enum_names(E{})) {
    if (!out.empty()) out += ", ";
    out += n.name;
  }
  return out;
}

}  // namespace wiresim
