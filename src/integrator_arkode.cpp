// ARKODE behind the integrator layer (integrator.hpp): one-step Runge-Kutta methods for the
// segments between controller samples (issue 11). A one-step method loses nothing when it is
// reset at a sample (ERKStepReset / ARKStepReset keep the counters and the options); BDF
// restarts at order 1 and rebuilds its history in every 1 ms segment.
//
// - erk:  ERKStep, Dormand-Prince 7(4,5) (ARKODE_DORMAND_PRINCE_7_4_5), the lead's prototype.
// - dirk: ARKStep with the implicit part only (ARKStepSetImplicit), ARKODE's default
//         4th-order DIRK table, Newton with a dense direct linear solver and the system's exact
//         Jacobian when it has one (JacobianKind::exact), else ARKODE's difference quotients.
// Root finding (ERKStepRootInit), stop times (exact sample instants), dense output
// (ERKStepGetDky, Hermite interpolant); every flag checked, statistics summed over the run.
#include <arkode/arkode_arkstep.h>
#include <arkode/arkode_erkstep.h>
#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sunlinsol/sunlinsol_dense.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <cmath>

#include "sundials_callbacks.hpp"
#include "sundials_fast.hpp"
#include "wiresim/integrator.hpp"

namespace wiresim {

namespace {

// ERKStepGetReturnFlagName and ARKStepGetReturnFlagName name the same ARK_* flags; the string
// is static in SUNDIALS 6 (it returns a malloc'd copy: keep our own static names).
const char* ark_flag_name(int flag) {
  switch (flag) {
    case ARK_SUCCESS:
      return "ARK_SUCCESS";
    case ARK_TSTOP_RETURN:
      return "ARK_TSTOP_RETURN";
    case ARK_ROOT_RETURN:
      return "ARK_ROOT_RETURN";
    case ARK_WARNING:
      return "ARK_WARNING";
    case ARK_TOO_MUCH_WORK:
      return "ARK_TOO_MUCH_WORK";
    case ARK_TOO_MUCH_ACC:
      return "ARK_TOO_MUCH_ACC";
    case ARK_ERR_FAILURE:
      return "ARK_ERR_FAILURE";
    case ARK_CONV_FAILURE:
      return "ARK_CONV_FAILURE";
    case ARK_LINIT_FAIL:
      return "ARK_LINIT_FAIL";
    case ARK_LSETUP_FAIL:
      return "ARK_LSETUP_FAIL";
    case ARK_LSOLVE_FAIL:
      return "ARK_LSOLVE_FAIL";
    case ARK_RHSFUNC_FAIL:
      return "ARK_RHSFUNC_FAIL";
    case ARK_FIRST_RHSFUNC_ERR:
      return "ARK_FIRST_RHSFUNC_ERR";
    case ARK_REPTD_RHSFUNC_ERR:
      return "ARK_REPTD_RHSFUNC_ERR";
    case ARK_UNREC_RHSFUNC_ERR:
      return "ARK_UNREC_RHSFUNC_ERR";
    case ARK_RTFUNC_FAIL:
      return "ARK_RTFUNC_FAIL";
    case ARK_MEM_FAIL:
      return "ARK_MEM_FAIL";
    case ARK_MEM_NULL:
      return "ARK_MEM_NULL";
    case ARK_ILL_INPUT:
      return "ARK_ILL_INPUT";
    case ARK_NO_MALLOC:
      return "ARK_NO_MALLOC";
    case ARK_BAD_K:
      return "ARK_BAD_K";
    case ARK_BAD_T:
      return "ARK_BAD_T";
    case ARK_BAD_DKY:
      return "ARK_BAD_DKY";
    case ARK_TOO_CLOSE:
      return "ARK_TOO_CLOSE";
    case ARK_NLS_INIT_FAIL:
      return "ARK_NLS_INIT_FAIL";
    case ARK_NLS_SETUP_FAIL:
      return "ARK_NLS_SETUP_FAIL";
    case ARK_NLS_OP_ERR:
      return "ARK_NLS_OP_ERR";
    case ARK_INTERP_FAIL:
      return "ARK_INTERP_FAIL";
    case ARK_VECTOROP_ERR:
      return "ARK_VECTOROP_ERR";
    default:
      return "ARK_UNKNOWN_FLAG";
  }
}

void check(int flag, const char* call) {
  if (flag < 0) throw IntegratorError(call, flag, ark_flag_name(flag));
}

}  // namespace

struct ArkodeIntegrator::Impl {
  OdeSystem sys;
  IntegratorOptions opt;
  bool erk = true;  // ERKStep; else ARKStep (implicit DIRK)
  SUNContext ctx = nullptr;
  N_Vector y = nullptr;
  N_Vector dense = nullptr;
  N_Vector atol = nullptr;
  SUNMatrix jac = nullptr;
  SUNLinearSolver ls = nullptr;
  void* mem = nullptr;
  std::string message;

