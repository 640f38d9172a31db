// The SUNDIALS callbacks shared by the integrator layer's implementations (CVODES in
// integrator_cvode.cpp, ARKODE in integrator_arkode.cpp): each forwards to the OdeSystem
// (integrator.hpp) passed as user data; and the setup they share (the per-state absolute
// tolerances). Internal to src/ (not a public header).
#pragma once

#include <nvector/nvector_serial.h>
#include <sunmatrix/sunmatrix_dense.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "wiresim/integrator.hpp"

namespace wiresim::sundials_callbacks {

/// Keeps the solver's own words for its last error in the std::string at `data`.
inline void error(int, const char* module, const char* function, char* msg, void* data) {
  *static_cast<std::string*>(data) = std::string(module) + "/" + function + ": " + msg;
}

/// The entries of a serial vector: NV_DATA_S, not N_VGetArrayPointer (the library's generic
/// call and the serial vector's, both compiled at -O0 in Debian's libraries: about 20
/// instructions per call, 211 000 calls in a sampled paper run). Every vector the integrators
/// pass to these callbacks is a serial vector (a clone of the state).
inline double* data(N_Vector v) { return NV_DATA_S(v); }

/// y' = f(t, y). A non-finite derivative is recoverable (the solver retries a smaller step).
inline int rhs(sunrealtype t, N_Vector y, N_Vector ydot, void* user) {
  const auto* sys = static_cast<const OdeSystem*>(user);
  const int r = sys->rhs(t, data(y), data(ydot), sys->user);
  if (r != 0) return r;
  const double* d = data(ydot);
  for (int i = 0; i < sys->size; ++i)
    if (!std::isfinite(d[i])) return 1;
  return 0;
}

/// g(t, y). A non-finite root function is an error.
inline int roots(sunrealtype t, N_Vector y, sunrealtype* g, void* user) {
  const auto* sys = static_cast<const OdeSystem*>(user);
  const int r = sys->root_values(t, data(y), g, sys->user);
  if (r != 0) return r < 0 ? r : -1;
  for (int i = 0; i < sys->roots; ++i)
    if (!std::isfinite(g[i])) return -1;
  return 0;
}

/// df/dy into the dense matrix (column-major, as OdeSystem::jacobian writes it).
inline int jacobian(sunrealtype t, N_Vector y, N_Vector fy, SUNMatrix jac, void* user, N_Vector,
                    N_Vector, N_Vector) {
  const auto* sys = static_cast<const OdeSystem*>(user);
  return sys->jacobian(t, data(y), data(fy), SUNDenseMatrix_Data(jac), sys->user);
}

/// The per-state absolute tolerances (IntegratorOptions::atol_vector, one entry per state) as
/// a new serial N_Vector for CVodeSVtolerances / ERKStepSVtolerances / ARKStepSVtolerances; the
/// caller owns it (N_VDestroy) and keeps it alive as long as the integrator.
inline N_Vector absolute_tolerances(const std::vector<double>& atol, SUNContext ctx) {
  N_Vector v = N_VNew_Serial(static_cast<sunindextype>(atol.size()), ctx);
  if (!v) throw std::runtime_error("N_VNew_Serial failed");
  std::copy(atol.begin(), atol.end(), N_VGetArrayPointer(v));
  return v;
}

}  // namespace wiresim::sundials_callbacks
