// Monte Carlo sampling core: the Philox engine against its known answers, AS 241 against
// reference quantiles, each distribution's sample moments against theory, reproducibility and
// order/thread independence of keyed draws, Latin-hypercube strata, and the Wilson and
// Clopper–Pearson intervals against tabulated values and their defining equations.
#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>
#include <vector>

#include "wiresim/sampling.hpp"

namespace wiresim::sampling {
namespace {

TEST(Sampling, Philox4x32_10MatchesTheRandom123KnownAnswers) {
  // Random123 tests/kat_vectors, the three "philox4x32 10" lines (counter, key -> output).
  EXPECT_EQ(philox4x32_10({0, 0, 0, 0}, {0, 0}),
            (PhiloxCounter{0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8}));
  EXPECT_EQ(
      philox4x32_10({0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff}, {0xffffffff, 0xffffffff}),
      (PhiloxCounter{0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd}));
  EXPECT_EQ(
      philox4x32_10({0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344}, {0xa4093822, 0x299f31d0}),
      (PhiloxCounter{0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1}));
}

TEST(Sampling, UniformIsStrictlyInsideTheUnitInterval) {
  EXPECT_EQ(uniform_open01({0, 0, 0, 0}), 0x1p-53);
  EXPECT_EQ(uniform_open01({0xffffffff, 0xffffffff, 0, 0}), 1.0 - 0x1p-53);
}

TEST(Sampling, NormalQuantileMatchesReferenceValuesAndInvertsTheCdf) {
  // Reference quantiles (scipy.stats.norm.ppf, double precision).
  EXPECT_NEAR(normal_quantile(0.975), 1.959963984540054, 1e-15);
  EXPECT_NEAR(normal_quantile(0.7), 0.5244005127080407, 1e-15);
  EXPECT_NEAR(normal_quantile(1e-10), -6.361340902404056, 6.4e-15);
  EXPECT_NEAR(normal_quantile(1e-300), -37.0470962993612, 4e-13);
  EXPECT_EQ(normal_quantile(0.5), 0.0);
  // Φ(Φ⁻¹(p)) = p in all three regions of AS 241. AS 241 is quoted at about 1e-16 relative
  // in x; in the tail Φ amplifies a relative error ε of x into a relative error of about x² ε
  // in p (d ln Φ / dx ≈ |x|), so the bound is p (1e-13 + 4e-16 x²), 1e-13 for erfc and rounding.
  for (double p : {1e-200, 1e-30, 1e-12, 1e-6, 0.01, 0.07, 0.2, 0.5, 0.6, 0.9, 0.99}) {
    const double x = normal_quantile(p);
    EXPECT_NEAR(normal_cdf(x), p, p * (1e-13 + 4e-16 * x * x)) << "p " << p;
  }
  for (double p : {0.01, 0.07, 0.2, 0.6, 0.9, 0.99})
    EXPECT_NEAR(normal_quantile(p), -normal_quantile(1.0 - p), 1e-14) << "p " << p;
  EXPECT_THROW(normal_quantile(0.0), std::domain_error);
  EXPECT_THROW(normal_quantile(1.0), std::domain_error);
}

// Sample mean and variance of n draws of `d`, against theory. Tolerances: 5 standard errors,
// SE(mean) = σ/√n and SE(variance) = σ² √((κ − 1)/n), κ the distribution's kurtosis (an upper
// bound where stated). The draws are deterministic (a fixed seed), so the test either always
// passes or always fails; 5 SE is the margin a correct sampler meets with probability 1 − 6e-7.
void expect_moments(const Distribution& d, double kurtosis, int n = 200000) {
  const Sampler s(20261213, static_cast<std::uint32_t>(n), false, {{"body.mass", d}});
  double sum = 0, sum2 = 0;
  for (int j = 0; j < n; ++j) {
    const double x = s.draw(j, 0);
    sum += x;
    sum2 += x * x;
  }
  const double m = sum / n, v = (sum2 - n * m * m) / (n - 1);
  const double mu = mean(d), var = variance(d);
  EXPECT_NEAR(m, mu, 5.0 * std::sqrt(var / n)) << name_of(d.kind);
  EXPECT_NEAR(v, var, 5.0 * var * std::sqrt((kurtosis - 1.0) / n)) << name_of(d.kind);
}

TEST(Sampling, UniformSampleMomentsMatchTheory) {
  Distribution d{DistributionKind::uniform};
  d.low = 60.0;
  d.high = 90.0;
  expect_moments(d, 1.8);  // κ = 9/5
}

TEST(Sampling, NormalSampleMomentsMatchTheory) {
  Distribution d{DistributionKind::normal};
  d.mean = 75.0;
  d.sd = 8.0;
  expect_moments(d, 3.0);
}

TEST(Sampling, LognormalSampleMomentsMatchTheory) {
  Distribution d{DistributionKind::lognormal};
  d.mean = std::log(75.0);
  d.sd = 0.2;
  // κ = e^{4σ²} + 2e^{3σ²} + 3e^{2σ²} − 3
  const double s2 = d.sd * d.sd;
  expect_moments(d, std::exp(4 * s2) + 2 * std::exp(3 * s2) + 3 * std::exp(2 * s2) - 3);
  EXPECT_NEAR(mean(d), 75.0 * std::exp(0.02), 1e-12);
}

TEST(Sampling, TruncatedNormalSampleMomentsMatchTheory) {
  // Truncation lowers the kurtosis below the normal's 3 (used as the bound).
  Distribution d{DistributionKind::truncated_normal};
  d.mean = 1.8;
  d.sd = 0.4;
  d.low = 1.2;
  d.high = 2.2;  // asymmetric, both sides
  expect_moments(d, 3.0);
  d.low = 2.6;  // an interval in the upper tail: [μ + 2σ, μ + 10σ]
  d.high = 5.8;
  expect_moments(d, 3.0);
  d.low = 0.0;  // one-sided
  d.high = INFINITY;
  expect_moments(d, 3.0);
  // Every draw of the upper-tail interval lies in it.
  d.low = 2.6;
  d.high = 5.8;
  for (double u : {1e-16, 0.3, 1.0 - 1e-16}) {
    const double x = quantile(d, u);
    EXPECT_GE(x, d.low);
    EXPECT_LE(x, d.high);
  }
}

TEST(Sampling, BadDistributionParametersAreNamed) {
  Distribution d{DistributionKind::normal};
  d.sd = 0.0;
  EXPECT_EQ(check(d), "sd must be positive");
  d = Distribution{DistributionKind::uniform};
  d.low = 2.0;
  d.high = 1.0;
  EXPECT_EQ(check(d), "low must be less than high");
  d = Distribution{DistributionKind::truncated_normal};
  d.low = 50.0;  // 50 σ above the mean: no mass in double precision
  d.high = 60.0;
  EXPECT_NE(check(d).find("holds no probability"), std::string::npos);
  EXPECT_THROW(Sampler(1, 10, false, {{"body.mass", d}}), std::invalid_argument);
}

TEST(Sampling, DistributionNamesRoundTrip) {
  for (auto k : {DistributionKind::uniform, DistributionKind::normal, DistributionKind::lognormal,
                 DistributionKind::truncated_normal}) {
    DistributionKind back{};
    ASSERT_TRUE(distribution_from_name(name_of(k), back));
    EXPECT_EQ(back, k);
  }
  DistributionKind k{};
  EXPECT_FALSE(distribution_from_name("gaussian", k));
}

std::vector<double> draws(std::uint64_t seed, bool lhs, int n = 500) {
  Distribution d{DistributionKind::normal};
  const Sampler s(seed, static_cast<std::uint32_t>(n), lhs,
                  {{"body.mass", d}, {"gait.cadence", d}});
  std::vector<double> out;
  for (int j = 0; j < n; ++j)
    for (std::size_t k = 0; k < 2; ++k) out.push_back(s.draw(j, k));
  return out;
}

TEST(Sampling, TheSameSeedReproducesTheDrawsAndAnotherSeedChangesThem) {
  for (bool lhs : {false, true}) {
    const auto a = draws(7, lhs), b = draws(7, lhs), c = draws(8, lhs);
    EXPECT_EQ(a, b);  // bit for bit
    int same = 0;
    for (std::size_t i = 0; i < a.size(); ++i) same += a[i] == c[i];
    EXPECT_EQ(same, 0) << "lhs " << lhs;
  }
  // Distinct keys of one sample are distinct streams.
  EXPECT_NE(uniform_draw(7, 0, "body.mass"), uniform_draw(7, 0, "gait.cadence"));
}

TEST(Sampling, DrawsDoNotDependOnTheOrderSamplesAreRequestedIn) {
  Distribution d{DistributionKind::lognormal};
  d.sd = 0.3;
  for (bool lhs : {false, true}) {
    const int n = 1000;
    const Sampler s(99, n, lhs, {{"body.mass", d}});
    std::vector<double> forward(n), shuffled(n);
    for (int j = 0; j < n; ++j) forward[j] = s.draw(j, 0);
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::reverse(order.begin(), order.end());
    std::rotate(order.begin(), order.begin() + 377, order.end());
    for (int j : order) shuffled[j] = s.draw(j, 0);
    EXPECT_EQ(forward, shuffled);
    // A sampler built again (another process, another rank) gives the same draw alone.
    EXPECT_EQ(Sampler(99, n, lhs, {{"body.mass", d}}).draw(613, 0), forward[613]);
  }
}

TEST(Sampling, DrawsAreTheSameAtOneAndTwoThreads) {
  Distribution d{DistributionKind::truncated_normal};
  d.mean = 80;
  d.sd = 15;
  d.low = 40;
  d.high = 120;
  const int n = 4000;
  const Sampler s(5, n, true, {{"body.mass", d}, {"gait.level", d}});
  auto all = [&](int threads) {
    std::vector<double> out(2 * n);
#pragma omp parallel for schedule(dynamic, 7) num_threads(threads)
    for (int j = 0; j < n; ++j) {
      out[2 * j] = s.draw(j, 0);
      out[2 * j + 1] = s.draw(j, 1);
    }
    return out;
  };
  EXPECT_EQ(all(1), all(2));
}

TEST(Sampling, LatinHypercubePutsExactlyOneDrawInEachStratum) {
  Distribution d{DistributionKind::uniform};
  for (std::uint32_t n : {1u, 2u, 7u, 1000u}) {
    const Sampler s(3, n, true, {{"body.mass", d}, {"gait.cadence", d}});
    for (std::size_t k = 0; k < 2; ++k) {
      std::vector<int> hits(n, 0);
      for (std::uint32_t j = 0; j < n; ++j) {
        const double u = s.uniform(j, k);
        const std::uint32_t st = s.stratum(j, k);
        EXPECT_GE(u, st / static_cast<double>(n));
        EXPECT_LE(u, (st + 1.0) / n);
        EXPECT_GT(u, 0.0);
        EXPECT_LT(u, 1.0);
        ++hits.at(st);
      }
      EXPECT_EQ(std::count(hits.begin(), hits.end(), 1), static_cast<long>(n)) << "n " << n;
    }
  }
  // The two keys' permutations differ (independent strata), and the seed changes them.
  EXPECT_NE(stratum_permutation(3, "body.mass", 1000),
            stratum_permutation(3, "gait.cadence", 1000));
  EXPECT_NE(stratum_permutation(3, "body.mass", 1000), stratum_permutation(4, "body.mass", 1000));
}

TEST(Sampling, LatinHypercubeMeanHasFarLessVarianceThanPlainSampling) {
  // The LHS estimate of E[X] for a monotone F⁻¹ converges like o(1/√n): over 40 seeds the
  // spread of the n = 200 mean is far below the plain Monte Carlo standard error σ/√n.
  Distribution d{DistributionKind::normal};
  const int n = 200, seeds = 40;
  double sq = 0;
  for (int seed = 0; seed < seeds; ++seed) {
    const Sampler s(seed, n, true, {{"body.mass", d}});
    double m = 0;
    for (int j = 0; j < n; ++j) m += s.draw(j, 0);
    m /= n;
    sq += m * m;
  }
  EXPECT_LT(std::sqrt(sq / seeds), 0.1 / std::sqrt(static_cast<double>(n)));
}

TEST(Sampling, RegularizedIncompleteBetaMatchesReferenceValues) {
  // scipy.stats.beta.cdf
  EXPECT_NEAR(regularized_incomplete_beta(2.5, 4.0, 0.3), 0.3521975859067672, 1e-14);
  EXPECT_NEAR(regularized_incomplete_beta(50, 3, 0.9), 0.09663328513725222, 1e-14);
  // I_x(1, 1) = x; I_x(a, 1) = x^a; symmetry I_x(a, b) = 1 − I_{1−x}(b, a).
  EXPECT_NEAR(regularized_incomplete_beta(1, 1, 0.37), 0.37, 1e-15);
  EXPECT_NEAR(regularized_incomplete_beta(3, 1, 0.5), 0.125, 1e-15);
  EXPECT_NEAR(regularized_incomplete_beta(7, 2, 0.8) + regularized_incomplete_beta(2, 7, 0.2), 1.0,
              1e-14);
}

// P(X >= k) and P(X <= k) for X ~ Bin(n, p), by direct summation (independent of the beta).
double binomial_upper(int k, int n, double p) {
  double s = 0;
  for (int i = k; i <= n; ++i)
    s += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) +
                  i * std::log(p) + (n - i) * std::log1p(-p));
  return s;
}
double binomial_lower(int k, int n, double p) { return 1.0 - binomial_upper(k + 1, n, p); }