  ~Impl() {
    if (mem) erk ? ERKStepFree(&mem) : ARKStepFree(&mem);
    if (ls) SUNLinSolFree(ls);
    if (jac) SUNMatDestroy(jac);
    if (atol) N_VDestroy(atol);
    if (dense) N_VDestroy(dense);
    if (y) N_VDestroy(y);
    if (ctx) SUNContext_Free(&ctx);
  }
};

ArkodeIntegrator::ArkodeIntegrator(const OdeSystem& system, const IntegratorOptions& options)
    : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.sys = system;
  m.opt = options;
  if (options.method != IntegratorMethod::erk && options.method != IntegratorMethod::dirk)
    throw std::invalid_argument("ArkodeIntegrator runs erk or dirk only");
  m.erk = options.method == IntegratorMethod::erk;
  if (options.sensitivities)
    throw std::invalid_argument("forward sensitivities are available with CVODES only");
  if (options.jacobian == JacobianKind::exact && !system.jacobian)
    throw std::invalid_argument("an exact Jacobian was asked for but the system supplies none");
  if (!options.atol_vector.empty() && static_cast<int>(options.atol_vector.size()) != system.size)
    throw std::invalid_argument("atol_vector does not have one entry per state");
  if (system.roots > 64) throw std::invalid_argument("more than 64 root functions");
  if (SUNContext_Create(nullptr, &m.ctx) != 0) throw std::runtime_error("SUNContext_Create failed");
  m.y = N_VNew_Serial(system.size, m.ctx);
  if (!m.y) throw std::runtime_error("N_VNew_Serial failed");
  // before any clone: ARKODE's internal vectors copy y's operation table (sundials_fast.hpp)
  if (options.fast_kernels) sundials_fast::use_fast_vector_ops(m.y);
}

ArkodeIntegrator::~ArkodeIntegrator() = default;

double* ArkodeIntegrator::state() { return N_VGetArrayPointer(impl_->y); }
int ArkodeIntegrator::size() const { return impl_->sys.size; }

