// The engine's own builds of SUNDIALS' serial kernels (issue 11, docs/performance.md): the
// serial N_Vector operations, the dense SUNMatrix operations CVODE's linear-solver interface
// calls, and the dense LU (denseGETRF / denseGETRS) behind SUNLinSol_Dense, compiled with the
// engine's optimisation. The SUNDIALS libraries of the distribution (Debian 12's 6.4.1) are
// built without optimisation (-O0: every operand goes through the stack), so these kernels
// took about half of a paper run's instructions.
//
// Each kernel performs the same floating-point operations in the same order as the SUNDIALS
// 6.4 serial implementation it replaces (the same special cases of N_VLinearSum and N_VScale,
// the same sequential sums in the norms, the same pivoting and elimination order in the LU), so
// the results are the same bits (tested: SundialsKernels.*). Internal to src/.
#pragma once

#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_linearsolver.h>
#include <sunmatrix/sunmatrix_dense.h>

namespace wiresim::sundials_kernels {

/// Replaces the operations of a serial vector (and so of every clone CVODE or ARKODE makes of
/// it) with the engine's builds: the standard operations and the fused linear combination and
/// scale-add-multi (the arithmetic of SUNDIALS' generic fallback through N_VScale and
/// N_VLinearSum, which the serial vector uses by default).
void use_engine_vector_ops(N_Vector v);

/// Replaces copy, zero, scale-add-identity and clone of a dense matrix with the engine's builds
/// (clones inherit them: CVODE's saved Jacobian is a clone).
void use_engine_matrix_ops(SUNMatrix a);

/// A direct linear solver of dense n x n systems with SUNLinSol_Dense's algorithm and rounding
/// (partial pivoting by the first largest |a_ik|, column-oriented elimination), the engine's
/// build. Null on allocation failure.
SUNLinearSolver engine_dense_lu(sunindextype n, SUNContext ctx);

}  // namespace wiresim::sundials_kernels
