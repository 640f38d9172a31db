#include "wiresim/simulation.hpp"

#include <cvode/cvode.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <Eigen/LU>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <stdexcept>

#include "wiresim/closed_loop.hpp"
#include "wiresim/controller.hpp"
#include "wiresim/geometry.hpp"
#include "wiresim/rotation.hpp"

namespace wiresim {

// ---------------------------------------------------------------------------------------------
// Switching LCP (MODEL.md §7)
// ---------------------------------------------------------------------------------------------

unsigned solve_switching_lcp(const Mat6& am, const Vec6& a, unsigned candidates, Vec6& sigma,
                             double tie) {
  int idx[6];
  int nc = 0;
  for (int i = 0; i < 6; ++i)
    if (candidates & (1u << i)) idx[nc++] = i;
  if (nc == 0) return 0;
  int combos = 1;
  for (int c = 0; c < nc; ++c) combos *= 3;
  const double dscale = 1e-9 * (1.0 + a.cwiseAbs().maxCoeff());
  unsigned best_set = 0;
  Vec6 best_sigma = sigma;
  int best_sliding = 7;
  bool found = false;
  // Enumerate every assignment (slide, +1, -1) of the candidates; A is a P-matrix, so exactly
  // one is consistent (up to ties, resolved towards clamping).
  for (int code = 0; code < combos; ++code) {
    Vec6 sg = sigma;
    unsigned set = 0;
    int sliding = 0;
    int cc = code;
    for (int c = 0; c < nc; ++c) {
      const int choice = cc % 3;
      cc /= 3;
      if (choice == 0) {
        set |= 1u << idx[c];
        ++sliding;
      } else {
        sg(idx[c]) = choice == 1 ? 1.0 : -1.0;
      }
    }
    if (sliding >= best_sliding) continue;  // prefer fewer sliding components (tie rule)
    if (sliding > 0) {
      // rows of S: A_S. sigma = a_S; the others fixed.
      Mat6 m = Mat6::Identity();
      Vec6 r = sg;
      for (int i = 0; i < 6; ++i)
        if (set & (1u << i)) {
          m.row(i) = am.row(i);
          r(i) = a(i);
        }
      sg = m.partialPivLu().solve(r);
      bool ok = true;
      for (int i = 0; i < 6; ++i)
        if ((set & (1u << i)) && !(std::abs(sg(i)) < 1.0 - tie)) ok = false;
      if (!ok) continue;
    }
    const Vec6 d = a - am * sg;
    bool ok = true;
    for (int c = 0; c < nc; ++c) {
      const int i = idx[c];
      if (set & (1u << i)) continue;
      if (sg(i) > 0 && d(i) < -dscale) ok = false;
      if (sg(i) < 0 && d(i) > dscale) ok = false;
    }
    if (!ok) continue;
    found = true;
    best_sliding = sliding;
    best_set = set;
    best_sigma = sg;
  }
  if (!found) {
    // Cannot happen for a P-matrix away from ties; the caller keeps its previous modes.
    return kLcpNoSolution;
  }
  sigma = best_sigma;
  return best_set;
}

namespace {

// ---------------------------------------------------------------------------------------------
// SUNDIALS resources, owned (SUNDIALS examples: one context per integration, every flag checked)
// ---------------------------------------------------------------------------------------------

// Ends a run early; the summary already says why.
struct StopRun {};

struct CvodeError : std::runtime_error {
  CvodeError(const std::string& call, int flag)
      : std::runtime_error(call + " failed with " + CVodeGetReturnFlagName(flag)), flag(flag) {}
  int flag;
};

void check(int flag, const char* call) {
  if (flag < 0) throw CvodeError(call, flag);
}

struct Sundials {
  SUNContext ctx = nullptr;
  N_Vector y = nullptr;
  SUNMatrix jac = nullptr;
  SUNLinearSolver ls = nullptr;
  void* mem = nullptr;
  explicit Sundials(int n, IntegratorMethod method) {
    if (SUNContext_Create(nullptr, &ctx) != 0) throw std::runtime_error("SUNContext_Create failed");
    y = N_VNew_Serial(n, ctx);
    mem = CVodeCreate(method == IntegratorMethod::bdf ? CV_BDF : CV_ADAMS, ctx);
    if (!y || !mem) throw std::runtime_error("CVODE allocation failed");
  }
  ~Sundials() {
    if (mem) CVodeFree(&mem);
    if (ls) SUNLinSolFree(ls);
    if (jac) SUNMatDestroy(jac);
    if (y) N_VDestroy(y);
    if (ctx) SUNContext_Free(&ctx);
  }
  Sundials(const Sundials&) = delete;
  Sundials& operator=(const Sundials&) = delete;
  double* data() { return N_VGetArrayPointer(y); }
};

void error_callback(int, const char* module, const char* function, char* msg, void* data) {
  auto* out = static_cast<std::string*>(data);
  *out = std::string(module) + "/" + function + ": " + msg;
}

int rhs_callback(sunrealtype t, N_Vector y, N_Vector ydot, void* user) {
  const auto* sys = static_cast<const ClosedLoop*>(user);
  sys->rhs(t, N_VGetArrayPointer(y), N_VGetArrayPointer(ydot));
  const double* d = N_VGetArrayPointer(ydot);
  for (int i = 0; i < sys->state_size(); ++i)
    if (!std::isfinite(d[i])) return 1;  // recoverable: CVODE retries with a smaller step
  return 0;
}

int root_callback(sunrealtype t, N_Vector y, sunrealtype* g, void* user) {
  const auto* sys = static_cast<const ClosedLoop*>(user);
  sys->roots(t, N_VGetArrayPointer(y), g);
  for (int i = 0; i < kRoots; ++i)
    if (!std::isfinite(g[i])) return -1;  // a NaN in a root function is an error
  return 0;
}

// ---------------------------------------------------------------------------------------------
// Recording
// ---------------------------------------------------------------------------------------------

struct Recorder {
  std::vector<Channel> channels;
  Channel* add(const char* name, const char* unit, const char* desc, int width, std::size_t n) {
    Channel c;
    c.name = name;
    c.unit = unit;
    c.description = desc;
    c.width = width;
    c.data.reserve(n * width);
    channels.push_back(std::move(c));
    return &channels.back();
  }
};

template <typename V>
void append(Channel* c, const V& v) {
  if (!c) return;
  for (int i = 0; i < v.size(); ++i) c->data.push_back(v(i));
}

struct MetricAccumulator {
  double sum_pos_m = 0, sum_att_m = 0, sum_pos = 0, sum_att = 0;
  long n_m = 0, n = 0;
  void add(TrackingMetrics& m, double t, double tf, double pos, double att) {
    sum_pos += pos * pos;
    sum_att += att * att;
    ++n;
    m.max_position = std::max(m.max_position, pos);
    m.max_attitude = std::max(m.max_attitude, att);
    if (t <= tf + 1e-12) {
      sum_pos_m += pos * pos;
      sum_att_m += att * att;
      ++n_m;
      m.max_position_manoeuvre = std::max(m.max_position_manoeuvre, pos);
      m.max_attitude_manoeuvre = std::max(m.max_attitude_manoeuvre, att);
    }
    m.final_position = pos;
    m.final_attitude = att;
  }
  void finish(TrackingMetrics& m) const {
    if (n > 0) {
      m.rms_position = std::sqrt(sum_pos / n);
      m.rms_attitude = std::sqrt(sum_att / n);
    }
    if (n_m > 0) {
      m.rms_position_manoeuvre = std::sqrt(sum_pos_m / n_m);
      m.rms_attitude_manoeuvre = std::sqrt(sum_att_m / n_m);
    }
  }
};

void accumulate_stats(void* mem, SolverStatistics& st) {
  long v = 0;
  CVodeGetNumSteps(mem, &v), st.steps += v;
  CVodeGetNumRhsEvals(mem, &v), st.rhs_evals += v;
  CVodeGetNumLinRhsEvals(mem, &v), st.rhs_evals += v;
  CVodeGetNumJacEvals(mem, &v), st.jac_evals += v;
  CVodeGetNumLinSolvSetups(mem, &v), st.lin_setups += v;
  CVodeGetNumNonlinSolvIters(mem, &v), st.nonlin_iters += v;
  CVodeGetNumNonlinSolvConvFails(mem, &v), st.nonlin_conv_fails += v;
  CVodeGetNumErrTestFails(mem, &v), st.err_test_fails += v;
  CVodeGetNumGEvals(mem, &v), st.root_evals += v;
  double h = 0;
  if (CVodeGetLastStep(mem, &h) == CV_SUCCESS && h > 0) st.last_step = h;
}

}  // namespace

RunResult simulate(const Scenario& s, const RunOptions& opt) {
  const auto wall0 = std::chrono::steady_clock::now();
  RunResult result;
  RunSummary& sum = result.summary;
  sum.id = opt.id;
  if (s.solver.horizon <= 0.0) throw std::invalid_argument("solver.horizon must be positive");

  ClosedLoop sys(s);
  const ControlLaw& law = sys.law();
  const int n = sys.state_size();
  Sundials sun(n, s.solver.method);
  double* y = sun.data();
  sys.initial_state(y);
  if (std::abs(y[4]) >= s.pitch_guard)
    throw std::invalid_argument("the initial pitch is at or beyond the pitch guard");

  constexpr double kMetricRate = 1000.0;  // the fixed 1 ms metric grid
  const double metric_dt = 1.0 / kMetricRate;
  // Grid points within the horizon (a horizon between two points ends at the one before).
  const long n_metric = static_cast<long>(std::floor(s.solver.horizon / metric_dt + 1e-9));
  const long out_every = std::max(1L, std::lround(s.output.interval / metric_dt));
  const std::size_t n_out = static_cast<std::size_t>(n_metric / out_every + 1);

  // Channels (output grid).
  Recorder rec;
  Channel *c_t = nullptr, *c_q = nullptr, *c_qd = nullptr, *c_e = nullptr, *c_s = nullptr,
          *c_p = nullptr, *c_u = nullptr, *c_ten = nullptr, *c_lam = nullptr, *c_len = nullptr,
          *c_sig = nullptr, *c_k = nullptr, *c_cond = nullptr;
  auto want = [&](const char* name) {
    for (std::size_t i = 0; i < kChannelNames.size(); ++i)
      if (std::string_view(kChannelNames[i]) == name) return (s.output.channels >> i) & 1u;
    return 0u;
  };
  if (opt.record_series) {
    rec.channels.reserve(16);
    c_t = rec.add("t", "s", "time", 1, n_out);  // always
    c_q = want("q")
              ? rec.add("q", "m, m, m, rad, rad, rad", "pose (x, y, z, roll, pitch, yaw)", 6, n_out)
              : nullptr;
    c_qd = want("q_d") ? rec.add("q_d", "m, m, m, rad, rad, rad", "reference pose", 6, n_out)
                       : nullptr;
    c_e = want("e") ? rec.add("e", "m, m, m, rad, rad, rad", "tracking error q - q_d", 6, n_out)
                    : nullptr;
    c_s = want("s") ? rec.add("s", "m/s, m/s, m/s, rad/s, rad/s, rad/s",
                              "sliding variable nu - nu_r", 6, n_out)
                    : nullptr;
    c_p = want("p_hat")
              ? rec.add("p_hat", "layout order (kg, N, N m, kg m^2)",
                        "parameters used by the controller (adapted estimates, robust nominals)",
                        law.n_params, n_out)
              : nullptr;
    c_u = want("u")
              ? rec.add("u", "N", "commanded tension vectors T1, T2, T3 (world frame)", 9, n_out)
              : nullptr;
    c_ten = want("tension")
                ? rec.add("tension", "N", "signed wire tensions (negative: the wire would push)", 3,
                          n_out)
                : nullptr;
    c_lam = want("trolley")
                ? rec.add("trolley", "m", "trolley positions lambda_i along their rails", 3, n_out)
                : nullptr;
    c_len = want("length") ? rec.add("length", "m", "wire lengths", 3, n_out) : nullptr;
    c_sig = want("sigma") ? rec.add("sigma", "1", "switching values (sgn, sigma_eq, sat)", 6, n_out)
                          : nullptr;
    c_k = want("k") ? rec.add("k", "N, N, N, N m, N m, N m", "switching gains k_i", 6, n_out)
                    : nullptr;
    c_cond = want("cond_B") ? rec.add("cond_B", "1", "1-norm condition estimate of B", 1, n_out)
                            : nullptr;
  }

  MetricAccumulator acc;
  Assumptions& as = sum.assumptions;
  const double tf = s.reference.duration;

  // Every 1 ms: tracking errors and the robust-bound check (cheap). Every output sample: the
  // commanded tensions, the wire solution and cond(B) as well; sign changes of the tensions
  // and trolleys leaving their travel are located exactly by root finding in between.
  auto record_point = [&](double t, long k, const double* y) {
    const Eigen::Map<const Vec6> q(y);
    const bool output = k % out_every == 0;
    const ReferencePoint ref = reference_at(s.reference, t);
    const Vec6 e = q - ref.q;
    acc.add(sum.metrics, t, tf, e.head<3>().norm(), e.tail<3>().norm());
    // Robust bounds: the true load parameters within p_bar_R +- P (the proof rests on it).
    if (law.n_robust > 0) {
      const ParamVec p_true = parameter_vector(law.layout, s.body, sys.load().at(t));
      for (int r = 0; r < law.n_robust; ++r) {
        const int j = law.robust[r];
        const double dev = std::abs(p_true(j) - law.nominal(j));
        const double ratio = law.bound(j) > 0 ? dev / law.bound(j) : (dev > 0 ? 1e300 : 0.0);
        as.worst_bound_ratio = std::max(as.worst_bound_ratio, ratio);
        if (dev > law.bound(j) * (1.0 + 1e-9) + 1e-9) as.loads_within_bounds = false;
      }
    }
    if (!output) return;
    const Evaluation ev = sys.evaluate(t, y, true);
    const double cond = condition_estimate(ev.b);
    as.worst_condition = std::max(as.worst_condition, cond);
    const auto wires = solve_wires(s.geometry, ev.frame, ev.u);
    Vec3 ten, lam, len;
    for (int i = 0; i < 3; ++i) {
      ten(i) = wires[i].signed_tension;
      lam(i) = wires[i].trolley;
      len(i) = wires[i].length;
      if (wires[i].signed_tension < as.min_tension) {
        as.min_tension = wires[i].signed_tension;
        as.min_tension_wire = i;
        as.min_tension_time = t;
      }
      if (wires[i].degeneracy != WireDegeneracy::none || wires[i].signed_tension < 0)
        as.wires_pulling = false;
      const Rail& rail = s.geometry.rails[i];
      as.trolley_min(i) = std::min(as.trolley_min(i), lam(i));
      as.trolley_max(i) = std::max(as.trolley_max(i), lam(i));
      if (lam(i) < rail.travel_min || lam(i) > rail.travel_max) as.trolleys_on_rails = false;
    }
    if (!opt.record_series) return;
    c_t->data.push_back(t);
    append(c_q, q);
    append(c_qd, ev.ts.ref.q);
    append(c_e, ev.ts.e);
    append(c_s, ev.ts.s);
    if (c_p) append(c_p, used_parameters(law, sys.adapted_estimates(y)));
    append(c_u, ev.u);
    append(c_ten, ten);
    append(c_lam, lam);
    append(c_len, len);
    append(c_sig, ev.sigma);
    append(c_k, ev.ctrl.k);
    if (c_cond) c_cond->data.push_back(cond);
  };

  auto add_event = [&](double t, EventKind kind, int index, double value) {
    ++sum.stats.recorded_events;
    if (static_cast<int>(sum.events.size()) < opt.max_recorded_events)
      sum.events.push_back({t, kind, index, value});
  };

  // Sliding-time bookkeeping.
  std::array<double, 6> slide_since{};
  auto account_sliding = [&](unsigned before, unsigned after, double t) {
    for (int i = 0; i < 6; ++i) {
      const unsigned bit = 1u << i;
      if (!(before & bit) && (after & bit)) slide_since[i] = t;
      if ((before & bit) && !(after & bit)) sum.sliding_time[i] += t - slide_since[i];
    }
  };

  double t = 0.0;
  std::string cvode_message;  // CVODE's own words for its last error
  // Initial modes: every component with s_i = 0 is tested for sliding (MODEL.md §7).
  {
    ClosedLoop::ModeChange ch[6];
    const int nc = sys.decide_modes(0.0, y, 0, true, ch);
    for (int c = 0; c < nc; ++c) add_event(0.0, ch[c].kind, ch[c].index, ch[c].value);
    account_sliding(0, sys.sliding(), 0.0);
  }
  const double sample_dt = sys.sampled() ? 1.0 / s.controller.sample_rate : 0.0;
  long sample_k = 0;
  if (sys.sampled()) {
    const int clips = sys.sample(0.0, y, sample_dt);
    as.projection_clips += clips;
  }

  try {
    check(CVodeInit(sun.mem, rhs_callback, 0.0, sun.y), "CVodeInit");
    check(CVodeSetUserData(sun.mem, &sys), "CVodeSetUserData");
    check(CVodeSetErrHandlerFn(sun.mem, error_callback, &cvode_message), "CVodeSetErrHandlerFn");
    check(CVodeSStolerances(sun.mem, s.solver.rtol, s.solver.atol), "CVodeSStolerances");
    sun.jac = SUNDenseMatrix(n, n, sun.ctx);
    sun.ls = SUNLinSol_Dense(sun.y, sun.jac, sun.ctx);
    if (!sun.jac || !sun.ls) throw std::runtime_error("dense linear solver allocation failed");
    check(CVodeSetLinearSolver(sun.mem, sun.ls, sun.jac), "CVodeSetLinearSolver");
    if (s.solver.max_step > 0)
      check(CVodeSetMaxStep(sun.mem, s.solver.max_step), "CVodeSetMaxStep");
    check(CVodeRootInit(sun.mem, kRoots, root_callback), "CVodeRootInit");
    check(CVodeSetNoInactiveRootWarn(sun.mem), "CVodeSetNoInactiveRootWarn");
    int dir[kRoots];
    sys.root_directions(dir);
    check(CVodeSetRootDirection(sun.mem, dir), "CVodeSetRootDirection");
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("cannot set up CVODE: ") + e.what());
  }

