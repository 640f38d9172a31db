// The simulator: one run of a closed loop (closed_loop.hpp) on the integrator layer
// (integrator.hpp), with the switching unit (switching.hpp) deciding modes at events and the
// observers (observers.hpp) fed at every grid sample, restart and event. It knows the order of
// things in a run, not the physics: every equation is in the closed loop and its plant.
//
// One run (MODEL.md §7):
//   t = 0: initial modes (every component with s_i = 0 tested for sliding), the first controller
//          sample, the plant's state from the first commands, the integrator, the witnesses.
//   loop:  one integrator step (CV_ONE_STEP) to the next stop time (sample, plant stop,
//          horizon); the 1 ms grid points inside it from dense output; then by outcome:
//          root      -> stop witnesses end the run; report witnesses feed the wire monitor;
//                       plant witnesses change plant modes; switching witnesses re-decide the
//                       modes (box LCP), check for chattering; restart
//          stop time -> controller sample (sampled realisation) or plant stop; restart
//   end:   solver statistics, sliding time, metrics, the plant's report.
// A header (a template on the plant) so that tests can run it on a plant of their own;
// simulate() (simulation.cpp) picks the plant from the scenario.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <concepts>
#include <cstdio>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "wiresim/closed_loop.hpp"
#include "wiresim/event_log.hpp"
#include "wiresim/integrator.hpp"
#include "wiresim/observers.hpp"
#include "wiresim/simulation.hpp"

