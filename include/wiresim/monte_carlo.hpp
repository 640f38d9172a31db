// Statistics of a Monte Carlo study per sweep point (docs/monte-carlo.md): mean and quantiles
// of the tracking errors, and the probability of each physical limit being broken with its
// Wilson and Clopper-Pearson intervals.
#pragma once

#include <array>
#include <string>
#include <utility>
#include <vector>

#include "wiresim/results.hpp"
#include "wiresim/sampling.hpp"
#include "wiresim/study.hpp"

namespace wiresim {

/// The quantile levels reported for every error metric.
inline constexpr std::array<double, 5> kErrorQuantiles{0.05, 0.25, 0.5, 0.75, 0.95};

/// One tracking error over the runs of a point that finished `ok` (a run stopped early has
/// no error over the whole horizon).
struct ErrorStatistics {
  std::string name;  ///< a /summary column: rms_position, max_position, rms_attitude, ...
  std::string unit;
  int runs = 0;
  double mean = 0.0;
  std::array<double, kErrorQuantiles.size()> quantiles{};  ///< type 7 (empirical_quantile)
  double max = 0.0;
};

/// One physical limit over the runs of a point that were simulated (status other than
/// invalid; a run ended early by the solver counts with the time it reached).
struct LimitStatistics {
  std::string name;  ///< slack, stop, pitch_guard
  std::string meaning;
  int broken = 0;
  int runs = 0;
  double fraction = 0.0;                ///< broken / runs (NaN if no run)
  sampling::ProportionInterval wilson;  ///< at MonteCarloSpec::confidence
  sampling::ProportionInterval clopper_pearson;
};

struct PointStatistics {
  int point = 0;
  std::vector<std::pair<std::string, std::string>> swept;  ///< the point's swept values
  int samples = 0;
  int invalid = 0;  ///< drawn scenarios the loader refused (or that could not start)
  int ok = 0;
  int failed = 0;  ///< simulated, status other than ok
  std::vector<ErrorStatistics> errors;
  std::vector<LimitStatistics> limits;
};

/// Per sweep point, from every run's summary in run order (summaries[i] is study.runs[i]'s).
/// Throws std::invalid_argument if the study is not a Monte Carlo study or sizes differ.
std::vector<PointStatistics> monte_carlo_statistics(const Study& study,
                                                    const std::vector<RunSummary>& summaries);

}  // namespace wiresim
