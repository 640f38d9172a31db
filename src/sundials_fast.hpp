// Optimised operation tables for SUNDIALS' serial N_Vector and dense SUNMatrix, with the bits of
// SUNDIALS' own (docs/performance.md, "Third pass (branch perf-rig)").
//
// Debian's SUNDIALS 6.4.1 packages are compiled without optimisation (-O0: every operation
// reloads its operands from the stack), so CVODE's vector operations cost about 20
// instructions per entry and SUNMatCopy / SUNMatScaleAddI about 25 per matrix entry. (Since the
// eleventh session the build links SUNDIALS compiled with optimisation from Debian's source when
// it has it, cmake/sundials_optimised.cmake; these tables then cost about what the library's own
// do, and stay for the builds on Debian's libraries.) SUNDIALS'
// own extension point for this is a vector's or a matrix's operation table: the entries below
// replace the elementwise operations and reductions of the serial vector (and supply its fused
// and vector-array operations, which the library would otherwise perform in its -O0 generic
// layer as a sequence of scales and linear sums) and the copy, zero and
// scale-add-identity of the dense matrix (SUNDIALS copies the table into every clone, so CVODE's
// internal vectors and its saved Jacobian inherit them). Each one performs exactly the
// arithmetic the serial N_Vector's and the dense SUNMatrix's documentation define, in the
// library's operation order (sequential sums), compiled with -O3 and -ffp-contract=off: the
// same bits (FastKernels.*). No factorisation is written here: the Newton systems are factored
// by SUNDIALS' SUNLinSol_Dense (its own GETRF / GETRS, compiled from SUNDIALS' source with
// optimisation when the build has it: use_fast_dense_solver), by Eigen's PartialPivLU, or, for
// solver.linear_solver = "schur", by the block elimination here (schur_linear_solver) around
// SUNDIALS' own GETRF / GETRS on the Schur complement.
#pragma once

#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_linearsolver.h>
#include <sunmatrix/sunmatrix_dense.h>

#ifdef WIRESIM_SUNDIALS_DENSE_OPT
extern "C" {
// SUNDIALS' SUNDlsMat_denseGETRF / SUNDlsMat_denseGETRS, compiled by src/sundials_dense_opt.c.
sunindextype wiresim_sundials_denseGETRF(realtype** a, sunindextype m, sunindextype n,
                                         sunindextype* p);
void wiresim_sundials_denseGETRS(realtype** a, sunindextype n, sunindextype* p, realtype* b);
}
#endif

namespace wiresim::sundials_fast {

/// Replaces the serial vector's arithmetic operations by the optimised ones (in its own table;
/// clones made afterwards inherit them), and adds the fused and vector-array operations with the
/// bits of SUNDIALS' generic fallback, the path a serial vector without them takes (not the
/// serial vector's own fused kernels, which round some cases differently; sundials_fast.cpp).
void use_fast_vector_ops(N_Vector v);

/// Replaces the dense matrix's copy, zero and scale-add-identity (and its clone, so that the
/// clones CVODE makes carry the same table).
void use_fast_matrix_ops(SUNMatrix a);

/// Makes a SUNLinSol_Dense factor and solve with SUNDIALS' own GETRF / GETRS compiled with
/// optimisation (src/sundials_dense_opt.c, from Debian's source package: the same bits), when
/// the build links Debian's libraries and has that source (WIRESIM_SUNDIALS_DENSE_OPT); returns
/// whether it did (false with the optimised SUNDIALS, whose own routines are the optimised ones).
bool use_fast_dense_solver(SUNLinearSolver ls);

/// SUNDIALS' SUNDlsMat_denseGETRF / SUNDlsMat_denseGETRS on column pointers `a` (m x n,
/// column-major): the optimised copy when the build has it and `fast`, the library's own
/// otherwise (the same bits).
sunindextype dense_getrf(realtype** a, sunindextype m, sunindextype n, sunindextype* p, bool fast);
void dense_getrs(realtype** a, sunindextype n, sunindextype* p, realtype* b, bool fast);

/// The Schur-complement direct solver of CVODE's dense Newton matrices (LinearSolverKind::schur):
/// the last `block` states eliminated first when their block of M is exactly the identity,
/// dense_getrf / dense_getrs on the Schur complement of the other n - block; the whole of M
/// otherwise (sundials_fast.cpp).
SUNLinearSolver schur_linear_solver(int n, int block, bool fast, SUNContext ctx);

/// Eigen's partial-pivoting LU as the direct solver of CVODE's dense Newton matrices
/// (LinearSolverKind::eigen; sundials_fast.cpp).
SUNLinearSolver eigen_linear_solver(int n, SUNContext ctx);

}  // namespace wiresim::sundials_fast