namespace wiresim {

// The closed loop as the integrator sees it (OdeSystem's user data).
namespace detail {
struct StopRun {};  // ends a run early; the summary already says why

template <class Loop>
struct Bound {
  const Loop* loop;
  const typename Loop::Context* ctx;
  static int rhs(double t, const double* y, double* ydot, void* user) {
    const auto* b = static_cast<const Bound*>(user);
    b->loop->rhs(*b->ctx, t, y, ydot);
    return 0;
  }
  static int roots(double t, const double* y, double* g, void* user) {
    const auto* b = static_cast<const Bound*>(user);
    b->loop->roots(*b->ctx, t, y, g);
    return 0;
  }
  static int jacobian(double t, const double* y, const double*, double* jac, void* user) {
    const auto* b = static_cast<const Bound*>(user);
    b->loop->jacobian(*b->ctx, t, y, jac);
    return 0;
  }
};

// Forward sensitivities on a plant with an exact part (Plant::kSensitivityJacobian, the elastic
// plant): the nominal evaluation at the last (t, y) the sensitivity RHS saw (its commands'
// branch and wire solve), kept across the calls CVODES makes there (the staggered corrector's
// iterations), and the directions' storage, sized once for the N parameters.
template <class Loop, bool = Loop::kSensitivityJacobian>
struct SensExact {
  SensExact(int, int) {}
  void invalidate() {}
};
template <class Loop>
struct SensExact<Loop, true> {
  using P = typename Loop::PlantType;
  SensExact(int n, int params)
      : y(static_cast<std::size_t>(n)),
        dy(static_cast<std::size_t>(params)),
        du(static_cast<std::size_t>(params)),
        out(static_cast<std::size_t>(params)) {}
  void invalidate() { valid = false; }
  bool valid = false;
  double t = 0.0;
  std::vector<double> y;
  Evaluation ev;
  typename P::SensBranch branch;
  typename Loop::WireSolve wires;
  std::vector<typename P::SensStateVec> dy;
  std::vector<typename P::SensCommandVec> du;
  std::vector<typename P::SensStateVec> out;
};

// Forward sensitivities (docs/tuning.md): the right-hand side reads the tuned gains from the
// parameter array p that CVODES perturbs in place for its difference quotients; a perturbed
// p_j is set in the law for that one evaluation and the nominal value restored after it, so
// every other evaluation (roots, observers, modes) sees the nominal gains.
template <class Loop>
struct SensBound {
  Loop* loop;
  const typename Loop::Context* ctx;
  const GainParameter* gains;
  const double* nominal;
  double* p;
  int n;
  double* ya;  // scratch, state size each
  double* yb;
  double* fa;
  double* fb;
  SensExact<Loop>* exact;
  // The relative step of the directional differences below: eps = 1e-5 in p_j (error
  // ~ eps^2 + rounding / eps, both ~1e-10 of the scaled sensitivity p_j s_j). CVODES' own
  // quotients scale the y step by the error weights, which at atol 1e-13 makes it so small
  // that rounding dominates (docs/tuning.md).
  double step(int j) const { return 1e-5 * (nominal[j] != 0.0 ? std::abs(nominal[j]) : 1.0); }
  void perturb(const double* y, const double* s, double h) {
    const int ny = loop->state_size();
    for (int i = 0; i < ny; ++i) {
      ya[i] = y[i] + h * s[i];
      yb[i] = y[i] - h * s[i];
    }
  }
  // ds_j/dt = f_y s_j + f_p_j for the m parameters j0 .. j0 + m - 1 (s[k], sdot[k] those of
  // j0 + k). On a plant with an exact part the body's and the plant's rows are exact, f_y s_j
  // + f_u du_j by automatic differentiation along the m directions at once; du_j, the
  // commands' directional derivative along (s_j, e_j), and the estimates' rows are central
  // differences. Otherwise each ds_j/dt is ONE directional central difference of f along
  // (s_j, e_j).
  void sensitivities(double t, const double* y, int j0, int m, const double* const* s,
                     double* const* sdot) {
    const int ny = loop->state_size();
    if constexpr (Loop::kSensitivityJacobian) {
      using P = typename Loop::PlantType;
      constexpr int R = P::kSensRows;
      SensExact<Loop>& x = *exact;
      if (!x.valid || x.t != t || !std::equal(y, y + ny, x.y.begin())) {
        loop->sensitivity_nominal(*ctx, t, y, x.ev, x.branch, x.wires);
        std::copy(y, y + ny, x.y.begin());
        x.t = t;
        x.valid = true;
      }
      const bool rates = ny > R;
      for (int k = 0; k < m; ++k) {
        const int j = j0 + k;
        const double h = step(j);
        perturb(y, s[k], h);
        typename P::SensCommandVec ca, cb;
        loop->set_gain(gains[j], nominal[j] + h);
        loop->sensitivity_commands(*ctx, t, ya, x.branch, x.wires, ca, rates ? fa + R : nullptr);
        loop->set_gain(gains[j], nominal[j] - h);
        loop->sensitivity_commands(*ctx, t, yb, x.branch, x.wires, cb, rates ? fb + R : nullptr);
        loop->set_gain(gains[j], nominal[j]);
        x.du[k] = (ca - cb) / (2.0 * h);
        x.dy[k] = Eigen::Map<const Eigen::Matrix<double, R, 1>>(s[k]);
        for (int i = R; i < ny; ++i) sdot[k][i] = (fa[i] - fb[i]) / (2.0 * h);
      }
      loop->sensitivity_directions(*ctx, x.ev, t, y, m, x.dy.data(), x.du.data(), x.out.data());
      for (int k = 0; k < m; ++k) {
        Eigen::Map<Eigen::Matrix<double, R, 1>> rows(sdot[k]);
        rows = x.out[k];
      }
      return;
    }
    for (int k = 0; k < m; ++k) {
      const int j = j0 + k;
      const double h = step(j);
      perturb(y, s[k], h);
      loop->set_gain(gains[j], nominal[j] + h);
      loop->rhs(*ctx, t, ya, fa);
      loop->set_gain(gains[j], nominal[j] - h);
      loop->rhs(*ctx, t, yb, fb);
      loop->set_gain(gains[j], nominal[j]);
      for (int i = 0; i < ny; ++i) sdot[k][i] = (fa[i] - fb[i]) / (2.0 * h);
    }
  }
  // OdeSystem::sens_rhs: one parameter.
  static int sens_rhs(double t, const double* y, const double*, int j, const double* s,
                      double* sdot, void* user) {
    static_cast<SensBound*>(user)->sensitivities(t, y, j, 1, &s, &sdot);
    return 0;
  }
  // OdeSystem::sens_rhs_all: the parameters j0 .. j0 + m - 1 at once (the exact rows' one pass).
  static int sens_rhs_all(double t, const double* y, int j0, int m, const double* const* s,
                          double* const* sdot, void* user) {
    auto* b = static_cast<SensBound*>(user);
    if (j0 < 0 || m < 0 || j0 + m > b->n) return -1;
    b->sensitivities(t, y, j0, m, s, sdot);
    return 0;
  }
  static int rhs(double t, const double* y, double* ydot, void* user) {
    auto* b = static_cast<SensBound*>(user);
    bool moved = false;
    for (int j = 0; j < b->n; ++j)
      if (b->p[j] != b->nominal[j]) b->loop->set_gain(b->gains[j], b->p[j]), moved = true;
    b->loop->rhs(*b->ctx, t, y, ydot);
    if (moved)
      for (int j = 0; j < b->n; ++j)
        if (b->p[j] != b->nominal[j]) b->loop->set_gain(b->gains[j], b->nominal[j]);
    return 0;
  }
  static int roots(double t, const double* y, double* g, void* user) {
    const auto* b = static_cast<const SensBound*>(user);
    b->loop->roots(*b->ctx, t, y, g);
    return 0;
  }
  static int jacobian(double t, const double* y, const double*, double* jac, void* user) {
    const auto* b = static_cast<const SensBound*>(user);
    b->loop->jacobian(*b->ctx, t, y, jac);
    return 0;
  }
};
}  // namespace detail

/// What a run with forward sensitivities computes besides the run itself: on the output grid
/// (times t), dq/dp_j (6 per parameter) and d(signed tension)/dp_j (3 per parameter).
struct SensitivityResult {
  /// How CVODES computes them (input; docs/tuning.md, "Cost of one gradient").
  struct Settings {
    bool error_control = true;  ///< sensitivities in the local error test (CVodeSetSensErrCon)
    bool staggered = false;     ///< CV_STAGGERED corrector instead of CV_SIMULTANEOUS
  } settings;
  RunResult run;
  std::vector<std::string> keys;
  std::vector<double> p;  ///< the parameter values (the law's gains)
  std::vector<double> t;
  std::vector<double> dq;        ///< [k][j][6]
  std::vector<double> dtension;  ///< [k][j][3]
  /// Every located root with its event time's derivatives dtau/dp_j (the witness that fired:
  /// the first mode-changing one; NaN where the witness grazes and f does not jump).
  struct Event {
    double t = 0.0;
    std::string witness;
    std::vector<double> dtau;
  };
  std::vector<Event> events;
  int n() const { return static_cast<int>(keys.size()); }
  double pose(std::size_t k, int j, int i) const { return dq[(k * keys.size() + j) * 6 + i]; }
  double tension(std::size_t k, int j, int i) const {
    return dtension[(k * keys.size() + j) * 3 + i];
  }
};

/// One run of the closed loop on `Plant`: the order of things (initial modes, samples,
/// restarts, events, observers), none of the physics.
template <class Plant>
class Simulator {
 public:
  using Loop = ClosedLoop<Plant>;

  /// `sens`: forward sensitivities with respect to its `keys` (tuned gains), written into it
  /// (the smooth realisations only: adaptive, boundary layer; std::invalid_argument else).
  Simulator(const Scenario& s, const RunOptions& opt, Plant plant, RunResult& result,
            SensitivityResult* sens = nullptr)
      : s_(s),
        sum_(result.summary),
        result_(result),
        sys_(s, std::move(plant)),
        ctx_(sys_.make_context()),
        bound_{&sys_, &ctx_},
        method_(effective_method(s)),
        sens_(sens),
        gains_(make_gains(sens)),
        nominal_(gain_values()),
        p_(nominal_),
        pbar_(gain_scales()),
        scratch_(sens ? 4 * static_cast<std::size_t>(sys_.state_size()) : 0),
        sens_exact_(sys_.state_size(), static_cast<int>(gains_.size())),
        sbound_{&sys_,
                &ctx_,
                gains_.data(),
                nominal_.data(),
                p_.data(),
                static_cast<int>(gains_.size()),
                scratch_.data(),
                scratch_.data() + sys_.state_size(),
                scratch_.data() + 2 * sys_.state_size(),
                scratch_.data() + 3 * sys_.state_size(),
                &sens_exact_},
        integ_(make_integrator(ode_system(), integrator_options())),
        y_(integ_->state()),
        grid_(s),
        events_(sum_, opt.max_recorded_events),
        wires_(s.geometry, sum_.assumptions, events_),
        bounds_(s, sys_.law(), sys_.load(), sum_.assumptions, Grid::kRate),
        recorder_(s, sys_.law(), grid_.n_out, opt.record_series, plant_specs(), plant_count()),
        sliding_(sum_.sliding_time),
        chatter_(s.solver),
        stops_(sys_.stop_times()) {
    if (sens_) {
      sens_->p = nominal_;
      work_.resize(static_cast<std::size_t>(sys_.state_size()));
      fminus_.resize(work_.size());
      fplus_.resize(work_.size());
      yminus_.resize(work_.size());
      changed_.resize(work_.size());
    }
  }