  // The commanded tensions jump where a mode changes or a controller sample is taken; a sign
  // change across such a jump is not a root CVODE can see (it happens between two
  // integrations), so the wires and trolleys are checked directly after every restart.
  std::array<int, 3> wire_sign{0, 0, 0};      // +1 pulling, -1 pushing, 0 not known yet
  std::array<int, 3> trolley_in{-1, -1, -1};  // 1 within its travel, 0 outside, -1 not known
  auto check_wires = [&](double t0) {
    const Evaluation ev = sys.evaluate(t0, y, true);
    const auto wires = solve_wires(s.geometry, ev.frame, ev.u);
    for (int i = 0; i < 3; ++i) {
      if (wires[i].degeneracy != WireDegeneracy::none) continue;
      const int sign = wires[i].signed_tension < 0 ? -1 : 1;
      if (wire_sign[i] != 0 && sign != wire_sign[i])
        add_event(t0, sign < 0 ? EventKind::wire_push : EventKind::wire_pull, i,
                  wires[i].signed_tension);
      wire_sign[i] = sign;
      if (wires[i].signed_tension < as.min_tension) {
        as.min_tension = wires[i].signed_tension;
        as.min_tension_wire = i;
        as.min_tension_time = t0;
      }
      if (sign < 0) as.wires_pulling = false;
      const Rail& rail = s.geometry.rails[i];
      const double lam = wires[i].trolley;
      const int in = lam >= rail.travel_min && lam <= rail.travel_max ? 1 : 0;
      if (trolley_in[i] >= 0 && in != trolley_in[i])
        add_event(t0, in ? EventKind::trolley_back : EventKind::trolley_limit, i, lam);
      trolley_in[i] = in;
      if (!in) as.trolleys_on_rails = false;
      as.trolley_min(i) = std::min(as.trolley_min(i), lam);
      as.trolley_max(i) = std::max(as.trolley_max(i), lam);
    }
  };

