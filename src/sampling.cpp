// Monte Carlo sampling (include/wiresim/sampling.hpp, docs/monte-carlo.md).
#include "wiresim/sampling.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace wiresim::sampling {

// ---------------------------------------------------------------------------------------------
// Philox4x32-10 (Salmon et al., SC'11, section 3; constants as in Random123)
// ---------------------------------------------------------------------------------------------

namespace {

constexpr std::uint32_t kPhiloxM0 = 0xD2511F53u;  // round multipliers
constexpr std::uint32_t kPhiloxM1 = 0xCD9E8D57u;
constexpr std::uint32_t kPhiloxW0 = 0x9E3779B9u;  // Weyl key increments (golden ratio, √3 − 1)
constexpr std::uint32_t kPhiloxW1 = 0xBB67AE85u;

inline PhiloxCounter philox_round(const PhiloxCounter& c, const PhiloxKey& k) {
  const std::uint64_t p0 = static_cast<std::uint64_t>(kPhiloxM0) * c[0];
  const std::uint64_t p1 = static_cast<std::uint64_t>(kPhiloxM1) * c[2];
  const auto hi0 = static_cast<std::uint32_t>(p0 >> 32), lo0 = static_cast<std::uint32_t>(p0);
  const auto hi1 = static_cast<std::uint32_t>(p1 >> 32), lo1 = static_cast<std::uint32_t>(p1);
  return {hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0};
}

}  // namespace

PhiloxCounter philox4x32_10(PhiloxCounter counter, PhiloxKey key) {
  counter = philox_round(counter, key);
  for (int round = 1; round < 10; ++round) {  // the key is bumped before rounds 2..10
    key[0] += kPhiloxW0;
    key[1] += kPhiloxW1;
    counter = philox_round(counter, key);
  }
  return counter;
}

std::uint64_t fnv1a64(std::string_view text) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (const unsigned char ch : text) {
    h ^= ch;
    h *= 0x100000001b3ull;
  }
  return h;
}

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

PhiloxKey stream_key(std::uint64_t seed, std::string_view key) {
  const std::uint64_t k = splitmix64(splitmix64(seed) ^ fnv1a64(key));
  return {static_cast<std::uint32_t>(k), static_cast<std::uint32_t>(k >> 32)};
}

PhiloxCounter block(const PhiloxKey& stream, std::uint64_t index, Purpose purpose,
                    std::uint32_t word) {
  return philox4x32_10({static_cast<std::uint32_t>(index), static_cast<std::uint32_t>(index >> 32),
                        static_cast<std::uint32_t>(purpose), word},
                       stream);
}

double uniform_open01(const PhiloxCounter& bits) {
  const std::uint64_t x = ((static_cast<std::uint64_t>(bits[0]) << 32) | bits[1]) >> 12;
  return (static_cast<double>(x) + 0.5) * 0x1p-52;  // x + 0.5 has 53 significant bits: exact
}

double uniform_draw(std::uint64_t seed, std::uint64_t sample, std::string_view key) {
  return uniform_open01(block(stream_key(seed, key), sample, Purpose::value));
}

PhiloxKey noise_stream(std::uint64_t seed, std::uint64_t run) {
  return stream_key(seed, "controller.noise#" + std::to_string(run));
}

double noise_normal(const PhiloxKey& stream, std::uint64_t k, std::uint32_t component) {
  return normal_quantile(uniform_open01(block(stream, k, Purpose::noise, component)));
}

// ---------------------------------------------------------------------------------------------
// The standard normal: AS 241 (Wichura 1988), PPND16
// ---------------------------------------------------------------------------------------------