  /// Runs to the horizon or to the first failure; the summary and the series are in the
  /// RunResult given to the constructor.
  void run() {
    sys_.initial_state(ctx_, y_);
    if (std::abs(y_[sys_.layout().pose.offset + 4]) >= s_.pitch_guard)  // pitch
      throw std::invalid_argument("the initial pitch is at or beyond the pitch guard");
    try {
      start();
      while (next_k_ <= grid_.n_metric)
        if (!advance()) break;
    } catch (const IntegratorError& e) {
      fail(std::string(e.what()), t_);
    } catch (const detail::StopRun&) {
      // status and message already set
    }
    finish();
  }

 private:
  // The fixed 1 ms metric grid and the output grid on it (MODEL.md, "Defaults and metrics").
  struct Grid {
    static constexpr double kRate = 1000.0;
    long n_metric, out_every;
    std::size_t n_out;
    explicit Grid(const Scenario& s) {
      const double dt = 1.0 / kRate;
      // Grid points within the horizon (a horizon between two points ends at the one before).
      n_metric = static_cast<long>(std::floor(s.solver.horizon / dt + 1e-9));
      out_every = std::max(1L, std::lround(s.output.interval / dt));
      n_out = static_cast<std::size_t>(n_metric / out_every + 1);
    }
    static double time(long k) { return static_cast<double>(k) / kRate; }
  };

  // t_k = k / f_c exactly (MODEL.md §7: never floor(t f_c) inside the right-hand side).
  double sample_time(long k) const { return static_cast<double>(k) / s_.controller.sample_rate; }

  OdeSystem ode_system() {
    OdeSystem o;
    o.size = sys_.state_size();
    o.roots = sys_.witness_count();
    o.rhs = &detail::Bound<Loop>::rhs;
    o.root_values = &detail::Bound<Loop>::roots;
    if constexpr (Loop::kExactJacobian) o.jacobian = &detail::Bound<Loop>::jacobian;
    o.user = &bound_;
    if (sens_) {
      o.rhs = &detail::SensBound<Loop>::rhs;
      o.sens_rhs = &detail::SensBound<Loop>::sens_rhs;
      if constexpr (Loop::kSensitivityJacobian)
        o.sens_rhs_all = &detail::SensBound<Loop>::sens_rhs_all;
      o.root_values = &detail::SensBound<Loop>::roots;
      if constexpr (Loop::kExactJacobian) o.jacobian = &detail::SensBound<Loop>::jacobian;
      o.user = &sbound_;
      o.params = p_.data();
      o.param_scales = pbar_.data();
      o.n_params = static_cast<int>(p_.size());
    }
    return o;
  }

  IntegratorOptions integrator_options() const {
    IntegratorOptions o;
    o.method = effective_method(s_);
    o.rtol = s_.solver.rtol;
    o.atol = s_.solver.atol;
    std::vector<double> atol(sys_.state_size());
    if (sys_.absolute_tolerances(s_.solver.atol, atol.data())) o.atol_vector = std::move(atol);
    o.max_step = s_.solver.max_step;
    o.jacobian = Loop::kExactJacobian && !s_.solver.difference_quotient_jacobian
                     ? JacobianKind::exact
                     : JacobianKind::difference_quotient;
    o.linear_solver = effective_linear_solver(s_);
    o.unit_block = sys_.layout().estimates.size;
    o.fast_kernels = s_.solver.fast_kernels;
    o.max_order = s_.solver.max_order;
    o.lsetup_frequency = s_.solver.lsetup_frequency;
    o.jac_eval_frequency = s_.solver.jac_eval_frequency;
    o.nonlin_conv_coef = s_.solver.nonlin_conv_coef;
    o.hermite_degree = s_.solver.hermite_degree >= 0       ? s_.solver.hermite_degree
                       : o.method == IntegratorMethod::erk ? 3
                                                           : -1;
    o.sensitivities = sens_ != nullptr;
    if (sens_) {
      o.sens_error_control = sens_->settings.error_control;
      o.sens_staggered = sens_->settings.staggered;
    }
    return o;
  }

  std::vector<GainParameter> make_gains(const SensitivityResult* sens) const {
    std::vector<GainParameter> g;
    if (!sens) return g;
    if (sys_.sampled())
      throw std::invalid_argument(
          "forward sensitivities need a smooth realisation: the sampled controller's sgn(s_k) "
          "and held samples make the run a non-differentiable function of the gains");
    if (sys_.switching() && sys_.realisation() != SwitchRealisation::boundary_layer)
      throw std::invalid_argument(
          "forward sensitivities need a smooth realisation: use the boundary-layer robust "
          "controller (the exact sgn jumps and slides)");
    if (sens->keys.empty()) throw std::invalid_argument("forward sensitivities for no key");
    for (const auto& k : sens->keys) {
      g.push_back(gain_parameter(k));
      if constexpr (!requires { Plant::kLengthState; })
        if (g.back().kind == GainParameter::Kind::initial_length)
          throw std::invalid_argument("'" + k + "': the " + std::string(Plant::kName) +
                                      " plant has no wire length state (plant.kind = elastic)");
    }
    return g;
  }
  std::vector<double> gain_values() const {
    std::vector<double> v;
    for (const auto& g : gains_) v.push_back(gain_value(sys_.law(), g));
    return v;
  }
  std::vector<double> gain_scales() const {
    std::vector<double> v;
    for (double x : nominal_) v.push_back(x != 0.0 ? std::abs(x) : 1.0);
    return v;
  }