  auto restart = [&](double t0) {
    accumulate_stats(sun.mem, sum.stats);
    check(CVodeReInit(sun.mem, t0, sun.y), "CVodeReInit");
    int dir[kRoots];
    sys.root_directions(dir);
    check(CVodeSetRootDirection(sun.mem, dir), "CVodeSetRootDirection");
    ++sum.stats.restarts;
    check_wires(t0);
  };

  record_point(0.0, 0, y);
  check_wires(0.0);
  // Dense output on the 1 ms grid (CV_ONE_STEP + CVodeGetDky): root functions are evaluated
  // once per step, not once per grid point as CV_NORMAL's return-time root check would.
  N_Vector ydense = N_VClone(sun.y);
  if (!ydense) throw std::runtime_error("N_VClone failed");
  struct VecGuard {
    N_Vector v;
    ~VecGuard() { N_VDestroy(v); }
  } ydense_guard{ydense};
  long next_k = 1;
  auto on_grid = [&](double a, double b) { return std::abs(a - b) <= 1e-12 * std::max(1.0, b); };
  // Grid points strictly before tlimit, interpolated within the last step.
  auto record_before = [&](double tlimit) {
    while (next_k <= n_metric) {
      const double tk = static_cast<double>(next_k) / kMetricRate;
      if (tk > tlimit || on_grid(tk, tlimit)) break;
      check(CVodeGetDky(sun.mem, tk, 0, ydense), "CVodeGetDky");
      record_point(tk, next_k, N_VGetArrayPointer(ydense));
      sum.t_end = tk;
      ++next_k;
    }
  };
  // The grid point at t itself, if any, from the current state (after the event at t).
  auto record_at = [&](double t_now) {
    if (next_k <= n_metric && on_grid(static_cast<double>(next_k) / kMetricRate, t_now)) {
      record_point(static_cast<double>(next_k) / kMetricRate, next_k, y);
      sum.t_end = t_now;
      ++next_k;
    }
  };
  std::deque<std::pair<double, int>> recent;  // (time, component) of mode changes
  double last_event_t = -1.0;
  int events_here = 0;
  std::array<int, 16> root_info{};
  const double horizon = s.solver.horizon;