namespace {

// Horner evaluation of c[0] + c[1] r + ... + c[7] r^7.
inline double poly7(const double (&c)[8], double r) {
  double s = c[7];
  for (int i = 6; i >= 0; --i) s = s * r + c[i];
  return s;
}

// Coefficients of Wichura's rational approximations (AS 241, PPND16), lowest order first;
// each denominator's constant term is 1.
constexpr double kA[8] = {3.3871328727963666080e0, 1.3314166789178437745e2, 1.9715909503065514427e3,
                          1.3731693765509461125e4, 4.5921953931549871457e4, 6.7265770927008700853e4,
                          3.3430575583588128105e4, 2.5090809287301226727e3};
constexpr double kB[8] = {1.0,
                          4.2313330701600911252e1,
                          6.8718700749205790830e2,
                          5.3941960214247511077e3,
                          2.1213794301586595867e4,
                          3.9307895800092710610e4,
                          2.8729085735721942674e4,
                          5.2264952788528545610e3};
constexpr double kC[8] = {1.42343711074968357734e0,  4.63033784615654529590e0,
                          5.76949722146069140550e0,  3.64784832476320460504e0,
                          1.27045825245236838258e0,  2.41780725177450611770e-1,
                          2.27238449892691845833e-2, 7.74545014278341407640e-4};
constexpr double kD[8] = {1.0,
                          2.05319162663775882187e0,
                          1.67638483018380384940e0,
                          6.89767334985100004550e-1,
                          1.48103976427480074590e-1,
                          1.51986665636164571966e-2,
                          5.47593808499534494600e-4,
                          1.05075007164441684324e-9};
constexpr double kE[8] = {6.65790464350110377720e0,  5.46378491116411436990e0,
                          1.78482653991729133580e0,  2.96560571828504891230e-1,
                          2.65321895265761230930e-2, 1.24266094738807843860e-3,
                          2.71155556874348757815e-5, 2.01033439929228813265e-7};
constexpr double kF[8] = {1.0,
                          5.99832206555887937690e-1,
                          1.36929880922735805310e-1,
                          1.48753612908506148525e-2,
                          7.86869131145613259100e-4,
                          1.84631831751005468180e-5,
                          1.42151175831644588870e-7,
                          2.04426310338993978564e-15};

}  // namespace

double normal_quantile(double p) {
  if (!(p > 0.0 && p < 1.0))
    throw std::domain_error("normal_quantile: p = " + std::to_string(p) + " is not in (0, 1)");
  const double q = p - 0.5;
  if (std::fabs(q) <= 0.425) {  // central region: |p − 1/2| <= 0.425
    const double r = 0.180625 - q * q;
    return q * poly7(kA, r) / poly7(kB, r);
  }
  double r = q < 0.0 ? p : 1.0 - p;  // the smaller tail
  r = std::sqrt(-std::log(r));
  double x;
  if (r <= 5.0) {  // intermediate tail (p >= about 1e-11)
    r -= 1.6;
    x = poly7(kC, r) / poly7(kD, r);
  } else {  // far tail
    r -= 5.0;
    x = poly7(kE, r) / poly7(kF, r);
  }
  return q < 0.0 ? -x : x;
}

double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }
double normal_ccdf(double x) { return 0.5 * std::erfc(x / std::sqrt(2.0)); }
double normal_pdf(double x) {
  if (std::isinf(x)) return 0.0;
  return std::exp(-0.5 * x * x) / std::sqrt(2.0 * M_PI);
}

// ---------------------------------------------------------------------------------------------
// Distributions
// ---------------------------------------------------------------------------------------------

namespace {

struct DistributionName {
  DistributionKind kind;
  const char* name;
};
constexpr DistributionName kDistributionNames[] = {
    {DistributionKind::uniform, "uniform"},
    {DistributionKind::normal, "normal"},
    {DistributionKind::lognormal, "lognormal"},
    {DistributionKind::truncated_normal, "truncated_normal"},
};

// The standardised truncation interval [α, β] of a truncated normal and its probability mass
// Z = Φ(β) − Φ(α), computed on the upper tail when α >= 0 (where 1 − Φ keeps its digits).
struct Truncation {
  double alpha, beta, mass;
  bool upper_tail;
};
Truncation truncation(const Distribution& d) {
  Truncation t;
  t.alpha = (d.low - d.mean) / d.sd;
  t.beta = (d.high - d.mean) / d.sd;
  t.upper_tail = t.alpha >= 0.0;
  t.mass = t.upper_tail ? normal_ccdf(t.alpha) - normal_ccdf(t.beta)
                        : normal_cdf(t.beta) - normal_cdf(t.alpha);
  return t;
}

}  // namespace

const char* name_of(DistributionKind kind) {
  for (const auto& e : kDistributionNames)
    if (e.kind == kind) return e.name;
  return "?";
}

bool distribution_from_name(std::string_view name, DistributionKind& kind) {
  for (const auto& e : kDistributionNames)
    if (name == e.name) {
      kind = e.kind;
      return true;
    }
  return false;
}