void ArkodeIntegrator::initialise(double t0) {
  Impl& m = *impl_;
  if (m.erk) {
    m.mem = ERKStepCreate(sundials_callbacks::rhs, t0, m.y, m.ctx);
    if (!m.mem) throw std::runtime_error("ERKStepCreate failed");
    check(ERKStepSetUserData(m.mem, &m.sys), "ERKStepSetUserData");
    check(ERKStepSetErrHandlerFn(m.mem, sundials_callbacks::error, &m.message),
          "ERKStepSetErrHandlerFn");
    check(ERKStepSetTableNum(m.mem, ARKODE_DORMAND_PRINCE_7_4_5), "ERKStepSetTableNum");
    if (m.opt.atol_vector.empty()) {
      check(ERKStepSStolerances(m.mem, m.opt.rtol, m.opt.atol), "ERKStepSStolerances");
    } else {
      m.atol = sundials_callbacks::absolute_tolerances(m.opt.atol_vector, m.ctx);
      check(ERKStepSVtolerances(m.mem, m.opt.rtol, m.atol), "ERKStepSVtolerances");
    }
    if (m.opt.max_step > 0) check(ERKStepSetMaxStep(m.mem, m.opt.max_step), "ERKStepSetMaxStep");
    if (m.opt.hermite_degree >= 0)
      check(ERKStepSetInterpolantDegree(m.mem, m.opt.hermite_degree),
            "ERKStepSetInterpolantDegree");
    if (m.sys.roots > 0) {
      check(ERKStepRootInit(m.mem, m.sys.roots, sundials_callbacks::roots), "ERKStepRootInit");
      check(ERKStepSetNoInactiveRootWarn(m.mem), "ERKStepSetNoInactiveRootWarn");
    }
  } else {
    m.mem = ARKStepCreate(nullptr, sundials_callbacks::rhs, t0, m.y, m.ctx);
    if (!m.mem) throw std::runtime_error("ARKStepCreate failed");
    check(ARKStepSetUserData(m.mem, &m.sys), "ARKStepSetUserData");
    check(ARKStepSetErrHandlerFn(m.mem, sundials_callbacks::error, &m.message),
          "ARKStepSetErrHandlerFn");
    check(ARKStepSetImplicit(m.mem), "ARKStepSetImplicit");
    if (m.opt.atol_vector.empty()) {
      check(ARKStepSStolerances(m.mem, m.opt.rtol, m.opt.atol), "ARKStepSStolerances");
    } else {
      m.atol = sundials_callbacks::absolute_tolerances(m.opt.atol_vector, m.ctx);
      check(ARKStepSVtolerances(m.mem, m.opt.rtol, m.atol), "ARKStepSVtolerances");
    }
    m.jac = SUNDenseMatrix(m.sys.size, m.sys.size, m.ctx);
    if (!m.jac) throw std::runtime_error("dense matrix allocation failed");
    if (m.opt.fast_kernels) sundials_fast::use_fast_matrix_ops(m.jac);
    m.ls = SUNLinSol_Dense(m.y, m.jac, m.ctx);
    if (m.ls && m.opt.fast_kernels) sundials_fast::use_fast_dense_solver(m.ls);
    if (!m.ls) throw std::runtime_error("dense linear solver allocation failed");
    check(ARKStepSetLinearSolver(m.mem, m.ls, m.jac), "ARKStepSetLinearSolver");
    if (m.opt.jacobian == JacobianKind::exact)
      check(ARKStepSetJacFn(m.mem, sundials_callbacks::jacobian), "ARKStepSetJacFn");
    if (m.opt.max_step > 0) check(ARKStepSetMaxStep(m.mem, m.opt.max_step), "ARKStepSetMaxStep");
    if (m.opt.hermite_degree >= 0)
      check(ARKStepSetInterpolantDegree(m.mem, m.opt.hermite_degree),
            "ARKStepSetInterpolantDegree");
    if (m.sys.roots > 0) {
      check(ARKStepRootInit(m.mem, m.sys.roots, sundials_callbacks::roots), "ARKStepRootInit");
      check(ARKStepSetNoInactiveRootWarn(m.mem), "ARKStepSetNoInactiveRootWarn");
    }
  }
  m.dense = N_VClone(m.y);
  if (!m.dense) throw std::runtime_error("N_VClone failed");
}

void ArkodeIntegrator::set_root_directions(const int* directions) {
  int dir[64];
  for (int i = 0; i < impl_->sys.roots; ++i) dir[i] = directions[i];
  if (impl_->erk)
    check(ERKStepSetRootDirection(impl_->mem, dir), "ERKStepSetRootDirection");
  else
    check(ARKStepSetRootDirection(impl_->mem, dir), "ARKStepSetRootDirection");
}

void ArkodeIntegrator::set_stop_time(double t) {
  if (impl_->erk)
    check(ERKStepSetStopTime(impl_->mem, t), "ERKStepSetStopTime");
  else
    check(ARKStepSetStopTime(impl_->mem, t), "ARKStepSetStopTime");
}

void ArkodeIntegrator::set_initial_step(double h) {
  if (impl_->erk)
    check(ERKStepSetInitStep(impl_->mem, h), "ERKStepSetInitStep");
  else
    check(ARKStepSetInitStep(impl_->mem, h), "ARKStepSetInitStep");
}

StepResult ArkodeIntegrator::step(double tout, double t_now) {
  StepResult r;
  double tret = t_now;
  const int flag = impl_->erk ? ERKStepEvolve(impl_->mem, tout, impl_->y, &tret, ARK_ONE_STEP)
                              : ARKStepEvolve(impl_->mem, tout, impl_->y, &tret, ARK_ONE_STEP);
  r.t = tret;
  if (flag < 0) {
    r.outcome = StepOutcome::failure;
    r.flag_name = ark_flag_name(flag);
  } else if (flag == ARK_ROOT_RETURN) {
    r.outcome = StepOutcome::root;
  } else if (flag == ARK_TSTOP_RETURN) {
    r.outcome = StepOutcome::stop_time;
  }
  return r;
}

