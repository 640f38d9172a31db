#include "wiresim/monte_carlo.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace wiresim {

namespace {

struct ErrorMetric {
  const char* name;
  const char* unit;
  double TrackingMetrics::*member;
};
// Over the whole horizon (MODEL.md, "Defaults and metrics").
constexpr ErrorMetric kErrorMetrics[] = {
    {"rms_position", "m", &TrackingMetrics::rms_position},
    {"max_position", "m", &TrackingMetrics::max_position},
    {"rms_attitude", "rad", &TrackingMetrics::rms_attitude},
    {"max_attitude", "rad", &TrackingMetrics::max_attitude},
};

struct Limit {
  const char* name;
  const char* meaning;
  bool (*broken)(const RunSummary&);
};

bool any(const std::array<int, 3>& v) { return v[0] > 0 || v[1] > 0 || v[2] > 0; }
bool any(const std::array<double, 3>& v) { return v[0] > 0.0 || v[1] > 0.0 || v[2] > 0.0; }

// On the ideal plant (MODEL.md §3-4) the limits are the commands': a commanded tension below
// zero, a commanded trolley position outside its travel. On the elastic plant (§10) the wires
// cannot push and the trolleys cannot pass their stops, so the ideal plant's flags never trip
// there: what is counted is what the rig did (RunSummary::rig): an actual wire went slack, a
// trolley arrived at a stop, a tension command was clipped at the pretension floor.
constexpr Limit kLimits[] = {
    {"slack",
     "a wire went slack (ideal plant: a commanded tension went negative; elastic plant: an "
     "actual wire lost its tension)",
     [](const RunSummary& r) {
       return !r.assumptions.wires_pulling ||
              (r.rig.present && (any(r.rig.slack_events) || any(r.rig.slack_time)));
     }},
    {"stop",
     "a trolley hit its stop (ideal plant: a commanded trolley position left its travel; "
     "elastic plant: a trolley arrived at a rail end)",
     [](const RunSummary& r) {
       return !r.assumptions.trolleys_on_rails ||
              (r.rig.present && (any(r.rig.arrivals) || any(r.rig.stop_time)));
     }},
    {"clipped",
     "a tension command was clipped at the pretension floor (elastic plant only; never on "
     "the ideal plant)",
     [](const RunSummary& r) {
       return r.rig.present && (any(r.rig.clipped_intervals) || any(r.rig.clipped_time));
     }},
    {"pitch_guard", "|pitch| reached the guard (the run was stopped there)",
     [](const RunSummary& r) {
       return r.status == RunStatus::pitch_guard || !r.assumptions.pitch_ok;
     }},
    {"plant_limit",
     "the plant left its physical range (elastic plant: a winch wound its wire in; the run "
     "ended there)",
     [](const RunSummary& r) { return r.status == RunStatus::plant_limit; }},
    {"failed", "the run did not finish ok (any status other than ok)",
     [](const RunSummary& r) { return r.status != RunStatus::ok; }},
};

}  // namespace

std::vector<PointStatistics> monte_carlo_statistics(const Study& study,
                                                    const std::vector<RunSummary>& summaries) {
  const MonteCarloSpec& mc = study.monte_carlo;
  if (!mc.enabled) throw std::invalid_argument("not a Monte Carlo study");
  if (summaries.size() != study.runs.size())
    throw std::invalid_argument("monte_carlo_statistics: one summary per run is needed");
  std::vector<PointStatistics> out;
  for (int p = 0; p < mc.points; ++p) {
    PointStatistics ps;
    ps.point = p;
    const std::size_t first = static_cast<std::size_t>(p) * mc.samples;
    for (const auto& kv : study.runs[first].swept) {
      const bool drawn =
          std::any_of(mc.keys.begin(), mc.keys.end(),
                      [&](const sampling::SampledKey& k) { return k.key == kv.first; });
      if (!drawn) ps.swept.push_back(kv);
    }
    std::vector<const RunSummary*> ran, ok;
    for (std::size_t i = first; i < first + mc.samples; ++i) {
      const RunSummary& r = summaries[i];
      ++ps.samples;
      if (r.status == RunStatus::invalid) {
        ++ps.invalid;
        continue;
      }
      ran.push_back(&r);
      if (r.status == RunStatus::ok)
        ok.push_back(&r);
      else
        ++ps.failed;
    }
    ps.ok = static_cast<int>(ok.size());
    for (const ErrorMetric& m : kErrorMetrics) {
      ErrorStatistics e;
      e.name = m.name;
      e.unit = m.unit;
      std::vector<double> v;
      for (const RunSummary* r : ok) v.push_back(r->metrics.*m.member);
      std::sort(v.begin(), v.end());
      e.runs = static_cast<int>(v.size());
      const double nan = std::numeric_limits<double>::quiet_NaN();
      double sum = 0.0;
      for (double x : v) sum += x;
      e.mean = v.empty() ? nan : sum / static_cast<double>(v.size());
      for (std::size_t q = 0; q < kErrorQuantiles.size(); ++q)
        e.quantiles[q] = sampling::empirical_quantile(v, kErrorQuantiles[q]);
      e.max = v.empty() ? nan : v.back();
      ps.errors.push_back(std::move(e));
    }
    for (const Limit& l : kLimits) {
      LimitStatistics s;
      s.name = l.name;
      s.meaning = l.meaning;
      s.runs = static_cast<int>(ran.size());
      for (const RunSummary* r : ran) s.broken += l.broken(*r) ? 1 : 0;
      if (s.runs > 0) {
        s.fraction = static_cast<double>(s.broken) / s.runs;
        s.wilson = sampling::wilson_interval(s.broken, s.runs, mc.confidence);
        s.clopper_pearson = sampling::clopper_pearson_interval(s.broken, s.runs, mc.confidence);
      } else {
        s.fraction = std::numeric_limits<double>::quiet_NaN();
      }
      ps.limits.push_back(std::move(s));
    }
    out.push_back(std::move(ps));
  }
  return out;
}

}  // namespace wiresim