  try {
    while (next_k <= n_metric) {
      {
        // Never ask CVODE to integrate towards the time it is at.
        if (horizon - t <= 1e-13 * std::max(1.0, horizon)) {
          record_at(horizon);
          break;
        }
        double tstop = horizon;
        if (sys.sampled())
          tstop = std::min(horizon, static_cast<double>(sample_k + 1) / s.controller.sample_rate);
        check(CVodeSetStopTime(sun.mem, tstop), "CVodeSetStopTime");
        double tret = t;
        const int flag = CVode(sun.mem, horizon, sun.y, &tret, CV_ONE_STEP);
        if (flag < 0) {
          sum.status = RunStatus::solver_failure;
          char buf[200];
          std::snprintf(buf, sizeof buf, "CVode failed with %s at t = %.9g s",
                        CVodeGetReturnFlagName(flag), tret);
          sum.message = buf;
          if (!cvode_message.empty()) sum.message += " (" + cvode_message + ")";
          sum.t_end = tret;
          throw StopRun{};
        }
        long nst = 0;
        CVodeGetNumSteps(sun.mem, &nst);
        if (sum.stats.steps + nst > s.solver.max_steps) {
          char buf[200];
          std::snprintf(buf, sizeof buf,
                        "CV_TOO_MUCH_WORK: more than solver.max_steps = %ld steps by t = %.9g s",
                        s.solver.max_steps, tret);
          sum.status = RunStatus::solver_failure;
          sum.message = buf;
          sum.t_end = tret;
          throw StopRun{};
        }
        record_before(tret);
        t = tret;
        if (flag == CV_ROOT_RETURN) {
          check(CVodeGetRootInfo(sun.mem, root_info.data()), "CVodeGetRootInfo");
          if (root_info[kRootPitch] != 0) {
            as.pitch_ok = false;
            sum.status = RunStatus::pitch_guard;
            char buf[160];
            std::snprintf(buf, sizeof buf,
                          "pitch reached the guard |pitch| = %.1f deg at t = %.6f s",
                          s.pitch_guard * 180.0 / 3.14159265358979323846, t);
            sum.message = buf;
            sum.t_end = t;
            throw StopRun{};
          }
          for (int i = 0; i < 3; ++i) {
            if (root_info[kRootTension + i] != 0) {
              const bool push = root_info[kRootTension + i] < 0;
              add_event(t, push ? EventKind::wire_push : EventKind::wire_pull, i, 0.0);
              wire_sign[i] = push ? -1 : 1;
              if (push) {
                as.wires_pulling = false;
                if (0.0 < as.min_tension) {
                  as.min_tension = 0.0;
                  as.min_tension_wire = i;
                  as.min_tension_time = t;
                }
              }
            }
            const int lo = root_info[kRootTrolleyLow + i], hi = root_info[kRootTrolleyHigh + i];
            if (lo != 0 || hi != 0) {
              const bool leaves = (lo < 0) || (hi < 0);
              trolley_in[i] = leaves ? 0 : 1;
              if (leaves) as.trolleys_on_rails = false;
              add_event(t, leaves ? EventKind::trolley_limit : EventKind::trolley_back, i,
                        lo != 0 ? s.geometry.rails[i].travel_min : s.geometry.rails[i].travel_max);
            }
          }
          unsigned fired = 0;
          for (int i = 0; i < 6; ++i)
            if (root_info[kRootComponents + i] != 0) fired |= 1u << i;
          if (fired) {
            ClosedLoop::ModeChange ch[6];
            const unsigned before = sys.sliding();
            const int nc = sys.decide_modes(t, y, fired, false, ch);
            account_sliding(before, sys.sliding(), t);
            for (int c = 0; c < nc; ++c) {
              add_event(t, ch[c].kind, ch[c].index, ch[c].value);
              ++sum.stats.events;
              recent.emplace_back(t, ch[c].index);
            }
            // Chattering guards: restarts at one instant, and events in a sliding window.
            if (std::abs(t - last_event_t) <= 1e-12 * std::max(1.0, t)) {
              ++events_here;
            } else {
              events_here = 0;
              last_event_t = t;
            }
            while (!recent.empty() && recent.front().first < t - s.solver.chattering_window)
              recent.pop_front();
            const bool stuck = events_here >= s.solver.max_events_at_instant;
            if (stuck || static_cast<int>(recent.size()) > s.solver.chattering_events) {
              std::array<int, 6> count{};
              for (const auto& r : recent) ++count[r.second];
              int worst = 0;
              for (int i = 1; i < 6; ++i)
                if (count[i] > count[worst]) worst = i;
              char buf[240];
              if (stuck)
                std::snprintf(buf, sizeof buf,
                              "surface s_%d is stuck: %d restarts at t = %.9g s without progress",
                              worst + 1, events_here, t);
              else
                std::snprintf(buf, sizeof buf,
                              "surface s_%d chattered: %d events on it (%zu in all) in [%.6f, "
                              "%.6f] s",
                              worst + 1, count[worst], recent.size(), recent.front().first, t);
              sum.status = RunStatus::chattering;
              sum.message = buf;
              sum.t_end = t;
              throw StopRun{};
            }
            restart(t);
          }
          record_at(t);
          continue;
        }
        if (flag == CV_TSTOP_RETURN && sys.sampled() && t < horizon) {
          ++sample_k;
          t = static_cast<double>(sample_k) / s.controller.sample_rate;
          as.projection_clips += sys.sample(t, y, sample_dt);
          double h_last = 0.0;
          CVodeGetLastStep(sun.mem, &h_last);
          restart(t);
          // The held input is smooth between samples: start from the step the last segment
          // reached rather than CVODE's cautious first-step estimate.
          if (h_last > 0.0)
            check(CVodeSetInitStep(sun.mem, std::min(h_last, sample_dt)), "CVodeSetInitStep");
          record_at(t);
          continue;
        }
        record_at(t);  // CV_SUCCESS (one step) or CV_TSTOP_RETURN at the horizon
      }
    }
  } catch (const CvodeError& e) {
    sum.status = RunStatus::solver_failure;
    char buf[240];
    std::snprintf(buf, sizeof buf, "%s at t = %.9g s", e.what(), t);
    sum.message = buf;
    sum.t_end = t;
  } catch (const StopRun&) {
    // status and message already set
  }
  accumulate_stats(sun.mem, sum.stats);
  account_sliding(sys.sliding(), 0, sum.t_end);
  acc.finish(sum.metrics);
  as.projection_active = as.projection_clips > 0;
  if (as.min_tension > 1e299) as.min_tension = 0.0;
  result.series = std::move(rec.channels);
  sum.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return result;
}

}  // namespace wiresim