  const ChannelSpec* plant_specs() const {
    const ChannelSpec* specs = nullptr;
    sys_.plant().channels(specs);
    return specs;
  }
  int plant_count() const {
    const ChannelSpec* specs = nullptr;
    return sys_.plant().channels(specs);
  }

  // t = 0: the initial modes (every component with s_i = 0 is tested for sliding, MODEL.md
  // §7), the first controller sample, the plant's state from the first commands, then the
  // integrator.
  void start() {
    ModeChange ch[6];
    const int nc = sys_.decide_modes(ctx_, 0.0, y_, 0, true, ch);
    for (int c = 0; c < nc; ++c) events_.add(0.0, ch[c].kind, ch[c].index, ch[c].value);
    sliding_.account(0, ctx_.modes.sliding, 0.0);
    if (sys_.sampled()) {
      sample_dt_ = 1.0 / s_.controller.sample_rate;
      sum_.assumptions.projection_clips += sys_.sample(ctx_, 0.0, y_, sample_dt_);
    }
    sys_.initialise_plant(ctx_, y_);
    if (sens_) {
      // An initial state as a parameter (initial.wire_length.i): its value is L_i(0).
      if constexpr (requires { Plant::kLengthState; })
        for (std::size_t j = 0; j < gains_.size(); ++j)
          if (gains_[j].kind == GainParameter::Kind::initial_length) {
            const double v = y_[length_state(gains_[j])];
            nominal_[j] = p_[j] = sens_->p[j] = v;
            pbar_[j] = v != 0.0 ? std::abs(v) : 1.0;
          }
      initial_sensitivities();
    }
    try {
      integ_->initialise(0.0);
      declare_witnesses();
    } catch (const std::exception& e) {
      throw std::invalid_argument(
          std::string(is_one_step(method_) ? "cannot set up ARKODE: " : "cannot set up CVODE: ") +
          e.what());
    }
    observe_grid(0.0, 0, y_, false);
    check_wires(0.0);
  }

  // --- forward sensitivities (docs/tuning.md) ---------------------------------------------
  // Relative step of the directional differences below (tensions on the output grid, root
  // functions at events, the plant's initial state): central, so O(1e-10) relative error.
  static constexpr double kDirStep = 1e-5;

  // The index of L_i in y for initial.wire_length.i.
  int length_state(const GainParameter& g) const {
    if constexpr (requires { Plant::kLengthState; })
      return sys_.layout().plant.offset + Plant::kLengthState + g.wire;
    else
      return (void)g, -1;
  }

  // s_j(0) = dy(0)/dp_j: the body's initial state does not depend on the gains; a plant's
  // initial state from the first commands may (the elastic plant: L(0) = L*(0)), so it is
  // differenced through the same sequence as start() (modes, initialise_plant).
  // An initial state as the parameter (initial.wire_length.i) has s(0) = e_{L_i}.
  void initial_sensitivities() {
    const int n = sys_.state_size();
    for (std::size_t j = 0; j < gains_.size(); ++j) {
      double* sj = integ_->sensitivity(static_cast<int>(j));
      for (int i = 0; i < n; ++i) sj[i] = 0.0;
      if (gains_[j].kind == GainParameter::Kind::initial_length) {
        sj[length_state(gains_[j])] = 1.0;  // s(0) = dy(0)/dL_i(0) = e_{L_i}
        continue;
      }
      if constexpr (Plant::kStates > 0) {
        const double h = kDirStep * pbar_[j];
        for (int side = 1; side >= -1; side -= 2) {
          sys_.set_gain(gains_[j], nominal_[j] + side * h);
          auto c = sys_.make_context();
          double* yy = side > 0 ? fplus_.data() : fminus_.data();
          sys_.initial_state(c, yy);
          ModeChange ch[6];
          sys_.decide_modes(c, 0.0, yy, 0, true, ch);
          sys_.initialise_plant(c, yy);
        }
        sys_.set_gain(gains_[j], nominal_[j]);
        for (int i = 0; i < n; ++i) sj[i] = (fplus_[i] - fminus_[i]) / (2.0 * h);
      }
    }
  }

  // On the output grid: dq/dp_j from s_j, and d(signed tension)/dp_j as the directional
  // central difference of the tensions along (s_j, e_j) (they depend on y and on the gains).
  void observe_sensitivities(double t, const double* y, bool dense) {
    const int n = sys_.state_size();
    const int po = sys_.layout().pose.offset;
    sens_->t.push_back(t);
    for (std::size_t j = 0; j < gains_.size(); ++j) {
      const int jj = static_cast<int>(j);
      const double* sj = dense ? integ_->interpolate_sensitivity(t, jj) : integ_->sensitivity(jj);
      for (int i = 0; i < 6; ++i) sens_->dq.push_back(sj[po + i]);
      const double h = kDirStep * pbar_[j];
      double ten[2][3];
      for (int side = 0; side < 2; ++side) {
        const double sg = side == 0 ? 1.0 : -1.0;
        for (int i = 0; i < n; ++i) work_[i] = y[i] + sg * h * sj[i];
        sys_.set_gain(gains_[j], nominal_[j] + sg * h);
        const Evaluation ev = sys_.evaluate(ctx_, t, work_.data(), true);
        const auto w = sys_.wires(ctx_, ev, t, work_.data());
        for (int i = 0; i < 3; ++i) ten[side][i] = w[i].signed_tension;
      }
      sys_.set_gain(gains_[j], nominal_[j]);
      for (int i = 0; i < 3; ++i) sens_->dtension.push_back((ten[0][i] - ten[1][i]) / (2.0 * h));
    }
  }

