// A small hybrid integrator for the elastic plant alone (no controller), for the physics tests
// of MODEL.md §10: CVODE BDF with Newton and the plant's exact Jacobian (elastic_jacobian),
// root finding on the wire witnesses (e_i, f_i) and the trolley witnesses, modes switched and
// the integrator re-initialised at every event. The engine's own loop (the integrator layer)
// does the same with a controller; this one takes its inputs as a function of time.
#pragma once

#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

#include "wiresim/elastic.hpp"

namespace wiresim::test {

struct PlantEvent {
  enum Kind { slack, taut, stop_arrive, stop_leave, limit_enter, limit_leave } kind;
  int index;  ///< wire or trolley
  double t;
  ElasticState y;
};

struct PlantRun {
  std::vector<double> t;
  std::vector<ElasticState> y;
  std::vector<ElasticModes> modes;
  std::vector<PlantEvent> events;
  long steps = 0;
};

class PlantDriver {
 public:
  Geometry geometry;
  Body body;
  ElasticParams params;
  std::function<ElasticInputs(double)> inputs;
  double rtol = 1e-10;
  ElasticState atol = ElasticState::Constant(1e-12);
  double stop_tol = 1e-9;  ///< m, for the trolley decision at an event

  /// Integrates from (0, y0) to t_end, output every dt, starting in the physical modes.
  PlantRun run(const ElasticState& y0, double t_end, double dt) {
    PlantRun out;
    modes_ = initial_modes(y0, 0.0);
    Resources r;
    if (SUNContext_Create(nullptr, &r.ctx) != 0) throw std::runtime_error("SUNContext_Create");
    r.y = N_VNew_Serial(kElasticStates, r.ctx);
    r.atol = N_VNew_Serial(kElasticStates, r.ctx);
    r.mem = CVodeCreate(CV_BDF, r.ctx);
    if (!r.y || !r.atol || !r.mem) throw std::runtime_error("CVODE allocation");
    double* yd = N_VGetArrayPointer(r.y);
    for (int k = 0; k < kElasticStates; ++k) {
      yd[k] = y0(k);
      N_VGetArrayPointer(r.atol)[k] = atol(k);
    }
    check(CVodeInit(r.mem, &PlantDriver::rhs, 0.0, r.y), "CVodeInit");
    check(CVodeSVtolerances(r.mem, rtol, r.atol), "CVodeSVtolerances");
    check(CVodeSetUserData(r.mem, this), "CVodeSetUserData");
    r.jac = SUNDenseMatrix(kElasticStates, kElasticStates, r.ctx);
    r.ls = SUNLinSol_Dense(r.y, r.jac, r.ctx);
    if (!r.jac || !r.ls) throw std::runtime_error("dense linear solver allocation");
    check(CVodeSetLinearSolver(r.mem, r.ls, r.jac), "CVodeSetLinearSolver");
    check(CVodeSetJacFn(r.mem, &PlantDriver::jac), "CVodeSetJacFn");
    check(CVodeSetMaxNumSteps(r.mem, 2000000), "CVodeSetMaxNumSteps");
    check(CVodeRootInit(r.mem, kRoots, &PlantDriver::roots), "CVodeRootInit");
    check(CVodeSetNoInactiveRootWarn(r.mem), "CVodeSetNoInactiveRootWarn");
    set_directions(r.mem);
    out.t.push_back(0.0);
    out.y.push_back(y0);
    out.modes.push_back(modes_);
    double t = 0.0;
    int k_out = 1;
    int restarts_here = 0;
    while (t < t_end - 1e-14) {
      while (k_out * dt <= t + 1e-12 * std::max(1.0, t)) ++k_out;  // an event on an output
      const double tout = std::min(t_end, k_out * dt);
      check(CVodeSetStopTime(r.mem, tout), "CVodeSetStopTime");
      const int flag = CVode(r.mem, tout, r.y, &t, CV_NORMAL);
      check(flag, "CVode");
      ElasticState y = Eigen::Map<const ElasticState>(yd);
      if (flag == CV_ROOT_RETURN) {
        int found[kRoots];
        check(CVodeGetRootInfo(r.mem, found), "CVodeGetRootInfo");
        apply_events(t, y, found, out.events);
        Eigen::Map<ElasticState> ym(yd);
        ym = y;
        check(CVodeReInit(r.mem, t, r.y), "CVodeReInit");
        set_directions(r.mem);
        if (++restarts_here > 50)
          throw std::runtime_error("event loop at t = " + std::to_string(t));
      } else {
        restarts_here = 0;
        ++k_out;
      }
      out.t.push_back(t);
      out.y.push_back(y);
      out.modes.push_back(modes_);
    }
    long n = 0;
    check(CVodeGetNumSteps(r.mem, &n), "CVodeGetNumSteps");
    out.steps = n;
    return out;
  }