std::string check(const Distribution& d) {
  auto fin = [](double v) { return std::isfinite(v); };
  switch (d.kind) {
    case DistributionKind::uniform:
      if (!fin(d.low) || !fin(d.high)) return "low and high must be finite";
      if (!(d.low < d.high)) return "low must be less than high";
      return "";
    case DistributionKind::normal:
    case DistributionKind::lognormal:
      if (!fin(d.mean) || !fin(d.sd)) return "mean and sd must be finite";
      if (!(d.sd > 0.0)) return "sd must be positive";
      if (d.kind == DistributionKind::lognormal && d.mean + 0.5 * d.sd * d.sd > 700.0)
        return "mean + sd^2/2 of ln X exceeds 700: the values overflow";
      return "";
    case DistributionKind::truncated_normal: {
      if (!fin(d.mean) || !fin(d.sd)) return "mean and sd must be finite";
      if (!(d.sd > 0.0)) return "sd must be positive";
      if (std::isnan(d.low) || std::isnan(d.high)) return "low and high must be numbers";
      if (!(d.low < d.high)) return "low must be less than high";
      const Truncation t = truncation(d);
      if (!(t.mass > 0.0))
        return "the interval [low, high] holds no probability of N(mean, sd^2) in double "
               "precision";
      return "";
    }
  }
  return "unknown distribution";
}

double quantile(const Distribution& d, double u) {
  switch (d.kind) {
    case DistributionKind::uniform:
      return std::clamp(d.low + u * (d.high - d.low), d.low, d.high);
    case DistributionKind::normal:
      return d.mean + d.sd * normal_quantile(u);
    case DistributionKind::lognormal:
      return std::exp(d.mean + d.sd * normal_quantile(u));
    case DistributionKind::truncated_normal: {
      const Truncation t = truncation(d);
      constexpr double kTiny = std::numeric_limits<double>::denorm_min();
      const double kBelowOne = std::nextafter(1.0, 0.0);
      double z;
      if (t.upper_tail) {  // 1 − Φ(z) = Q(α) − u Z
        const double qa = normal_ccdf(t.alpha);
        const double p = std::clamp(qa - u * t.mass, kTiny, kBelowOne);
        z = -normal_quantile(p);
      } else {  // Φ(z) = Φ(α) + u Z
        const double pa = normal_cdf(t.alpha);
        const double p = std::clamp(pa + u * t.mass, kTiny, kBelowOne);
        z = normal_quantile(p);
      }
      return std::clamp(d.mean + d.sd * z, d.low, d.high);
    }
  }
  return std::numeric_limits<double>::quiet_NaN();
}

double mean(const Distribution& d) {
  switch (d.kind) {
    case DistributionKind::uniform:
      return 0.5 * (d.low + d.high);
    case DistributionKind::normal:
      return d.mean;
    case DistributionKind::lognormal:
      return std::exp(d.mean + 0.5 * d.sd * d.sd);
    case DistributionKind::truncated_normal: {
      // E X = μ + σ (φ(α) − φ(β)) / Z
      const Truncation t = truncation(d);
      return d.mean + d.sd * (normal_pdf(t.alpha) - normal_pdf(t.beta)) / t.mass;
    }
  }
  return std::numeric_limits<double>::quiet_NaN();
}

double variance(const Distribution& d) {
  switch (d.kind) {
    case DistributionKind::uniform:
      return (d.high - d.low) * (d.high - d.low) / 12.0;
    case DistributionKind::normal:
      return d.sd * d.sd;
    case DistributionKind::lognormal: {
      const double s2 = d.sd * d.sd;
      return std::expm1(s2) * std::exp(2.0 * d.mean + s2);
    }
    case DistributionKind::truncated_normal: {
      // Var X = σ² [1 + (α φ(α) − β φ(β)) / Z − ((φ(α) − φ(β)) / Z)²]
      const Truncation t = truncation(d);
      auto xphi = [](double x) { return std::isinf(x) ? 0.0 : x * normal_pdf(x); };
      const double m = (normal_pdf(t.alpha) - normal_pdf(t.beta)) / t.mass;
      return d.sd * d.sd * (1.0 + (xphi(t.alpha) - xphi(t.beta)) / t.mass - m * m);
    }
  }
  return std::numeric_limits<double>::quiet_NaN();
}

// ---------------------------------------------------------------------------------------------
// Latin hypercube
// ---------------------------------------------------------------------------------------------

namespace {

// The 32-bit words of the Philox blocks (stream, index, permutation, 0), (.., 1), ... in turn.
class WordStream {
 public:
  WordStream(const PhiloxKey& stream, std::uint64_t index) : stream_(stream), index_(index) {}
  std::uint32_t next() {
    if (used_ == 4) {
      bits_ = block(stream_, index_, Purpose::permutation, word_++);
      used_ = 0;
    }
    return bits_[used_++];
  }