TEST(Sampling, ClopperPearsonMatchesTablesAndItsDefiningTailEquations) {
  // 0 of 20: [0, 1 − 0.025^{1/20}] = [0, 0.1684] (tabulated, e.g. Clopper & Pearson's charts).
  auto r = clopper_pearson_interval(0, 20);
  EXPECT_EQ(r.lower, 0.0);
  EXPECT_NEAR(r.upper, 1.0 - std::pow(0.025, 1.0 / 20), 1e-14);
  EXPECT_NEAR(r.upper, 0.168433470983085, 1e-13);
  r = clopper_pearson_interval(5, 20);  // tabulated [0.0866, 0.4910]
  EXPECT_NEAR(r.lower, 0.0865714691014346, 1e-13);
  EXPECT_NEAR(r.upper, 0.491045871707957, 1e-13);
  r = clopper_pearson_interval(20, 20);
  EXPECT_NEAR(r.lower, std::pow(0.025, 1.0 / 20), 1e-14);
  EXPECT_EQ(r.upper, 1.0);
  r = clopper_pearson_interval(37, 1000);
  EXPECT_NEAR(r.lower, 0.0261827088437373, 1e-12);
  EXPECT_NEAR(r.upper, 0.0506411230599249, 1e-12);
  r = clopper_pearson_interval(3, 50, 0.99);
  EXPECT_NEAR(r.lower, 0.00687248533295164, 1e-13);
  EXPECT_NEAR(r.upper, 0.202706269468643, 1e-13);
  // The defining equations: P(X >= k | p_L) = α/2, P(X <= k | p_U) = α/2.
  for (int k : {1, 4, 11, 19}) {
    r = clopper_pearson_interval(k, 20);
    EXPECT_NEAR(binomial_upper(k, 20, r.lower), 0.025, 1e-12) << k;
    EXPECT_NEAR(binomial_lower(k, 20, r.upper), 0.025, 1e-12) << k;
  }
}

