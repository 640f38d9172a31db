// CVODE behind the integrator layer (integrator.hpp), in the shape of the SUNDIALS examples:
// one SUNContext per integration, every resource owned, every flag checked.
#include <cvodes/cvodes.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_linearsolver.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "sundials_callbacks.hpp"
#include "sundials_fast.hpp"
#include "wiresim/integrator.hpp"

namespace wiresim {

namespace {

// CVodeGetReturnFlagName returns a malloc'd copy (SUNDIALS 6): take it into a std::string and
// free it.
std::string cvode_flag_name(int flag) {
  char* name = CVodeGetReturnFlagName(flag);
  std::string copy = name != nullptr ? name : "unknown CVODE flag";
  std::free(name);
  return copy;
}

void check(int flag, const char* call) {
  if (flag < 0) throw IntegratorError(call, flag, cvode_flag_name(flag).c_str());
}

int sens_callback(int, sunrealtype t, N_Vector y, N_Vector ydot, int j, N_Vector s, N_Vector sdot,
                  void* user, N_Vector, N_Vector) {
  const auto* sys = static_cast<const OdeSystem*>(user);
  using sundials_callbacks::data;
  const int r = sys->sens_rhs(t, data(y), data(ydot), j, data(s), data(sdot), sys->user);
  if (r != 0) return r;
  const double* d = data(sdot);
  for (int i = 0; i < sys->size; ++i)
    if (!std::isfinite(d[i])) return 1;
  return 0;
}

// CVSensRhsFn: every sensitivity at once (OdeSystem::sens_rhs_all), in chunks of kSensChunk
// parameters (the pointer arrays on the stack: no allocation).
int sens_all_callback(int ns, sunrealtype t, N_Vector y, N_Vector, N_Vector* ys, N_Vector* ysdot,
                      void* user, N_Vector, N_Vector) {
  const auto* sys = static_cast<const OdeSystem*>(user);
  using sundials_callbacks::data;
  const double* s[OdeSystem::kSensChunk] = {};
  double* sdot[OdeSystem::kSensChunk] = {};
  for (int j0 = 0; j0 < ns; j0 += OdeSystem::kSensChunk) {
    const int n = std::min(OdeSystem::kSensChunk, ns - j0);
    for (int k = 0; k < n; ++k) s[k] = data(ys[j0 + k]), sdot[k] = data(ysdot[j0 + k]);
    const int r = sys->sens_rhs_all(t, data(y), j0, n, s, sdot, sys->user);
    if (r != 0) return r;
    for (int k = 0; k < n; ++k)
      for (int i = 0; i < sys->size; ++i)
        if (!std::isfinite(sdot[k][i])) return 1;
  }
  return 0;
}

// CVodeGetDky (k = 0) sums the Nordsieck array as N_VLinearCombination(q + 1, c, zn, dky),
// dispatched on dky's own operations. A serial vector without fused operations (the default)
// takes the generic path: N_VScale(c_0, zn[q], dky), then N_VLinearSum(c_j, zn[j], 1, dky, dky)
// (its axpy branch, y += a x), i.e. per entry z = c_0 x_0, then z += c_j x_j in order; the
// scale and axpy special cases (c = +-1) give the same bits. This operation does exactly that
// for the vector's own length only: a head vector of length n receives y(t)'s first n entries
// with the bits of a full CVodeGetDky (tested: Integrator.HeadInterpolationIsTheFullOnesBits).
int head_linear_combination(int nvec, sunrealtype* c, N_Vector* x, N_Vector z) {
  if (nvec < 1) return -1;
  const sunindextype n = N_VGetLength_Serial(z);
  double* zd = N_VGetArrayPointer(z);
  const double* x0 = N_VGetArrayPointer(x[0]);
  for (sunindextype i = 0; i < n; ++i) zd[i] = c[0] * x0[i];
  for (int v = 1; v < nvec; ++v) {
    const double* xv = N_VGetArrayPointer(x[v]);
    for (sunindextype i = 0; i < n; ++i) zd[i] += c[v] * xv[i];
  }
  return 0;
}

// The Nordsieck array of the last step, seen through CVodeGetDky: an empty vector whose
// linear combination records the vectors CVodeGetDky sums (zn[q], ..., zn[0], in that order)
// instead of summing them (interpolate_head).
struct NordsieckView {
  static constexpr int kMax = 13;  // BDF order <= 5, Adams <= 12: at most 13 vectors
  int count = 0;
  const double* zn[kMax] = {};
};

int capture_linear_combination(int nvec, sunrealtype*, N_Vector* x, N_Vector z) {
  auto* v = static_cast<NordsieckView*>(z->content);
  if (nvec < 1 || nvec > NordsieckView::kMax) return -1;
  v->count = nvec;
  for (int i = 0; i < nvec; ++i) v->zn[i] = N_VGetArrayPointer(x[i]);
  return 0;
}

}  // namespace

struct CvodeIntegrator::Impl {
  OdeSystem sys;
  IntegratorOptions opt;
  SUNContext ctx = nullptr;
  N_Vector y = nullptr;
  N_Vector dense = nullptr;
  N_Vector head = nullptr;  // the first entries only (interpolate_head)
  // interpolate_head's view of the last step's Nordsieck array (valid until the next step or
  // restart) and the step's end and size.
  N_Vector capture = nullptr;
  NordsieckView zn;
  bool zn_valid = false;
  // zn[j]'s data, j < zn_known: CVODE allocates the Nordsieck vectors once (CVodeInit) and
  // never exchanges them, so a capture stays valid until the order exceeds what it saw.
  const double* zn_data[NordsieckView::kMax] = {};
  int zn_known = 0;
  bool zn_reuse = true;  // false for good if a capture ever disagrees with CVodeGetLastOrder
  double zn_tn = 0.0, zn_h = 0.0;
  N_Vector atol = nullptr;
  SUNMatrix jac = nullptr;
  SUNLinearSolver ls = nullptr;
  N_Vector* ys = nullptr;        // sensitivities at the present time (CVodeGetSens)
  N_Vector* ys_dense = nullptr;  // interpolated sensitivities (CVodeGetSensDky)
  int ns = 0;
  void* mem = nullptr;
  std::string failure_flag_name;  // owns the name a failed step's StepResult points at
  std::string message;            // CVODE's own words for its last error
  SolverStatistics done;          // counters of the finished segments
  int sens_method() const { return opt.sens_staggered ? CV_STAGGERED : CV_SIMULTANEOUS; }
  bool batched_sens() const { return sys.sens_rhs_all != nullptr; }

