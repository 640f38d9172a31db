// Sweeps that change nothing (issue 10, "Sweeps that change nothing are warned about"): a swept
// (or Monte Carlo drawn) key that the run's scenario does not use, so that the runs differing
// only in it give identical rows. The study still runs every value; the CLI prints these
// warnings before it runs (docs/study-format.md, "Sweeps").
#pragma once

#include <string>
#include <vector>

#include "wiresim/study.hpp"

namespace wiresim {

/// Whether `key` (a dotted study key, e.g. "loads.body_weight",
/// "controller.boundary_layer.position") has an effect on scenario `s`. false, with `why` set to
/// the setting that makes it inert
/// (`loads.model = "paper"`), for:
///   loads.body_weight                                 unless loads.model is gait, passive or
///   material; loads.cadence, loads.level, loads.foot_lever      unless loads.model is gait or
///   passive; controller.boundary_layer[.position|.attitude]    unless controller.kind = robust and
///                                                     controller.sgn = boundary_layer;
///   controller.sample_rate                            unless controller.sgn = sampled;
///   controller.sample_switching                       unless controller.kind = robust and
///                                                     controller.sgn = sampled.
/// Every other key is taken to have an effect.
bool key_affects(const std::string& key, const Scenario& s, std::string& why);

/// One warning per swept or drawn key that changes nothing in some of the study's runs, e.g.
/// "studies/x.toml:14: the sweep of 'loads.body_weight' changes nothing: loads.model = "paper"
/// does not use it (only gait, passive and material do); every value is run, but the rows of
/// runs that differ only in it will be identical". When only some runs are affected the text
/// says "in N of M runs" and lists the settings. Empty when every swept key matters.
std::vector<std::string> ineffective_sweep_warnings(const Study& study);

}  // namespace wiresim