TEST(Sampling, WilsonMatchesItsClosedFormAndIsNeverDegenerate) {
  const double z = 1.959963984540054;
  auto r = wilson_interval(0, 20);  // [0, z²/(n + z²)]: nonzero when nothing failed
  EXPECT_EQ(r.lower, 0.0);
  EXPECT_NEAR(r.upper, z * z / (20 + z * z), 1e-15);
  EXPECT_NEAR(r.upper, 0.161125158052819, 1e-13);
  r = wilson_interval(5, 20);  // tabulated [0.1119, 0.4687]
  EXPECT_NEAR(r.lower, 0.111861701407666, 1e-13);
  EXPECT_NEAR(r.upper, 0.468700877618744, 1e-13);
  r = wilson_interval(37, 1000);
  EXPECT_NEAR(r.lower, 0.0269611808755547, 1e-13);
  EXPECT_NEAR(r.upper, 0.0505823974820693, 1e-13);
  r = wilson_interval(20, 20);
  EXPECT_NEAR(r.lower, 0.838874841947181, 1e-13);
  EXPECT_EQ(r.upper, 1.0);
  EXPECT_THROW(wilson_interval(3, 2), std::invalid_argument);
  EXPECT_THROW(clopper_pearson_interval(0, 0), std::invalid_argument);
}

TEST(Sampling, EmpiricalQuantileInterpolatesOrderStatistics) {
  const std::vector<double> x{1, 2, 3, 4, 10};
  EXPECT_EQ(empirical_quantile(x, 0.0), 1.0);
  EXPECT_EQ(empirical_quantile(x, 0.5), 3.0);
  EXPECT_EQ(empirical_quantile(x, 1.0), 10.0);
  EXPECT_DOUBLE_EQ(empirical_quantile(x, 0.9), 4.0 + 0.6 * 6.0);  // h = 3.6
  EXPECT_TRUE(std::isnan(empirical_quantile({}, 0.5)));
}

}  // namespace
}  // namespace wiresim::sampling