  // The sensitivities' jump at a restart (issue 12, docs/tuning.md), with the modes and the
  // state before it (`before`, yminus_) and after it (ctx_, y_). At an event at tau (a located
  // root of the witness g that fired: the first mode-changing one if several fired at once):
  //   dtau/dp = -(g_y s- + g_p) / (g_y f- + g_t),
  //   s+ = h_y s- + h_p + (h_y f- + h_t - f+) dtau/dp,
  // with f- = f(tau, y-) in the modes before and f+ = f(tau, y+) in the modes after. A plant
  // resets a state only to a constant (a trolley arriving at its rail end: lambda := its end,
  // lambda_dot := 0; a speed limit: lambda_dot := +-v_max; plant.hpp), so h_y is the identity
  // with the reset entries' rows zero and h_p = h_t = 0: the reset entries are those where
  // y+ differs from y- (an entry reset to the value it had is the same either way: its row of
  // s+ is s- + (f-_i - f+_i) dtau, which is 0 for the witness's own entry). Without a reset
  // that is s+ = s- + (f- - f+) dtau (zero where f is continuous: taut -> slack, boundary-layer
  // corners, the command clip and clamp). At a restart at a fixed time (controller sample,
  // plant stop time) dtau/dp = 0: s+ = h_y s-. Both brackets of dtau/dp are directional
  // central differences of g (with the modes before) along (p_j s_j, p_j e_j) and along the
  // flow (f-, 1); each located root's dtau/dp is recorded (SensitivityResult::events).
  void jump_sensitivities(const typename Loop::Context& before, const int* info) {
    int k = -1;
    if (info)
      for (int i = 0; i < witnesses_before_.size(); ++i)
        if (info[i] != 0 && (witnesses_before_[i].action == WitnessAction::decide_modes ||
                             witnesses_before_[i].action == WitnessAction::plant_mode)) {
          k = i;
          break;
        }
    const int n = sys_.state_size();
    bool reset = false;
    for (int i = 0; i < n; ++i) {
      changed_[i] = y_[i] != yminus_[i];
      reset = reset || changed_[i];
    }
    if (k < 0 && !reset) return;
    // A jump without a mode change (the elastic plant's command poles): f- is the left limit
    // at y in the modes `left`, and tau is the root of the plant's continuous pole witness.
    std::optional<typename Loop::Context> left;
    bool pole = false;
    if (k >= 0) {
      left.emplace(before);
      pole = sys_.pole_crossing(before, witnesses_before_[k], t_, y_, *left);
    }
    sys_.rhs(pole ? *left : before, t_, yminus_.data(), fminus_.data());
    sys_.rhs(ctx_, t_, y_, fplus_.data());
    bool jumps = reset;
    for (int i = 0; i < n; ++i) jumps = jumps || fminus_[i] != fplus_[i];
    SensitivityResult::Event rec;
    if (k >= 0) {
      rec.t = t_;
      rec.witness = witnesses_before_[k].name;
      rec.dtau.assign(gains_.size(), 0.0);
    }
    double rate = 0.0;
    double g[kMaxWitnesses];
    auto witness = [&](double t, const double* yy) {
      if (pole) return sys_.pole_witness(before, witnesses_before_[k], t, yy);
      sys_.roots(before, t, yy, g);
      return g[k];
    };
    if (k >= 0) {
      const double ht = 1e-7 * std::max(1.0, std::abs(t_));
      for (int i = 0; i < n; ++i) work_[i] = yminus_[i] + ht * fminus_[i];
      const double gp = witness(t_ + ht, work_.data());
      for (int i = 0; i < n; ++i) work_[i] = yminus_[i] - ht * fminus_[i];
      const double gm = witness(t_ - ht, work_.data());
      rate = (gp - gm) / (2.0 * ht);
      if (!(std::abs(rate) > 0.0) || !std::isfinite(rate)) {
        if (jumps)
          stop(RunStatus::solver_failure,
               "forward sensitivities: the witness '" + std::string(witnesses_before_[k].name) +
                   "' grazes its root (dg/dt = 0): the event time is not differentiable",
               t_);
        rate = std::numeric_limits<double>::quiet_NaN();
      }
    }
    for (std::size_t j = 0; j < gains_.size(); ++j) {
      double* sj = integ_->sensitivity(static_cast<int>(j));
      double dtau = 0.0;
      if (k >= 0) {
        const double h = kDirStep * pbar_[j];
        double gj[2];
        for (int side = 0; side < 2; ++side) {
          const double sg = side == 0 ? 1.0 : -1.0;
          for (int i = 0; i < n; ++i) work_[i] = yminus_[i] + sg * h * sj[i];
          sys_.set_gain(gains_[j], nominal_[j] + sg * h);
          gj[side] = witness(t_, work_.data());
        }
        sys_.set_gain(gains_[j], nominal_[j]);
        dtau = -((gj[0] - gj[1]) / (2.0 * h)) / rate;
        rec.dtau[j] = dtau;
      }
      if (!jumps) continue;
      if (!std::isfinite(dtau)) dtau = 0.0;  // no jump in f: dtau does not enter
      for (int i = 0; i < n; ++i) {
        const double hs = changed_[i] ? 0.0 : sj[i];
        const double hf = changed_[i] ? 0.0 : fminus_[i];
        sj[i] = hs + (hf - fplus_[i]) * dtau;
      }
    }
    if (k >= 0) sens_->events.push_back(std::move(rec));
    if (jumps) ++sens_jumps_;
  }

  void declare_witnesses() {
    sys_.declare_witnesses(ctx_, witnesses_);
    int dir[kMaxWitnesses];
    for (int i = 0; i < witnesses_.size(); ++i) dir[i] = witnesses_[i].direction;
    integ_->set_root_directions(dir);
  }

