// Monte Carlo sampling: a counter-based random engine, inverse-CDF transforms, Latin hypercube
// strata and binomial confidence intervals (docs/monte-carlo.md).
//
// Every draw is a pure function of (study seed, sample index, dotted key): no generator state is
// carried from one draw to the next, so a draw does not depend on the order in which samples are
// requested, on threads or on MPI ranks, and a single run can be reproduced alone.
//
// The engine is Philox4x32-10 (J. K. Salmon, M. A. Moraes, R. O. Dror, D. E. Shaw, "Parallel
// random numbers: as easy as 1, 2, 3", SC'11, 2011), checked against the Random123 known-answer
// vectors. The transforms are our own (not <random>'s distributions, whose algorithms differ
// between standard libraries): the normal quantile is Wichura's AS 241 (PPND16, Applied
// Statistics 37(3), 1988, relative accuracy about 1e-16).
//
// No Eigen, no TOML, no HDF5: this header depends on the standard library only.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace wiresim::sampling {

// ---------------------------------------------------------------------------------------------
// The engine
// ---------------------------------------------------------------------------------------------

using PhiloxCounter = std::array<std::uint32_t, 4>;
using PhiloxKey = std::array<std::uint32_t, 2>;

/// Philox4x32 with 10 rounds (Salmon et al. 2011, Random123's philox4x32_R(10, ctr, key)).
PhiloxCounter philox4x32_10(PhiloxCounter counter, PhiloxKey key);

/// FNV-1a, 64-bit, of a string (the dotted key's name enters the stream key through it).
std::uint64_t fnv1a64(std::string_view text);

/// SplitMix64's output function (Steele, Lea, Flood, "Fast splittable pseudorandom number
/// generators", OOPSLA 2014): a bijective 64-bit mixer.
std::uint64_t splitmix64(std::uint64_t x);

/// The Philox key of the stream of one (study seed, dotted key):
/// splitmix64(splitmix64(seed) XOR fnv1a64(key)), low word first.
PhiloxKey stream_key(std::uint64_t seed, std::string_view key);

/// What a Philox block is used for, the third counter word: the value of a sample, the
/// Latin-hypercube permutation of a key, or the sampled controller's measurement noise.
/// Distinct purposes never share a block.
enum class Purpose : std::uint32_t { value = 0, permutation = 1, noise = 2 };

/// The raw block for (stream, index, purpose, word): counter = {index lo, index hi, purpose, word}.
PhiloxCounter block(const PhiloxKey& stream, std::uint64_t index, Purpose purpose,
                    std::uint32_t word = 0);

/// A uniform number in the open interval (0, 1) from 52 bits of a block: (x + 0.5) 2^-52,
/// x in [0, 2^52). Exact in double; never 0 or 1, so every quantile function is finite.
double uniform_open01(const PhiloxCounter& bits);

/// The uniform draw U(seed, sample, key) in (0, 1) (purpose `value`, word 0).
double uniform_draw(std::uint64_t seed, std::uint64_t sample, std::string_view key);

// ---------------------------------------------------------------------------------------------
// The standard normal distribution
// ---------------------------------------------------------------------------------------------

/// Φ⁻¹(p), 0 < p < 1: Wichura's AS 241 PPND16 (rational approximations in three regions,
/// relative accuracy about 1e-16). Throws std::domain_error outside (0, 1).
double normal_quantile(double p);
/// Φ(x) = erfc(-x / √2) / 2.
double normal_cdf(double x);
/// 1 − Φ(x) = erfc(x / √2) / 2, accurate in the upper tail.
double normal_ccdf(double x);
/// φ(x) = exp(−x²/2) / √(2π).
double normal_pdf(double x);

// ---------------------------------------------------------------------------------------------
// Measurement noise of the sampled controller (docs/model.md, "The sampled controller on the rig")
// ---------------------------------------------------------------------------------------------

/// The Philox key of one run's measurement noise: stream_key(seed, "controller.noise#" + run).
/// No study key contains '#', so the stream is never a Monte Carlo draw's.
PhiloxKey noise_stream(std::uint64_t seed, std::uint64_t run);

/// The standard normal draw of controller sample k, component c (0-5 pose, 6-11 twist):
/// Φ⁻¹(uniform_open01(block(stream, k, Purpose::noise, c))). A pure function of its arguments
/// (no generator state): the same in any thread, in any order. Allocates nothing.
double noise_normal(const PhiloxKey& stream, std::uint64_t k, std::uint32_t component);

// ---------------------------------------------------------------------------------------------
// Distributions over a study key
// ---------------------------------------------------------------------------------------------

enum class DistributionKind { uniform, normal, lognormal, truncated_normal };

/// The one table of distribution names ("uniform", "normal", "lognormal", "truncated_normal").
const char* name_of(DistributionKind kind);
/// The kind of a name; false if the name is not in the table.
bool distribution_from_name(std::string_view name, DistributionKind& kind);