 private:
  PhiloxKey stream_;
  std::uint64_t index_;
  std::uint32_t word_ = 0;
  PhiloxCounter bits_{};
  int used_ = 4;
};

// An unbiased integer in [0, s), s >= 1 (D. Lemire, "Fast random integer generation in an
// interval", ACM TOMACS 29(1), 2019: multiply, reject the short low parts).
std::uint32_t bounded(WordStream& words, std::uint32_t s) {
  std::uint64_t m = static_cast<std::uint64_t>(words.next()) * s;
  auto low = static_cast<std::uint32_t>(m);
  if (low < s) {
    const std::uint32_t threshold = (0u - s) % s;  // 2^32 mod s
    while (low < threshold) {
      m = static_cast<std::uint64_t>(words.next()) * s;
      low = static_cast<std::uint32_t>(m);
    }
  }
  return static_cast<std::uint32_t>(m >> 32);
}

}  // namespace

std::vector<std::uint32_t> stratum_permutation(std::uint64_t seed, std::string_view key,
                                               std::uint32_t n) {
  std::vector<std::uint32_t> perm(n);
  std::iota(perm.begin(), perm.end(), 0u);
  const PhiloxKey stream = stream_key(seed, key);
  for (std::uint32_t i = n; i-- > 1;) {  // Fisher–Yates, position i from [0, i]
    WordStream words(stream, i);
    std::swap(perm[i], perm[bounded(words, i + 1)]);
  }
  return perm;
}

double latin_hypercube_uniform(std::uint32_t stratum, std::uint32_t n, double u) {
  const double nn = static_cast<double>(n);
  const double lo = stratum / nn, hi = (stratum + 1.0) / nn;
  const double v = std::clamp((stratum + u) / nn, lo, hi);
  return std::clamp(v, std::numeric_limits<double>::min(), std::nextafter(1.0, 0.0));
}

Sampler::Sampler(std::uint64_t seed, std::uint32_t samples, bool latin_hypercube,
                 std::vector<SampledKey> keys)
    : seed_(seed), samples_(samples), latin_hypercube_(latin_hypercube), keys_(std::move(keys)) {
  if (samples_ < 1) throw std::invalid_argument("a Monte Carlo study needs at least one sample");
  for (const auto& k : keys_) {
    const std::string why = check(k.distribution);
    if (!why.empty()) throw std::invalid_argument(k.key + ": " + why);
  }
  if (latin_hypercube_)
    for (const auto& k : keys_) strata_.push_back(stratum_permutation(seed_, k.key, samples_));
}

double Sampler::uniform(std::uint32_t sample, std::size_t k) const {
  if (sample >= samples_ || k >= keys_.size())
    throw std::out_of_range("Sampler: sample " + std::to_string(sample) + ", key " +
                            std::to_string(k) + " out of range");
  const double u = uniform_draw(seed_, sample, keys_[k].key);
  return latin_hypercube_ ? latin_hypercube_uniform(strata_[k][sample], samples_, u) : u;
}

double Sampler::draw(std::uint32_t sample, std::size_t k) const {
  return quantile(keys_[k].distribution, uniform(sample, k));
}

std::uint32_t Sampler::stratum(std::uint32_t sample, std::size_t k) const {
  if (!latin_hypercube_) throw std::logic_error("Sampler::stratum: Latin hypercube is off");
  return strata_.at(k).at(sample);
}

// ---------------------------------------------------------------------------------------------
// Binomial confidence intervals
// ---------------------------------------------------------------------------------------------

namespace {

// The continued fraction of I_x(a, b) (Numerical Recipes, 3rd ed., §6.4, modified Lentz).
double beta_continued_fraction(double a, double b, double x) {
  constexpr double kFpMin = 1e-300;
  constexpr double kEps = 1e-16;
  const double qab = a + b, qap = a + 1.0, qam = a - 1.0;
  double c = 1.0, d = 1.0 - qab * x / qap;
  if (std::fabs(d) < kFpMin) d = kFpMin;
  d = 1.0 / d;
  double h = d;
  const int max_iter = 10000 + static_cast<int>(10.0 * std::sqrt(std::max(a, b)));
  for (int m = 1; m <= max_iter; ++m) {
    const double m2 = 2.0 * m;
    double aa = m * (b - m) * x / ((qam + m2) * (a + m2));  // even step
    d = 1.0 + aa * d;
    if (std::fabs(d) < kFpMin) d = kFpMin;
    c = 1.0 + aa / c;
    if (std::fabs(c) < kFpMin) c = kFpMin;
    d = 1.0 / d;
    h *= d * c;
    aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));  // odd step
    d = 1.0 + aa * d;
    if (std::fabs(d) < kFpMin) d = kFpMin;
    c = 1.0 + aa / c;
    if (std::fabs(c) < kFpMin) c = kFpMin;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::fabs(del - 1.0) <= kEps) return h;
  }
  throw std::runtime_error("regularized_incomplete_beta: the continued fraction did not converge");
}