  // One grid point: metrics and bounds every 1 ms; on the output grid also the wires, cond(B)
  // and the recorded channels (sign changes in between are located by the witnesses).
  void observe_grid(double t, long k, const double* y, bool dense) {
    const Eigen::Map<const Vec6> q(y + sys_.layout().pose.offset);
    const Vec6 e = q - reference_pose_at(s_.reference, t);
    const double ex = e.head<3>().norm(), eth = e.tail<3>().norm();
    if (!std::isfinite(ex) || !std::isfinite(eth))
      non_finite(t, !std::isfinite(ex) ? "|e_x|" : "|e_theta|", !std::isfinite(ex) ? ex : eth,
                 "the pose is out of numeric range (q = " + vector_text(q) + ")");
    acc_.add(sum_.metrics, t, s_.reference.duration, ex, eth);
    bounds_.on_grid(k);
    if (k % grid_.out_every != 0) return;
    if (sens_) observe_sensitivities(t, y, dense);
    double cond = 0.0;
    // nu_dot is read by the right-hand side only: not computed here (issue 11)
    const Evaluation ev = sys_.evaluate(ctx_, t, y, true, &cond, false);
    const auto w = sys_.wires(ctx_, ev, t, y);
    check_finite(t, w, cond);
    wires_.on_sample(t, w, cond);
    observe_plant(ev, t, y, Observation::grid);
    if (!recorder_.enabled()) return;
    Vec3 ten, lam, len;
    for (int i = 0; i < 3; ++i) {
      ten(i) = w[i].signed_tension;
      lam(i) = w[i].trolley;
      len(i) = w[i].length;
    }
    ParamVec p_used;
    if (recorder_.wants_parameters())
      p_used = used_parameters(sys_.law(), sys_.adapted_estimates(ctx_, y));
    if (recorder_.plant_channels() > 0)
      sys_.plant().record(sys_.plant_args(ctx_, ev, t, y, true), recorder_.plant_scratch());
    recorder_.record(t, q, ev, recorder_.wants_parameters() ? &p_used : nullptr, ten, lam, len,
                     cond);
  }

  // The commanded tensions jump where a mode changes or a controller sample is taken; a sign
  // change across such a jump is not a root the integrator can see, so the wires and trolleys
  // are checked directly after every restart.
  void check_wires(double t) {
    // Sampled, on a plant without a report of its own: the held segment's evaluation has the
    // wires' frame and u_k (the same bits), without the tracking state and nu_dot.
    const Evaluation ev = sys_.sampled() && std::is_empty_v<typename Plant::Report>
                              ? sys_.evaluate_held(ctx_, t, y_, false)
                              : sys_.evaluate(ctx_, t, y_, true);
    wires_.on_restart(t, sys_.wires(ctx_, ev, t, y_));
    observe_plant(ev, t, y_, Observation::restart);
  }

  // The plant's own summary figures (Plant::Report); nothing to do for a plant without any.
  void observe_plant(const Evaluation& ev, double t, const double* y, Observation where) {
    if constexpr (!std::is_empty_v<typename Plant::Report>)
      sys_.plant().observe(sys_.plant_args(ctx_, ev, t, y, true), where, report_);
    else
      (void)ev, (void)t, (void)y, (void)where;
  }

  // `before` and `info`: the modes before an event at t and its root flags (forward
  // sensitivities, saved with yminus_ by on_roots); null at a restart at a fixed time.
  void restart(double t, const typename Loop::Context* before = nullptr,
               const int* info = nullptr) {
    sens_exact_.invalidate();
    std::optional<typename Loop::Context> own;
    if (sens_ && !before) {
      own = ctx_;
      before = &*own;
      std::copy(y_, y_ + sys_.state_size(), yminus_.begin());
    }
    sys_.plant_restart(ctx_, t, y_, events_);
    if (sens_) jump_sensitivities(*before, info);
    integ_->restart(t);
    declare_witnesses();
    ++sum_.stats.restarts;
    check_wires(t);
  }

  static bool on_grid(double a, double b) { return std::abs(a - b) <= 1e-12 * std::max(1.0, b); }