/// A distribution of one study key:
/// - uniform: U(low, high);
/// - normal: N(mean, sd²);
/// - lognormal: exp(N(mu, sigma²)) (mean = mu and sd = sigma of ln X; median e^mu);
/// - truncated_normal: N(mean, sd²) conditioned on low <= X <= high.
struct Distribution {
  DistributionKind kind = DistributionKind::normal;
  double mean = 0.0;  ///< normal, truncated_normal: μ; lognormal: μ of ln X
  double sd = 1.0;    ///< normal, truncated_normal: σ; lognormal: σ of ln X
  double low = 0.0;   ///< uniform, truncated_normal: lower bound
  double high = 1.0;  ///< uniform, truncated_normal: upper bound
};

/// What is wrong with a distribution's parameters ("" if they are valid): non-finite values,
/// sd <= 0, low >= high, a truncation interval that holds no probability in double precision.
std::string check(const Distribution& d);

/// The inverse CDF F⁻¹(u), 0 < u < 1. Truncated normal: μ + σ Φ⁻¹(Φ(α) + u (Φ(β) − Φ(α))),
/// computed on the upper tail (1 − Φ) when the interval lies above the mean, and clamped to
/// [low, high] against rounding.
double quantile(const Distribution& d, double u);

/// The theoretical mean and variance (used by the tests and the docs).
double mean(const Distribution& d);
double variance(const Distribution& d);

// ---------------------------------------------------------------------------------------------
// Latin hypercube
// ---------------------------------------------------------------------------------------------

/// The Latin-hypercube strata of one key over n samples: a permutation π of {0, …, n−1},
/// Fisher–Yates driven by Philox blocks of purpose `permutation` (unbiased bounded integers by
/// Lemire's multiply-and-reject, each retry on the next counter word). It depends on
/// (seed, key, n) only, so every sample, thread and rank computes the same one.
std::vector<std::uint32_t> stratum_permutation(std::uint64_t seed, std::string_view key,
                                               std::uint32_t n);

/// The Latin-hypercube uniform of sample j: (π(j) + U(seed, j, key)) / n, kept inside stratum
/// π(j)'s interval [π(j)/n, (π(j)+1)/n] and inside (0, 1).
double latin_hypercube_uniform(std::uint32_t stratum, std::uint32_t n, double u);

/// One sampled study key.
struct SampledKey {
  std::string key;  ///< dotted study key, e.g. "body.mass"
  Distribution distribution;
};

/// The draws of a Monte Carlo study: n samples of every sampled key, keyed on (seed, sample
/// index, key), optionally on Latin-hypercube strata. draw() is a pure function; the object
/// holds only the parameters and, with LHS, each key's permutation.
class Sampler {
 public:
  Sampler() = default;
  Sampler(std::uint64_t seed, std::uint32_t samples, bool latin_hypercube,
          std::vector<SampledKey> keys);

  std::uint64_t seed() const { return seed_; }
  std::uint32_t samples() const { return samples_; }
  bool latin_hypercube() const { return latin_hypercube_; }
  const std::vector<SampledKey>& keys() const { return keys_; }

  /// The uniform behind draw(sample, k) (before the inverse CDF).
  double uniform(std::uint32_t sample, std::size_t k) const;
  /// The value of key k for sample `sample` (0 <= sample < samples()).
  double draw(std::uint32_t sample, std::size_t k) const;
  /// Latin hypercube: the stratum of key k for a sample; throws if LHS is off.
  std::uint32_t stratum(std::uint32_t sample, std::size_t k) const;

 private:
  std::uint64_t seed_ = 0;
  std::uint32_t samples_ = 0;
  bool latin_hypercube_ = false;
  std::vector<SampledKey> keys_;
  std::vector<std::vector<std::uint32_t>> strata_;  ///< LHS: one permutation per key
};

// ---------------------------------------------------------------------------------------------
// Statistics of a Monte Carlo study
// ---------------------------------------------------------------------------------------------

/// I_x(a, b), the regularised incomplete beta function, a, b > 0, 0 <= x <= 1: the continued
/// fraction of Numerical Recipes §6.4 (modified Lentz), on the side of x where it converges
/// fast (I_x(a, b) = 1 − I_{1−x}(b, a)).
double regularized_incomplete_beta(double a, double b, double x);

/// A confidence interval for a binomial proportion.
struct ProportionInterval {
  double lower = 0.0;
  double upper = 1.0;
};

/// Wilson's score interval (E. B. Wilson, JASA 22, 1927) for k successes in n trials:
/// (p̂ + z²/2n ± z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n), z = Φ⁻¹(1 − (1 − confidence)/2).
/// Nonzero width at k = 0 and k = n (unlike Wald's). n must be > 0.
ProportionInterval wilson_interval(std::int64_t k, std::int64_t n, double confidence = 0.95);

/// The Clopper–Pearson "exact" interval (Biometrika 26, 1934): lower = B⁻¹(α/2; k, n−k+1)
/// (0 if k = 0), upper = B⁻¹(1 − α/2; k+1, n−k) (1 if k = n), α = 1 − confidence, the beta
/// quantiles found by bisection on regularized_incomplete_beta to full double precision.
ProportionInterval clopper_pearson_interval(std::int64_t k, std::int64_t n,
                                            double confidence = 0.95);

/// The p-quantile of sorted values, linear interpolation between order statistics
/// (Hyndman & Fan's type 7, numpy's and R's default): x[(n−1)p]. NaN if empty.
double empirical_quantile(const std::vector<double>& sorted, double p);

}  // namespace wiresim::sampling