  ~Impl() {
    if (mem) CVodeFree(&mem);
    if (ys) N_VDestroyVectorArray(ys, ns);
    if (ys_dense) N_VDestroyVectorArray(ys_dense, ns);
    if (ls) SUNLinSolFree(ls);
    if (jac) SUNMatDestroy(jac);
    if (atol) N_VDestroy(atol);
    if (head) N_VDestroy(head);
    if (capture) {
      capture->content = nullptr;
      N_VFreeEmpty(capture);
    }
    if (dense) N_VDestroy(dense);
    if (y) N_VDestroy(y);
    if (ctx) SUNContext_Free(&ctx);
  }

  // Adds the counters of the present segment (since CVodeInit/CVodeReInit) to `st`.
  void add_segment(SolverStatistics& st) const {
    long v = 0;
    check(CVodeGetNumSteps(mem, &v), "CVodeGetNumSteps"), st.steps += v;
    check(CVodeGetNumRhsEvals(mem, &v), "CVodeGetNumRhsEvals"), st.rhs_evals += v;
    check(CVodeGetNumLinRhsEvals(mem, &v), "CVodeGetNumLinRhsEvals"), st.rhs_evals += v;
    check(CVodeGetNumJacEvals(mem, &v), "CVodeGetNumJacEvals"), st.jac_evals += v;
    check(CVodeGetNumLinSolvSetups(mem, &v), "CVodeGetNumLinSolvSetups"), st.lin_setups += v;
    check(CVodeGetNumNonlinSolvIters(mem, &v), "CVodeGetNumNonlinSolvIters"), st.nonlin_iters += v;
    check(CVodeGetNumNonlinSolvConvFails(mem, &v), "CVodeGetNumNonlinSolvConvFails"),
        st.nonlin_conv_fails += v;
    check(CVodeGetNumErrTestFails(mem, &v), "CVodeGetNumErrTestFails"), st.err_test_fails += v;
    check(CVodeGetNumGEvals(mem, &v), "CVodeGetNumGEvals"), st.root_evals += v;
    if (ns > 0) {
      // The sensitivities' right-hand sides are difference quotients of f: count those calls.
      // each user sensitivity RHS is two evaluations of f per parameter; CVODES counts a
      // batched call (all parameters) once
      check(CVodeGetSensNumRhsEvals(mem, &v), "CVodeGetSensNumRhsEvals"),
          st.rhs_evals += 2 * v * (batched_sens() ? ns : 1);
      check(CVodeGetNumRhsEvalsSens(mem, &v), "CVodeGetNumRhsEvalsSens"), st.rhs_evals += v;
      check(CVodeGetSensNumErrTestFails(mem, &v), "CVodeGetSensNumErrTestFails"),
          st.err_test_fails += v;
    }
    double h = 0;
    check(CVodeGetLastStep(mem, &h), "CVodeGetLastStep");
    if (h > 0) st.last_step = h;
  }
};

CvodeIntegrator::CvodeIntegrator(const OdeSystem& system, const IntegratorOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.sys = system;
  m.opt = options;
  if (options.method != IntegratorMethod::bdf && options.method != IntegratorMethod::adams)
    throw std::invalid_argument("CvodeIntegrator runs bdf or adams only");
  if (options.sensitivities && (system.n_params <= 0 || !system.params || !system.param_scales))
    throw std::invalid_argument("sensitivities were asked for but the system has no parameters");
  if (options.linear_solver == LinearSolverKind::automatic)
    throw std::invalid_argument("linear solver 'auto' must be resolved by the scenario");
  if (options.jacobian == JacobianKind::exact && !system.jacobian)
    throw std::invalid_argument("an exact Jacobian was asked for but the system supplies none");
  if (options.unit_block < 0 || options.unit_block >= system.size)
    throw std::invalid_argument("unit_block must lie in [0, the state size)");
  if (!options.atol_vector.empty() && static_cast<int>(options.atol_vector.size()) != system.size)
    throw std::invalid_argument("atol_vector does not have one entry per state");
  if (system.roots > 64) throw std::invalid_argument("more than 64 root functions");
  if (SUNContext_Create(nullptr, &m.ctx) != 0) throw std::runtime_error("SUNContext_Create failed");
  m.y = N_VNew_Serial(system.size, m.ctx);
  // before any clone: CVODE's internal vectors and the sensitivities copy y's operation table
  if (m.y && options.fast_kernels) sundials_fast::use_fast_vector_ops(m.y);
  m.mem = CVodeCreate(options.method == IntegratorMethod::bdf ? CV_BDF : CV_ADAMS, m.ctx);
  if (!m.y || !m.mem) throw std::runtime_error("CVODE allocation failed");
  if (options.sensitivities) {
    m.ns = system.n_params;
    m.ys = N_VCloneVectorArray(m.ns, m.y);
    m.ys_dense = N_VCloneVectorArray(m.ns, m.y);
    if (!m.ys || !m.ys_dense) throw std::runtime_error("N_VCloneVectorArray failed");
    for (int j = 0; j < m.ns; ++j) N_VConst(0.0, m.ys[j]);
  }
}

CvodeIntegrator::~CvodeIntegrator() = default;

double* CvodeIntegrator::state() { return N_VGetArrayPointer(impl_->y); }
int CvodeIntegrator::size() const { return impl_->sys.size; }

void CvodeIntegrator::initialise(double t0) {
  Impl& m = *impl_;
  check(CVodeInit(m.mem, sundials_callbacks::rhs, t0, m.y), "CVodeInit");
  check(CVodeSetUserData(m.mem, &m.sys), "CVodeSetUserData");
  check(CVodeSetErrHandlerFn(m.mem, sundials_callbacks::error, &m.message), "CVodeSetErrHandlerFn");
  if (m.opt.atol_vector.empty()) {
    check(CVodeSStolerances(m.mem, m.opt.rtol, m.opt.atol), "CVodeSStolerances");
  } else {
    m.atol = sundials_callbacks::absolute_tolerances(m.opt.atol_vector, m.ctx);
    check(CVodeSVtolerances(m.mem, m.opt.rtol, m.atol), "CVodeSVtolerances");
  }
  m.jac = SUNDenseMatrix(m.sys.size, m.sys.size, m.ctx);
  if (!m.jac) throw std::runtime_error("dense matrix allocation failed");
  if (m.opt.fast_kernels) sundials_fast::use_fast_matrix_ops(m.jac);  // and CVODE's clone of it
  if (m.opt.linear_solver == LinearSolverKind::eigen) {
    m.ls = sundials_fast::eigen_linear_solver(m.sys.size, m.ctx);
  } else if (m.opt.linear_solver == LinearSolverKind::schur && m.opt.unit_block > 0) {
    m.ls =
        sundials_fast::schur_linear_solver(m.sys.size, m.opt.unit_block, m.opt.fast_kernels, m.ctx);
  } else {  // sundials, or schur without a block to eliminate (the same arithmetic)
    m.ls = SUNLinSol_Dense(m.y, m.jac, m.ctx);
    // SUNDIALS' own factorisation, compiled with optimisation when the build has its source
    if (m.ls && m.opt.fast_kernels) sundials_fast::use_fast_dense_solver(m.ls);
  }
  if (!m.ls) throw std::runtime_error("dense linear solver allocation failed");
  check(CVodeSetLinearSolver(m.mem, m.ls, m.jac), "CVodeSetLinearSolver");
  if (m.opt.jacobian == JacobianKind::exact)
    check(CVodeSetJacFn(m.mem, sundials_callbacks::jacobian), "CVodeSetJacFn");
  if (m.opt.max_step > 0) check(CVodeSetMaxStep(m.mem, m.opt.max_step), "CVodeSetMaxStep");
  if (m.opt.max_order > 0) check(CVodeSetMaxOrd(m.mem, m.opt.max_order), "CVodeSetMaxOrd");
  if (m.opt.lsetup_frequency > 0)
    check(CVodeSetLSetupFrequency(m.mem, m.opt.lsetup_frequency), "CVodeSetLSetupFrequency");
  if (m.opt.jac_eval_frequency > 0)
    check(CVodeSetJacEvalFrequency(m.mem, m.opt.jac_eval_frequency), "CVodeSetJacEvalFrequency");
  if (m.opt.nonlin_conv_coef > 0)
    check(CVodeSetNonlinConvCoef(m.mem, m.opt.nonlin_conv_coef), "CVodeSetNonlinConvCoef");
  if (m.sys.roots > 0) {
    check(CVodeRootInit(m.mem, m.sys.roots, sundials_callbacks::roots), "CVodeRootInit");
    check(CVodeSetNoInactiveRootWarn(m.mem), "CVodeSetNoInactiveRootWarn");
  }
  m.dense = N_VClone(m.y);
  if (!m.dense) throw std::runtime_error("N_VClone failed");
  if (m.opt.sensitivities) {
    // s_j(t0) as the caller wrote it into sensitivity(j) (zero unless written).
    if (m.batched_sens()) {
      check(CVodeSensInit(m.mem, m.ns, m.sens_method(), sens_all_callback, m.ys), "CVodeSensInit");
    } else if (m.sys.sens_rhs) {
      check(CVodeSensInit1(m.mem, m.ns, m.sens_method(), sens_callback, m.ys), "CVodeSensInit1");
    } else {
      check(CVodeSensInit(m.mem, m.ns, m.sens_method(), nullptr, m.ys), "CVodeSensInit");
      check(
          CVodeSetSensParams(m.mem, m.sys.params, const_cast<double*>(m.sys.param_scales), nullptr),
          "CVodeSetSensParams");
      check(CVodeSetSensDQMethod(m.mem, CV_CENTERED, 0.0), "CVodeSetSensDQMethod");
    }
    // Error control on the sensitivities, on the scaled sensitivities p_j s_j with rtol and
    // an absolute tolerance of max(atol, 1e-10) (not CVodeSensEEtolerances' atol / |p_j|:
    // s_j(0) = 0, and at atol = 1e-13 the difference quotients' rounding fails the error test).
    {
      std::vector<double> atol_s(static_cast<std::size_t>(m.ns));
      for (int j = 0; j < m.ns; ++j)
        atol_s[j] = std::max(m.opt.atol, m.opt.sens_atol) / m.sys.param_scales[j];
      check(CVodeSensSStolerances(m.mem, m.opt.rtol, atol_s.data()), "CVodeSensSStolerances");
    }
    check(CVodeSetSensErrCon(m.mem, m.opt.sens_error_control ? SUNTRUE : SUNFALSE),
          "CVodeSetSensErrCon");
  }
}

void CvodeIntegrator::set_root_directions(const int* directions) {
  // CVODE takes a non-const array; it copies it.
  int dir[64];
  for (int i = 0; i < impl_->sys.roots; ++i) dir[i] = directions[i];
  check(CVodeSetRootDirection(impl_->mem, dir), "CVodeSetRootDirection");
}

void CvodeIntegrator::set_stop_time(double t) {
  check(CVodeSetStopTime(impl_->mem, t), "CVodeSetStopTime");
}

void CvodeIntegrator::set_initial_step(double h) {
  check(CVodeSetInitStep(impl_->mem, h), "CVodeSetInitStep");
}

StepResult CvodeIntegrator::step(double tout, double t_now) {
  StepResult r;
  double tret = t_now;
  impl_->zn_valid = false;
  const int flag = CVode(impl_->mem, tout, impl_->y, &tret, CV_ONE_STEP);
  r.t = tret;
  if (flag < 0) {
    r.outcome = StepOutcome::failure;
    impl_->failure_flag_name = cvode_flag_name(flag);
    r.flag_name = impl_->failure_flag_name.c_str();
  } else if (flag == CV_ROOT_RETURN) {
    r.outcome = StepOutcome::root;
  } else if (flag == CV_TSTOP_RETURN) {
    r.outcome = StepOutcome::stop_time;
  }
  if (flag >= 0 && impl_->ns > 0) {
    double ts = tret;
    check(CVodeGetSens(impl_->mem, &ts, impl_->ys), "CVodeGetSens");
  }
  return r;
}

void CvodeIntegrator::root_info(int* out) const {
  check(CVodeGetRootInfo(impl_->mem, out), "CVodeGetRootInfo");
}

const double* CvodeIntegrator::interpolate(double t) {
  check(CVodeGetDky(impl_->mem, t, 0, impl_->dense), "CVodeGetDky");
  return N_VGetArrayPointer(impl_->dense);
}

const double* CvodeIntegrator::interpolate_head(double t, int n) {
  Impl& m = *impl_;
  if (n <= 0 || n >= m.sys.size) return interpolate(t);
  if (!m.head || NV_LENGTH_S(m.head) != n) {
    if (m.head) N_VDestroy(m.head);
    m.head = N_VNew_Serial(n, m.ctx);
    if (!m.head) throw std::runtime_error("N_VNew_Serial failed");
    m.head->ops->nvlinearcombination = head_linear_combination;  // this vector's own table
  }
  // CVodeGetDky (k = 0) at t in the last step [t_n - h, t_n] sums c_j zn[j], j = q .. 0, with
  // s = (t - t_n) / h and c_j = s^j by repeated multiplication, through the vector's linear
  // combination (head_linear_combination). The same sum is formed here from the Nordsieck
  // vectors CVodeGetDky passes (captured once per step), without CVodeGetDky's per-call
  // overhead: the same bits (Integrator.HeadInterpolationIsTheFullOnesBits). Outside the last
  // step CVodeGetDky itself is called (and reports CV_BAD_T).
  if (!m.zn_valid) {
    if (!m.capture) {
      m.capture = N_VNewEmpty(m.ctx);
      if (!m.capture) throw std::runtime_error("N_VNewEmpty failed");
      m.capture->content = &m.zn;
      m.capture->ops->nvlinearcombination = capture_linear_combination;
    }
    check(CVodeGetCurrentTime(m.mem, &m.zn_tn), "CVodeGetCurrentTime");
    check(CVodeGetLastStep(m.mem, &m.zn_h), "CVodeGetLastStep");
    // CVodeGetDky sums zn[q], ..., zn[0] with q the order of the step just taken (CVODE changes
    // the order only when the next step begins): from the vectors captured before, when they
    // reach that order; otherwise captured through CVodeGetDky once more.
    // (No step since CVodeInit / CVodeReInit, h = 0: nothing to interpolate from.)
    m.zn_valid = m.zn_h != 0.0;
    if (m.zn_valid) {
      int q = 0;
      check(CVodeGetLastOrder(m.mem, &q), "CVodeGetLastOrder");
      if (!m.zn_reuse || q + 1 > m.zn_known) {
        check(CVodeGetDky(m.mem, m.zn_tn, 0, m.capture), "CVodeGetDky");
        const int count = m.zn.count;
        for (int v = 0; v < count; ++v) m.zn_data[count - 1 - v] = m.zn.zn[v];
        m.zn_known = std::max(m.zn_known, count);
        if (count != q + 1) m.zn_reuse = false;
      } else {
        m.zn.count = q + 1;
        for (int v = 0; v <= q; ++v) m.zn.zn[v] = m.zn_data[q - v];
      }
    }
  }
  const double tp = m.zn_tn - m.zn_h, tn = m.zn_tn;
  if (!m.zn_valid || !((t >= std::min(tp, tn) && t <= std::max(tp, tn)))) {
    check(CVodeGetDky(m.mem, t, 0, m.head), "CVodeGetDky");
    return NV_DATA_S(m.head);
  }
  // c_j = s^j as CVodeGetDky forms it (c = 1, then j multiplications by s: each power is the
  // previous one times s, the same roundings), and per entry the sum c_q zn[q] + ... + c_0 zn[0]
  // in head_linear_combination's order (the head vector is none of the zn).
  const double s = (t - m.zn_tn) / m.zn_h;
  double* zd = NV_DATA_S(m.head);
  const int q = m.zn.count - 1;
  double c[NordsieckView::kMax];
  c[0] = 1.0;
  for (int j = 1; j <= q; ++j) c[j] = c[j - 1] * s;
  const double* const* x = m.zn.zn;
  // Two entries at a time in SSE2 lanes (each lane the same product and sum as a scalar).
  using Pair = double __attribute__((vector_size(16)));
  auto load = [](const double* p) {
    Pair r;
    std::memcpy(&r, p, sizeof r);
    return r;
  };
  int i = 0;
  for (; i + 1 < n; i += 2) {
    Pair z = c[q] * load(x[0] + i);
    for (int v = 1; v <= q; ++v) z += c[q - v] * load(x[v] + i);
    std::memcpy(zd + i, &z, sizeof z);
  }
  for (; i < n; ++i) {
    double z = c[q] * x[0][i];
    for (int v = 1; v <= q; ++v) z += c[q - v] * x[v][i];
    zd[i] = z;
  }
  return zd;
}

void CvodeIntegrator::restart(double t) {
  impl_->zn_valid = false;
  impl_->add_segment(impl_->done);
  check(CVodeReInit(impl_->mem, t, impl_->y), "CVodeReInit");
  if (impl_->ns > 0)
    check(CVodeSensReInit(impl_->mem, impl_->sens_method(), impl_->ys), "CVodeSensReInit");
}

long CvodeIntegrator::total_steps() const {
  long v = 0;
  check(CVodeGetNumSteps(impl_->mem, &v), "CVodeGetNumSteps");
  return impl_->done.steps + v;
}

double CvodeIntegrator::last_step() const {
  double h = 0;
  check(CVodeGetLastStep(impl_->mem, &h), "CVodeGetLastStep");
  return h;
}

void CvodeIntegrator::statistics(SolverStatistics& stats) const {
  SolverStatistics s = impl_->done;
  impl_->add_segment(s);
  stats.steps = s.steps;
  stats.rhs_evals = s.rhs_evals;
  stats.jac_evals = s.jac_evals;
  stats.lin_setups = s.lin_setups;
  stats.nonlin_iters = s.nonlin_iters;
  stats.nonlin_conv_fails = s.nonlin_conv_fails;
  stats.err_test_fails = s.err_test_fails;
  stats.root_evals = s.root_evals;
  stats.last_step = s.last_step;
}

const std::string& CvodeIntegrator::last_message() const { return impl_->message; }

int CvodeIntegrator::sensitivity_count() const { return impl_->ns; }

double* CvodeIntegrator::sensitivity(int j) {
  if (j < 0 || j >= impl_->ns) throw std::out_of_range("sensitivity index");
  return N_VGetArrayPointer(impl_->ys[j]);
}

const double* CvodeIntegrator::interpolate_sensitivity(double t, int j) {
  if (j < 0 || j >= impl_->ns) throw std::out_of_range("sensitivity index");
  check(CVodeGetSensDky1(impl_->mem, t, 0, j, impl_->ys_dense[j]), "CVodeGetSensDky1");
  return N_VGetArrayPointer(impl_->ys_dense[j]);
}

std::unique_ptr<Integrator> make_integrator(const OdeSystem& system,
                                            const IntegratorOptions& options) {
  switch (options.method) {
    case IntegratorMethod::bdf:
    case IntegratorMethod::adams:
      return std::make_unique<CvodeIntegrator>(system, options);
    case IntegratorMethod::erk:
    case IntegratorMethod::dirk:
      return std::make_unique<ArkodeIntegrator>(system, options);
    case IntegratorMethod::automatic:
      throw std::invalid_argument("integrator method 'auto' must be resolved by the scenario");
  }
  throw std::invalid_argument("unknown integrator method");
}

}  // namespace wiresim
