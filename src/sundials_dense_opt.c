/* SUNDIALS' own dense LU factorisation and solve, the routines SUNLinSol_Dense calls
 * (SUNDlsMat_denseGETRF, SUNDlsMat_denseGETRS), compiled from SUNDIALS' source
 * (src/sundials/sundials_dense.c of Debian's source package of the installed
 * libsundials-dev, fetched by scripts/fetch-sundials-source.sh) with -O3 and
 * -ffp-contract=off (-O3 vectorises the element-wise column updates with run-time alias checks;
 * no loop there is a reduction, so no operation is reordered): Debian's build of the library has no optimisation (docs/performance.md,
 * "Sixth session"), and the same source compiled this way performs the same IEEE operations
 * in the same order, so the same bits (FastKernels.DenseLuHasTheLibrarysBits, the golden files).
 * Nothing here is written by wiresim but the renaming: the two entry points become
 * wiresim_sundials_denseGETRF / _GETRS (sundials_fast.cpp calls them), and every function of
 * that file gets hidden visibility, so that none interposes on the library's own. */
#define SUNDlsMat_denseGETRF wiresim_sundials_denseGETRF
#define SUNDlsMat_denseGETRS wiresim_sundials_denseGETRS
#define SUNDIALS_EXPORT __attribute__((visibility("hidden")))
#include WIRESIM_SUNDIALS_DENSE_C