  const ElasticModes& modes() const { return modes_; }

 private:
  static constexpr int kRoots = 6 + 3 * 7;
  ElasticModes modes_;

  struct Resources {
    SUNContext ctx = nullptr;
    N_Vector y = nullptr, atol = nullptr;
    SUNMatrix jac = nullptr;
    SUNLinearSolver ls = nullptr;
    void* mem = nullptr;
    ~Resources() {
      if (mem) CVodeFree(&mem);
      if (ls) SUNLinSolFree(ls);
      if (jac) SUNMatDestroy(jac);
      if (atol) N_VDestroy(atol);
      if (y) N_VDestroy(y);
      if (ctx) SUNContext_Free(&ctx);
    }
  };

  static void check(int flag, const char* call) {
    if (flag < 0)
      throw std::runtime_error(std::string(call) + " failed: " + CVodeGetReturnFlagName(flag));
  }

  ElasticModes initial_modes(const ElasticState& y, double t) const {
    ElasticModes m;
    const auto w = wire_kinematics(geometry, params, y);
    const ElasticInputs in = inputs(t);
    for (int i = 0; i < 3; ++i) {
      m.wire[i] = physical_wire_mode(w[i]);
      m.trolley[i] = decide_trolley_mode(geometry.rails[i], params, y(elastic_index::trolley + i),
                                         y(elastic_index::trolley_rate + i), in.command(i),
                                         in.trolley_rate_ff(i), stop_tol)
                         .mode;
    }
    return m;
  }

  void set_directions(void* mem) {
    int dir[kRoots];
    for (int i = 0; i < 3; ++i) {
      const int d = modes_.wire[i] == WireMode::taut ? -1 : +1;
      dir[2 * i] = d;
      dir[2 * i + 1] = d;
    }
    for (int k = 6; k < kRoots; ++k) dir[k] = -1;
    check(CVodeSetRootDirection(mem, dir), "CVodeSetRootDirection");
  }

