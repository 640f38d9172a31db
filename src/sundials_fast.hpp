// Optimised serial N_Vector and dense SUNMatrix operations with the bits of SUNDIALS' own
// (docs/performance.md, "Third pass (branch perf-rig)").
//
// Debian's SUNDIALS 6.4.1 packages are compiled without optimisation (-O0: every operation
// reloads its operands from the stack), so CVODE's vector operations cost about 20
// instructions per entry and SUNMatCopy / SUNMatScaleAddI about 25 per matrix entry. The
// operations below replace the entries of a vector's or a matrix's own operation table (SUNDIALS
// copies the table into every clone, so CVODE's internal vectors and its saved Jacobian inherit
// them). Each one performs exactly the arithmetic of nvector_serial.c / sunmatrix_dense.c /
// sundials_dense.c (the same special cases, the same operation order, sequential sums), compiled
// with -O3 and -ffp-contract=off: the results are the same bits
// (FastKernels.RunsAreBitForBitThoseOfSundialsOwnOperations).
#pragma once

#include <nvector/nvector_serial.h>
#include <sundials/sundials_context.h>
#include <sundials/sundials_linearsolver.h>
#include <sunmatrix/sunmatrix_dense.h>

namespace wiresim::sundials_fast {

/// Replaces the serial vector's arithmetic operations by the optimised ones (in its own table;
/// clones made afterwards inherit them). The fused operations stay disabled, as in the default.
void use_fast_vector_ops(N_Vector v);

/// Replaces the dense matrix's copy, zero and scale-add-identity (and its clone, so that the
/// clones CVODE makes carry the same table).
void use_fast_matrix_ops(SUNMatrix a);

/// SUNLinSol_Dense's algorithm (denseGETRF / denseGETRS: column-oriented LU with row pivoting)
/// as an optimised SUNLinearSolver over the dense matrix: the same bits as SUNLinSol_Dense.
SUNLinearSolver fast_dense_linear_solver(N_Vector y, SUNMatrix a, SUNContext ctx);

}  // namespace wiresim::sundials_fast
