// The box LCP of the switching modes (MODEL.md §7).
#include "wiresim/switching.hpp"

#include <Eigen/LU>
#include <cmath>

namespace wiresim {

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

}  // namespace wiresim