  void apply_events(double t, ElasticState& y, const int* found, std::vector<PlantEvent>& log) {
    const auto ww = wire_witnesses(geometry, params, y);
    for (int i = 0; i < 3; ++i) {
      if (!found[2 * i] && !found[2 * i + 1]) continue;
      if (modes_.wire[i] == WireMode::taut) {
        modes_.wire[i] = WireMode::slack;
        log.push_back({PlantEvent::slack, i, t, y});
      } else {
        // rising through 0: taut if the other witness is positive too, or crossed with it
        const bool other_ok = (found[2 * i] && found[2 * i + 1]) ||
                              (found[2 * i] ? ww[i].force > 0.0 : ww[i].stretch > 0.0);
        if (other_ok) {
          modes_.wire[i] = WireMode::taut;
          log.push_back({PlantEvent::taut, i, t, y});
        }
      }
    }
    const ElasticInputs in = inputs(t);
    for (int i = 0; i < 3; ++i) {
      const int base = 6 + 7 * i;
      bool any = false;
      for (int k = 0; k < 7; ++k) any = any || found[base + k];
      if (!any) continue;
      const TrolleyMode before = modes_.trolley[i];
      double& lam = y(elastic_index::trolley + i);
      double& lam_d = y(elastic_index::trolley_rate + i);
      if (found[base + 6]) {
        // the mode's own exit: free (then the acceleration limit may still hold)
        modes_.trolley[i] = TrolleyMode::free;
        const double a = trolley_servo_acceleration(params, in, y, i);
        if (has_limit(params.trolley_accel_limit) &&
            (before == TrolleyMode::speed_min || before == TrolleyMode::speed_max ||
             before == TrolleyMode::stop_min || before == TrolleyMode::stop_max)) {
          if (a > params.trolley_accel_limit) modes_.trolley[i] = TrolleyMode::accel_max;
          if (a < -params.trolley_accel_limit) modes_.trolley[i] = TrolleyMode::accel_min;
        }
      } else {
        const TrolleyDecision d = decide_trolley_mode(
            geometry.rails[i], params, lam, lam_d, in.command(i), in.trolley_rate_ff(i), stop_tol);
        modes_.trolley[i] = d.mode;
        lam = d.lambda;
        lam_d = d.lambda_dot;
      }
      const TrolleyMode now = modes_.trolley[i];
      auto at_stop = [](TrolleyMode m) {
        return m == TrolleyMode::stop_min || m == TrolleyMode::stop_max;
      };
      if (at_stop(now) && !at_stop(before)) log.push_back({PlantEvent::stop_arrive, i, t, y});
      if (!at_stop(now) && at_stop(before)) log.push_back({PlantEvent::stop_leave, i, t, y});
      if (!at_stop(now) && now != TrolleyMode::free && before == TrolleyMode::free)
        log.push_back({PlantEvent::limit_enter, i, t, y});
      if (now == TrolleyMode::free && before != TrolleyMode::free && !at_stop(before))
        log.push_back({PlantEvent::limit_leave, i, t, y});
    }
  }

  static int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* user) {
    auto* d = static_cast<PlantDriver*>(user);
    const ElasticState ys = Eigen::Map<const ElasticState>(N_VGetArrayPointer(y));
    const ElasticState f =
        elastic_rhs(d->geometry, d->body, d->params, d->modes_, d->inputs(t), ys);
    Eigen::Map<ElasticState>(N_VGetArrayPointer(ydot)) = f;
    return f.allFinite() ? 0 : 1;
  }

  static int jac(sunrealtype t, N_Vector y, N_Vector, SUNMatrix j, void* user, N_Vector, N_Vector,
                 N_Vector) {
    auto* d = static_cast<PlantDriver*>(user);
    const ElasticState ys = Eigen::Map<const ElasticState>(N_VGetArrayPointer(y));
    ElasticJacobian dfdy;
    ElasticCommandJacobian dfdu;
    elastic_jacobian(d->geometry, d->body, d->params, d->modes_, d->inputs(t), ys, dfdy, dfdu);
    for (int c = 0; c < kElasticStates; ++c)
      for (int r = 0; r < kElasticStates; ++r) SM_ELEMENT_D(j, r, c) = dfdy(r, c);
    return 0;
  }

  static int roots(sunrealtype t, N_Vector y, sunrealtype* g, void* user) {
    auto* d = static_cast<PlantDriver*>(user);
    const ElasticState ys = Eigen::Map<const ElasticState>(N_VGetArrayPointer(y));
    const auto ww = wire_witnesses(d->geometry, d->params, ys);
    for (int i = 0; i < 3; ++i) {
      g[2 * i] = ww[i].stretch;
      g[2 * i + 1] = ww[i].force;
    }
    const ElasticInputs in = d->inputs(t);
    for (int i = 0; i < 3; ++i) {
      const TrolleyWitness w = trolley_witness(
          d->modes_.trolley[i], d->geometry.rails[i], d->params, ys(elastic_index::trolley + i),
          ys(elastic_index::trolley_rate + i), trolley_servo_acceleration(d->params, in, ys, i));
      for (int k = 0; k < 7; ++k) g[6 + 7 * i + k] = w[k];
    }
    return 0;
  }
};

}  // namespace wiresim::test