void ArkodeIntegrator::root_info(int* out) const {
  if (impl_->erk)
    check(ERKStepGetRootInfo(impl_->mem, out), "ERKStepGetRootInfo");
  else
    check(ARKStepGetRootInfo(impl_->mem, out), "ARKStepGetRootInfo");
}

const double* ArkodeIntegrator::interpolate(double t) {
  if (impl_->erk)
    check(ERKStepGetDky(impl_->mem, t, 0, impl_->dense), "ERKStepGetDky");
  else
    check(ARKStepGetDky(impl_->mem, t, 0, impl_->dense), "ARKStepGetDky");
  return N_VGetArrayPointer(impl_->dense);
}

// ERKStepReset / ARKStepReset keep every counter (they count over the whole run), every option
// and the root functions; the next step size is the caller's (set_initial_step) or ARKODE's
// own estimate.
void ArkodeIntegrator::restart(double t) {
  if (impl_->erk)
    check(ERKStepReset(impl_->mem, t, impl_->y), "ERKStepReset");
  else
    check(ARKStepReset(impl_->mem, t, impl_->y), "ARKStepReset");
}

long ArkodeIntegrator::total_steps() const {
  long v = 0;
  if (impl_->erk)
    check(ERKStepGetNumSteps(impl_->mem, &v), "ERKStepGetNumSteps");
  else
    check(ARKStepGetNumSteps(impl_->mem, &v), "ARKStepGetNumSteps");
  return v;
}

double ArkodeIntegrator::last_step() const {
  double h = 0;
  if (impl_->erk)
    check(ERKStepGetLastStep(impl_->mem, &h), "ERKStepGetLastStep");
  else
    check(ARKStepGetLastStep(impl_->mem, &h), "ARKStepGetLastStep");
  return h;
}

void ArkodeIntegrator::statistics(SolverStatistics& st) const {
  void* mem = impl_->mem;
  long v = 0;
  st.steps = total_steps();
  double h = 0;
  if (impl_->erk) {
    check(ERKStepGetNumRhsEvals(mem, &v), "ERKStepGetNumRhsEvals"), st.rhs_evals = v;
    check(ERKStepGetNumErrTestFails(mem, &v), "ERKStepGetNumErrTestFails"), st.err_test_fails = v;
    v = 0;
    if (impl_->sys.roots > 0) check(ERKStepGetNumGEvals(mem, &v), "ERKStepGetNumGEvals");
    st.root_evals = v;
    check(ERKStepGetLastStep(mem, &h), "ERKStepGetLastStep");
    st.jac_evals = st.lin_setups = st.nonlin_iters = st.nonlin_conv_fails = 0;
  } else {
    long fe = 0, fi = 0;
    check(ARKStepGetNumRhsEvals(mem, &fe, &fi), "ARKStepGetNumRhsEvals");
    check(ARKStepGetNumLinRhsEvals(mem, &v), "ARKStepGetNumLinRhsEvals");
    st.rhs_evals = fe + fi + v;
    check(ARKStepGetNumJacEvals(mem, &v), "ARKStepGetNumJacEvals"), st.jac_evals = v;
    check(ARKStepGetNumLinSolvSetups(mem, &v), "ARKStepGetNumLinSolvSetups"), st.lin_setups = v;
    check(ARKStepGetNumNonlinSolvIters(mem, &v), "ARKStepGetNumNonlinSolvIters"),
        st.nonlin_iters = v;
    check(ARKStepGetNumNonlinSolvConvFails(mem, &v), "ARKStepGetNumNonlinSolvConvFails"),
        st.nonlin_conv_fails = v;
    check(ARKStepGetNumErrTestFails(mem, &v), "ARKStepGetNumErrTestFails"), st.err_test_fails = v;
    v = 0;
    if (impl_->sys.roots > 0) check(ARKStepGetNumGEvals(mem, &v), "ARKStepGetNumGEvals");
    st.root_evals = v;
    check(ARKStepGetLastStep(mem, &h), "ARKStepGetLastStep");
  }
  if (h > 0) st.last_step = h;
}

const std::string& ArkodeIntegrator::last_message() const { return impl_->message; }

}  // namespace wiresim