  // --- numbers that lie (issue 10, defect 5): NaN or inf ends the run with status non_finite
  static std::string vector_text(const Eigen::Ref<const Eigen::VectorXd>& v) {
    std::string out = "(";
    char buf[32];
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      std::snprintf(buf, sizeof buf, "%s%.6g", i ? ", " : "", v[i]);
      out += buf;
    }
    return out + ")";
  }
  [[noreturn]] void non_finite(double t, const char* what, double value, const std::string& why) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%s = %g at t = %.9g s", what, value, t);
    stop(RunStatus::non_finite, std::string(buf) + ": " + why, t);
  }
  // cond(B) (1-norm condition number, MODEL.md §4) and every wire's tension, trolley position
  // and length on the output grid. cond(B) = inf or NaN: B is singular (parallel rails,
  // coincident attachments) or out of range (rails 1e200 m away); the tensions are then
  // meaningless.
  void check_finite(double t, const std::array<WireState, 3>& w, double cond) {
    if (!std::isfinite(cond))
      non_finite(t, "cond(B)", cond,
                 "the wire matrix B is singular or out of numeric range (parallel rails, "
                 "coincident attachments, or a geometry far beyond metres)");
    for (int i = 0; i < 3; ++i) {
      const std::pair<const char*, double> v[] = {{"tension", w[i].signed_tension},
                                                  {"trolley position", w[i].trolley},
                                                  {"wire length", w[i].length}};
      for (const auto& [name, x] : v)
        if (!std::isfinite(x)) {
          char what[48];
          std::snprintf(what, sizeof what, "wire %d %s", i + 1, name);
          non_finite(t, what, x, "cond(B) = " + std::to_string(cond));
        }
    }
  }

  // Grid points strictly before tlimit, interpolated within the last step (dense output: root
  // functions are evaluated once per step, not once per grid point).
  void record_before(double tlimit) {
    while (next_k_ <= grid_.n_metric) {
      const double tk = Grid::time(next_k_);
      if (tk > tlimit || on_grid(tk, tlimit)) break;
      // Between output points only the pose is read (the metric grid): its entries alone.
      const double* y = next_k_ % grid_.out_every == 0
                            ? integ_->interpolate(tk)
                            : integ_->interpolate_head(tk, sys_.layout().pose.end());
      observe_grid(tk, next_k_, y, true);
      sum_.t_end = tk;
      ++next_k_;
    }
  }

  // The grid point at t itself, if any, from the current state (after the event at t).
  void record_at(double t) {
    if (next_k_ <= grid_.n_metric && on_grid(Grid::time(next_k_), t)) {
      observe_grid(Grid::time(next_k_), next_k_, y_, false);
      sum_.t_end = t;
      ++next_k_;
    }
  }

  void fail(const std::string& what, double t) {
    char buf[240];
    std::snprintf(buf, sizeof buf, "%s at t = %.9g s", what.c_str(), t);
    end(RunStatus::solver_failure, buf, t);
  }
  [[noreturn]] void stop(RunStatus status, const std::string& message, double t) {
    end(status, message, t);
    throw detail::StopRun{};
  }
  void end(RunStatus status, const std::string& message, double t) {
    sum_.status = status;
    sum_.message = message;
    sum_.t_end = t;
  }

  // One integrator step and what follows it. Returns false at the horizon.
  bool advance() {
    const double horizon = s_.solver.horizon;
    // Never ask the integrator to integrate towards the time it is at.
    if (horizon - t_ <= 1e-13 * std::max(1.0, horizon)) {
      record_at(horizon);
      return false;
    }
    constexpr double kNever = std::numeric_limits<double>::infinity();
    const double t_sample = sys_.sampled() ? sample_time(sample_k_ + 1) : kNever;
    const double t_plant = next_stop_ < stops_.size() ? stops_[next_stop_] : kNever;
    const double tstop = std::min(horizon, std::min(t_sample, t_plant));
    integ_->set_stop_time(tstop);
    const StepResult r = integ_->step(horizon, t_);
    if (r.outcome == StepOutcome::failure) {
      std::string msg =
          std::string(is_one_step(method_) ? "ARKODE failed with " : "CVode failed with ") +
          r.flag_name;
      char buf[80];
      std::snprintf(buf, sizeof buf, " at t = %.9g s", r.t);
      msg += buf;
      if (!integ_->last_message().empty()) msg += " (" + integ_->last_message() + ")";
      stop(RunStatus::solver_failure, msg, r.t);
    }
    if (integ_->total_steps() > s_.solver.max_steps) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "CV_TOO_MUCH_WORK: more than solver.max_steps = %ld steps by t = %.9g s",
                    s_.solver.max_steps, r.t);
      stop(RunStatus::solver_failure, buf, r.t);
    }
    record_before(r.t);
    t_ = r.t;
    if (r.outcome == StepOutcome::root) {
      on_roots();
      record_at(t_);
      return true;
    }
    if (r.outcome == StepOutcome::stop_time && t_ < horizon) {
      if (tstop == t_plant) ++next_stop_;
      if (tstop == t_sample) {
        ++sample_k_;
        t_ = sample_time(sample_k_);
        sum_.assumptions.projection_clips += sys_.sample(ctx_, t_, y_, sample_dt_);
        const double h_last = integ_->last_step();
        restart(t_);
        // The held input is smooth between samples: start from the step the last segment
        // reached rather than the integrator's cautious first-step estimate; a one-step method
        // (erk, dirk) tries the whole segment first (fewest steps measured, docs/performance.md).
        if (is_one_step(method_))
          integ_->set_initial_step(sample_dt_);
        else if (h_last > 0.0)
          integ_->set_initial_step(std::min(h_last, sample_dt_));
      } else if (tstop == t_plant) {
        t_ = t_plant;
        restart(t_);
      }
      record_at(t_);
      return true;
    }
    record_at(t_);  // one step, or the stop time at the horizon
    return true;
  }

  // The witnesses that fired at t_, by action: stop, report (in wire order), plant modes,
  // switching modes (then the chattering guard and a restart).
  void on_roots() {
    int info[kMaxWitnesses];
    integ_->root_info(info);
    const int n = witnesses_.size();
    for (int i = 0; i < n; ++i)
      if (info[i] != 0 && witnesses_[i].action == WitnessAction::stop) {
        sum_.assumptions.pitch_ok = false;
        char buf[160];
        std::snprintf(buf, sizeof buf, "pitch reached the guard |pitch| = %.1f deg at t = %.6f s",
                      s_.pitch_guard * 180.0 / 3.14159265358979323846, t_);
        stop(RunStatus::pitch_guard, buf, t_);
      }
    int max_index = -1;
    for (int i = 0; i < n; ++i)
      if (witnesses_[i].action == WitnessAction::report)
        max_index = std::max(max_index, witnesses_[i].index);
    for (int index = 0; index <= max_index; ++index)
      for (int i = 0; i < n; ++i)
        if (info[i] != 0 && witnesses_[i].action == WitnessAction::report &&
            witnesses_[i].index == index)
          wires_.on_root(t_, witnesses_[i].kind, index, info[i]);
    if constexpr (!std::is_empty_v<typename Plant::Report>)
      observe_plant(sys_.evaluate(ctx_, t_, y_, true), t_, y_, Observation::event);
    // The modes before the event (forward sensitivities: f- and the witness that fired).
    std::optional<typename Loop::Context> before;
    if (sens_) {
      before = ctx_;
      witnesses_before_ = witnesses_;
      std::copy(y_, y_ + sys_.state_size(), yminus_.begin());
    }
    bool plant_changed = false;
    for (int i = 0; i < n; ++i)
      if (info[i] != 0 && witnesses_[i].action == WitnessAction::plant_mode) {
        sys_.plant_event(ctx_, witnesses_[i], info[i], t_, y_, events_);
        plant_changed = true;
      }
    // A plant that left its physical range ends the run with the cause (status plant_limit).
    if constexpr (requires(const Plant& p, std::string& m) {
                    { p.stop_reason(ctx_.plant_modes, m) } -> std::same_as<bool>;
                  }) {
      std::string why;
      if (plant_changed && sys_.plant().stop_reason(ctx_.plant_modes, why)) {
        char buf[64];
        std::snprintf(buf, sizeof buf, " at t = %.6f s", t_);
        stop(RunStatus::plant_limit, why + buf, t_);
      }
    }
    unsigned fired = 0;
    for (int i = 0; i < n; ++i)
      if (info[i] != 0 && witnesses_[i].action == WitnessAction::decide_modes)
        fired |= 1u << witnesses_[i].index;
    if (fired) {
      ModeChange ch[6];
      const unsigned before = ctx_.modes.sliding;
      const int nc = sys_.decide_modes(ctx_, t_, y_, fired, false, ch);
      sliding_.account(before, ctx_.modes.sliding, t_);
      for (int c = 0; c < nc; ++c) {
        events_.add(t_, ch[c].kind, ch[c].index, ch[c].value);
        ++sum_.stats.events;
        chatter_.note(t_, ch[c].index);
      }
      std::string message;
      if (chatter_.check(t_, message)) stop(RunStatus::chattering, message, t_);
    }
    if (fired || plant_changed) restart(t_, sens_ ? &*before : nullptr, info);
  }

  void finish() {
    try {
      integ_->statistics(sum_.stats);
    } catch (const IntegratorError& e) {
      if (sum_.status == RunStatus::ok) fail(e.what(), t_);
    }
    sys_.plant().finish(report_, sum_);
    sliding_.account(ctx_.modes.sliding, 0, sum_.t_end);
    acc_.finish(sum_.metrics);
    Assumptions& as = sum_.assumptions;
    as.projection_active = as.projection_clips > 0;
    // No tension sample (the run ended before its first grid point could be evaluated): say
    // so with NaN rather than claim 0 N (issue 10, defect 5); likewise the trolley extents, the
    // greatest tensions and cond(B) (docs/results-format.md: a figure never measured is NaN).
    constexpr double kNone = std::numeric_limits<double>::quiet_NaN();
    if (as.min_tension > 1e299) {
      as.min_tension = kNone;
      as.min_tension_time = kNone;
      as.worst_condition = kNone;
    }
    for (int i = 0; i < 3; ++i) {
      if (as.trolley_min(i) > 1e299) as.trolley_min(i) = kNone;
      if (as.trolley_max(i) < -1e299) as.trolley_max(i) = kNone;
      if (as.max_tension(i) < -1e299) as.max_tension(i) = kNone;
    }
    // A run that reached its end "ok" with a metric that is NaN or infinite has not shown
    // anything: it fails with the quantity named (the grid checks above catch the usual
    // causes first; this catches an overflow in an accumulated metric).
    if (sum_.status == RunStatus::ok) {
      const TrackingMetrics& m = sum_.metrics;
      const std::pair<const char*, double> figures[] = {
          {"rms_position_manoeuvre", m.rms_position_manoeuvre},
          {"max_position_manoeuvre", m.max_position_manoeuvre},
          {"rms_position", m.rms_position},
          {"max_position", m.max_position},
          {"final_position", m.final_position},
          {"rms_attitude_manoeuvre", m.rms_attitude_manoeuvre},
          {"max_attitude_manoeuvre", m.max_attitude_manoeuvre},
          {"rms_attitude", m.rms_attitude},
          {"max_attitude", m.max_attitude},
          {"final_attitude", m.final_attitude},
          {"min_tension", as.min_tension},
          {"worst_condition", as.worst_condition},
          {"worst_bound_ratio", as.worst_bound_ratio}};
      for (const auto& [name, v] : figures)
        if (!std::isfinite(v)) {
          char buf[160];
          std::snprintf(buf, sizeof buf, "the summary figure %s is %g: not a result", name, v);
          end(RunStatus::non_finite, buf, sum_.t_end);
          break;
        }
    }
    result_.series = recorder_.take();
  }

  const Scenario& s_;
  RunSummary& sum_;
  RunResult& result_;
  Loop sys_;
  typename Loop::Context ctx_;
  detail::Bound<Loop> bound_;
  IntegratorMethod method_;
  SensitivityResult* sens_;           // null: no sensitivities
  std::vector<GainParameter> gains_;  // the sensitivity parameters
  std::vector<double> nominal_, p_, pbar_;
  std::vector<double> scratch_;
  detail::SensExact<Loop> sens_exact_;
  detail::SensBound<Loop> sbound_;
  std::vector<double> work_, fminus_, fplus_, yminus_;
  std::vector<char> changed_;
  WitnessSet witnesses_before_;
  long sens_jumps_ = 0;
  std::unique_ptr<Integrator> integ_;
  double* y_;
  Grid grid_;
  EventLog events_;
  WireMonitor wires_;
  BoundsMonitor bounds_;
  MetricAccumulator acc_;
  Recorder recorder_;
  SlidingClock sliding_;
  ChatteringGuard chatter_;
  WitnessSet witnesses_;
  typename Plant::Report report_{};
  std::vector<double> stops_;
  std::size_t next_stop_ = 0;
  double t_ = 0.0, sample_dt_ = 0.0;
  long sample_k_ = 0, next_k_ = 1;
};