double z_of(double confidence) {
  if (!(confidence > 0.0 && confidence < 1.0))
    throw std::invalid_argument("confidence " + std::to_string(confidence) + " is not in (0, 1)");
  return normal_quantile(1.0 - 0.5 * (1.0 - confidence));
}

void check_counts(std::int64_t k, std::int64_t n) {
  if (n <= 0 || k < 0 || k > n)
    throw std::invalid_argument("binomial interval: " + std::to_string(k) + " of " +
                                std::to_string(n) + " is not a count (0 <= k <= n, n > 0)");
}

// x in [0, 1] with I_x(a, b) = target (I_x increases with x), by bisection.
double beta_quantile(double a, double b, double target) {
  double lo = 0.0, hi = 1.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (mid <= lo || mid >= hi) break;  // adjacent doubles
    (regularized_incomplete_beta(a, b, mid) < target ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

double regularized_incomplete_beta(double a, double b, double x) {
  if (!(a > 0.0 && b > 0.0)) throw std::invalid_argument("regularized_incomplete_beta: a, b > 0");
  if (!(x >= 0.0 && x <= 1.0))
    throw std::invalid_argument("regularized_incomplete_beta: x in [0, 1]");
  if (x == 0.0) return 0.0;
  if (x == 1.0) return 1.0;
  // x^a (1−x)^b / B(a, b), B through log Γ (called from one thread: std::lgamma may set the
  // global signgam).
  const double front = std::exp(std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) +
                                a * std::log(x) + b * std::log1p(-x));
  if (x < (a + 1.0) / (a + b + 2.0)) return front * beta_continued_fraction(a, b, x) / a;
  return 1.0 - front * beta_continued_fraction(b, a, 1.0 - x) / b;
}

ProportionInterval wilson_interval(std::int64_t k, std::int64_t n, double confidence) {
  check_counts(k, n);
  const double z = z_of(confidence), z2 = z * z, nn = static_cast<double>(n);
  const double p = k / nn;
  const double denom = 1.0 + z2 / nn;
  const double centre = (p + z2 / (2.0 * nn)) / denom;
  const double half = z * std::sqrt(p * (1.0 - p) / nn + z2 / (4.0 * nn * nn)) / denom;
  ProportionInterval r{std::max(0.0, centre - half), std::min(1.0, centre + half)};
  if (k == 0) r.lower = 0.0;  // exact at the ends (the formula gives them up to rounding)
  if (k == n) r.upper = 1.0;
  return r;
}

ProportionInterval clopper_pearson_interval(std::int64_t k, std::int64_t n, double confidence) {
  check_counts(k, n);
  (void)z_of(confidence);  // validates the level
  const double alpha = 1.0 - confidence;
  const double kk = static_cast<double>(k), nn = static_cast<double>(n);
  ProportionInterval r;
  // P(X >= k | p_lower) = α/2  <=>  I_{p_lower}(k, n−k+1) = α/2
  r.lower = k == 0 ? 0.0 : beta_quantile(kk, nn - kk + 1.0, 0.5 * alpha);
  // P(X <= k | p_upper) = α/2  <=>  I_{p_upper}(k+1, n−k) = 1 − α/2
  r.upper = k == n ? 1.0 : beta_quantile(kk + 1.0, nn - kk, 1.0 - 0.5 * alpha);
  return r;
}

double empirical_quantile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return std::numeric_limits<double>::quiet_NaN();
  p = std::clamp(p, 0.0, 1.0);
  const double h = (sorted.size() - 1) * p;
  const auto lo = static_cast<std::size_t>(std::floor(h));
  if (lo + 1 >= sorted.size()) return sorted.back();
  return sorted[lo] + (h - lo) * (sorted[lo + 1] - sorted[lo]);
}

}  // namespace wiresim::sampling