/// Simulates `s` on `plant` (simulate() with a plant chosen by the caller).
template <class Plant>
RunResult simulate_on(const Scenario& s, Plant plant, const RunOptions& opt = {}) {
  const auto wall0 = std::chrono::steady_clock::now();
  RunResult result;
  result.summary.id = opt.id;
  if (s.solver.horizon <= 0.0) throw std::invalid_argument("solver.horizon must be positive");
  Simulator<Plant>(s, opt, std::move(plant), result).run();
  result.summary.wall_time =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return result;
}

/// Simulates `s` on `plant` with forward sensitivities of the run with respect to the tuned
/// gains `keys` (tuning keys, gain_parameters.hpp) at their values in `s`.
template <class Plant>
SensitivityResult simulate_sensitivities_on(const Scenario& s, Plant plant,
                                            const std::vector<std::string>& keys,
                                            const RunOptions& opt = {},
                                            const SensitivityResult::Settings& settings = {}) {
  const auto wall0 = std::chrono::steady_clock::now();
  SensitivityResult out;
  out.settings = settings;
  out.keys = keys;
  out.run.summary.id = opt.id;
  if (s.solver.horizon <= 0.0) throw std::invalid_argument("solver.horizon must be positive");
  Simulator<Plant>(s, opt, std::move(plant), out.run, &out).run();
  out.run.summary.wall_time =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return out;
}

/// simulate_sensitivities_on with the scenario's plant (simulation.cpp).
SensitivityResult simulate_sensitivities(const Scenario& s, const std::vector<std::string>& keys,
                                         const RunOptions& opt = {},
                                         const SensitivityResult::Settings& settings = {});

}  // namespace wiresim
