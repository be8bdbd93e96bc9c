//! Detection bounds on a run-time rate estimate: `[Omega-, Omega+]` of the
//! paper's Corollary `cor:CUSIGN_bounds` for the CUSIGN alarm rates and
//! `[Psi-, Psi+]` of Corollary `cor:RoR_bounds` (eq:Signature_detect) for the
//! sign-switching rate, and the standard normal functions they need.
//!
//! Both corollaries rest on a normal approximation of the MRE's output
//! (`pro:CUSIGN_distribution`, `lem:RoR_variance_AR`). That approximation
//! is poor in the lower tail of the CUSIGN rate (docs/model.md, *Budget
//! bounds*); the exact distribution, and bounds taken from it, are
//! [`super::mre_distribution::MreDistribution`]'s. This module only does the arithmetic of
//! the corollaries: it does not decide what `theta`, the variance or `alpha`
//! should be.

/// An interval of acceptable rates and the rate it is centred on.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AlarmBounds {
    /// The expected rate (`E[A]` or `E[H]`).
    pub expected: f64,
    /// The lower bound (`Omega-` or `Psi-`).
    pub lower: f64,
    /// The upper bound (`Omega+` or `Psi+`).
    pub upper: f64,
}

impl AlarmBounds {
    /// Whether `x` lies in `[lower, upper]` (both ends included, as in
    /// eq:Signature_detect). NaN is never contained.
    pub fn contains(&self, x: f64) -> bool {
        self.lower <= x && x <= self.upper
    }
}

// Wichura's coefficients for AS241 (PPND16), highest degree first, as
// published (and as CPython's `statistics.NormalDist.inv_cdf` carries them).
#[allow(clippy::excessive_precision)]
const CENTRAL_NUM: [f64; 8] = [
    2.50908_09287_30122_6727e+3,
    3.34305_75583_58812_8105e+4,
    6.72657_70927_00870_0853e+4,
    4.59219_53931_54987_1457e+4,
    1.37316_93765_50946_1125e+4,
    1.97159_09503_06551_4427e+3,
    1.33141_66789_17843_7745e+2,
    3.38713_28727_96366_6080e+0,
];

#[allow(clippy::excessive_precision)]
const CENTRAL_DEN: [f64; 8] = [
    5.22649_52788_52854_5610e+3,
    2.87290_85735_72194_2674e+4,
    3.93078_95800_09271_0610e+4,
    2.12137_94301_58659_5867e+4,
    5.39419_60214_24751_1077e+3,
    6.87187_00749_20579_0830e+2,
    4.23133_30701_60091_1252e+1,
    1.0,
];

#[allow(clippy::excessive_precision)]
const NEAR_NUM: [f64; 8] = [
    7.74545_01427_83414_07640e-4,
    2.27238_44989_26918_45833e-2,
    2.41780_72517_74506_11770e-1,
    1.27045_82524_52368_38258e+0,
    3.64784_83247_63204_60504e+0,
    5.76949_72214_60691_40550e+0,
    4.63033_78461_56545_29590e+0,
    1.42343_71107_49683_57734e+0,
];

#[allow(clippy::excessive_precision)]
const NEAR_DEN: [f64; 8] = [
    1.05075_00716_44416_84324e-9,
    5.47593_80849_95344_94600e-4,
    1.51986_66563_61645_71966e-2,
    1.48103_97642_74800_74590e-1,
    6.89767_33498_51000_04550e-1,
    1.67638_48301_83803_84940e+0,
    2.05319_16266_37758_82187e+0,
    1.0,
];

#[allow(clippy::excessive_precision)]
const FAR_NUM: [f64; 8] = [
    2.01033_43992_92288_13265e-7,
    2.71155_55687_43487_57815e-5,
    1.24266_09473_88078_43860e-3,
    2.65321_89526_57612_30930e-2,
    2.96560_57182_85048_91230e-1,
    1.78482_65399_17291_33580e+0,
    5.46378_49111_64114_36990e+0,
    6.65790_46435_01103_77720e+0,
];

#[allow(clippy::excessive_precision)]
const FAR_DEN: [f64; 8] = [
    2.04426_31033_89939_78564e-15,
    1.42151_17583_16445_88870e-7,
    1.84631_83175_10054_68180e-5,
    7.86869_13114_56132_59100e-4,
    1.48753_61290_85061_48525e-2,
    1.36929_88092_27358_05310e-1,
    5.99832_20655_58879_37690e-1,
    1.0,
];

/// Evaluates the polynomial with `coeffs` (highest degree first) at `x`.
fn horner(coeffs: &[f64], x: f64) -> f64 {
    coeffs.iter().fold(0.0, |acc, &c| acc * x + c)
}

/// The inverse standard normal CDF `Phi^-1(p)`: Wichura's algorithm AS241
/// (PPND16, Applied Statistics 37(3), 477-484, 1988), accurate to about
/// 1e-16 relative. `p <= 0` gives `-inf`, `p >= 1` gives `+inf`, NaN gives NaN.
pub(crate) fn normal_quantile(p: f64) -> f64 {
    if p.is_nan() {
        return f64::NAN;
    }
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let q = p - 0.5;
    if q.abs() <= 0.425 {
        let r = 0.180625 - q * q;
        return q * horner(&CENTRAL_NUM, r) / horner(&CENTRAL_DEN, r);
    }
    let tail = if q < 0.0 { p } else { 1.0 - p };
    let r = (-tail.ln()).sqrt();
    let x = if r <= 5.0 {
        let r = r - 1.6;
        horner(&NEAR_NUM, r) / horner(&NEAR_DEN, r)
    } else {
        let r = r - 5.0;
        horner(&FAR_NUM, r) / horner(&FAR_DEN, r)
    };
    if q < 0.0 {
        -x
    } else {
        x
    }
}

/// The two-sided critical value `z(1 - alpha/2) = -Phi^-1(alpha/2)`,
/// computed from `alpha/2` directly so that tiny `alpha` keep their digits.
pub(crate) fn two_sided_z(alpha: f64) -> f64 {
    -normal_quantile(0.5 * alpha)
}

/// `Omega-+` of Corollary `cor:CUSIGN_bounds`, with the variance of
/// `pro:CUSIGN_distribution`:
///
/// ```text
/// Omega-+ = E[A] -+ z(1 - alpha/2) sqrt(theta E[A] (1 - E[A]) / (2 ell - 1))
/// ```
///
/// (the paper writes `Phi^-1(alpha/2)`, which is `-z(1 - alpha/2)`). `theta`
/// is the paper's "scaling constant"; [`super::chain::theta`] computes it for
/// CUSIGN's renewal alarms. The lower bound is clamped at 0 and the upper at 1,
/// the range of a rate.
pub(crate) fn corollary2_bounds(expected: f64, theta: f64, ell: f64, alpha: f64) -> AlarmBounds {
    let variance = theta * expected * (1.0 - expected) / (2.0 * ell - 1.0);
    normal_bounds(expected, variance, alpha)
}

/// `Psi-+` of Corollary `cor:RoR_bounds` (eq:Signature_detect): the
/// `1 - alpha` normal confidence interval of the sign-switching rate `H_hat`
/// from its mean and variance, clamped to `[0, 1]`. With the paper's values
/// these are [`super::sign_switch::paper_switch_rate`] and
/// [`super::sign_switch::paper_switch_variance`]; docs/model.md, *Sign
/// switching and the hidden signature*, asks for calibrated ones.
pub(crate) fn switch_bounds(expected: f64, variance: f64, alpha: f64) -> AlarmBounds {
    normal_bounds(expected, variance, alpha)
}

fn normal_bounds(expected: f64, variance: f64, alpha: f64) -> AlarmBounds {
    let half_width = two_sided_z(alpha) * variance.sqrt();
    AlarmBounds {
        expected,
        lower: (expected - half_width).max(0.0),
        upper: (expected + half_width).min(1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The CDF the quantile is checked against; the detectors need only the
    // quantile.
    /// The standard normal CDF `Phi(x)`, to about 1e-15 relative accuracy in both
    /// tails (so `normal_cdf(-30)` is meaningful). NaN gives NaN.
    fn normal_cdf(x: f64) -> f64 {
        0.5 * erfc(-x * std::f64::consts::FRAC_1_SQRT_2)
    }

    /// The complementary error function, by the Taylor series of `erf` near 0
    /// and a continued fraction (modified Lentz) in the tails.
    fn erfc(z: f64) -> f64 {
        if z.is_nan() {
            return f64::NAN;
        }
        if z < 0.0 {
            return 2.0 - erfc(-z);
        }
        if z > 28.0 {
            // exp(-z^2) underflows; this also keeps infinities out of the fraction.
            return 0.0;
        }
        let two_over_sqrt_pi = std::f64::consts::FRAC_2_SQRT_PI;
        if z < 1.5 {
            // erf(z) = 2/sqrt(pi) exp(-z^2) sum_n 2^n z^(2n+1) / (2n+1)!!,
            // every term positive; 1 - erf(z) keeps ~15 digits for z < 1.5.
            let z2 = z * z;
            let mut term = z;
            let mut sum = z;
            let mut n = 0.0;
            while term > 1e-17 * sum {
                n += 1.0;
                term *= 2.0 * z2 / (2.0 * n + 1.0);
                sum += term;
            }
            1.0 - two_over_sqrt_pi * (-z2).exp() * sum
        } else {
            // erfc(z) = exp(-z^2)/sqrt(pi) / (z + (1/2)/(z + 1/(z + (3/2)/(z + ...)))),
            // under 100 terms for z >= 1.5.
            let tiny = 1e-300;
            let mut f = z;
            let mut c = f;
            let mut d = 0.0;
            for n in 1..1000 {
                let a = 0.5 * n as f64;
                d = z + a * d;
                if d.abs() < tiny {
                    d = tiny;
                }
                d = 1.0 / d;
                c = z + a / c;
                if c.abs() < tiny {
                    c = tiny;
                }
                let delta = c * d;
                f *= delta;
                if (delta - 1.0).abs() < 1e-16 {
                    break;
                }
            }
            0.5 * two_over_sqrt_pi * (-z * z).exp() / f
        }
    }

    fn assert_rel(actual: f64, expected: f64, tol: f64) {
        let err = ((actual - expected) / expected).abs();
        assert!(err < tol, "{actual} vs {expected}: relative error {err:e}");
    }

    #[test]
    fn normal_quantile_matches_known_values() {
        // Reference values: CPython's statistics.NormalDist (AS241) and
        // mpmath-style tables; Phi^-1(Phi(1)) = 1.
        let cases = [
            (0.5, 0.0),
            (0.975, 1.959_963_984_540_054),
            (0.995, 2.575_829_303_548_900_4),
            (0.9999, 3.719_016_485_455_709),
            (0.841_344_746_068_542_9, 1.0),
            (0.025, -1.959_963_984_540_054),
            (1e-9, -5.997_807_015_007_686),
            (1e-20, -9.262_340_089_798_408),
            (0.3, -0.524_400_512_708_041),
        ];
        for (p, z) in cases {
            let got = normal_quantile(p);
            assert!(
                (got - z).abs() < 1e-9 * z.abs().max(1.0),
                "Phi^-1({p}) = {got}, want {z}"
            );
        }
    }

    #[test]
    fn normal_quantile_handles_the_ends_of_the_unit_interval() {
        assert_eq!(normal_quantile(0.0), f64::NEG_INFINITY);
        assert_eq!(normal_quantile(1.0), f64::INFINITY);
        assert!(normal_quantile(f64::NAN).is_nan());
        assert!(normal_quantile(1e-300).is_finite());
    }

    #[test]
    fn normal_cdf_matches_known_values_in_both_tails() {
        assert_eq!(normal_cdf(0.0), 0.5);
        assert_rel(normal_cdf(1.0), 0.841_344_746_068_542_9, 1e-14);
        assert_rel(normal_cdf(-1.0), 0.158_655_253_931_457_05, 1e-14);
        assert_rel(normal_cdf(-1.959_963_984_540_054), 0.025, 1e-14);
        assert_rel(normal_cdf(-5.0), 2.866_515_718_791_939e-7, 1e-13);
        assert_rel(normal_cdf(-10.0), 7.619_853_024_160_527e-24, 1e-12);
        assert_rel(normal_cdf(3.0), 0.998_650_101_968_369_9, 1e-15);
        assert!(normal_cdf(f64::NAN).is_nan());
        assert_eq!(normal_cdf(f64::INFINITY), 1.0);
        assert_eq!(normal_cdf(f64::NEG_INFINITY), 0.0);
    }

    #[test]
    fn normal_quantile_inverts_normal_cdf() {
        for i in 1..400 {
            let p = i as f64 / 400.0;
            assert!(
                (normal_cdf(normal_quantile(p)) - p).abs() < 1e-14,
                "p = {p}"
            );
        }
        for k in 3..=300 {
            let p = 10f64.powi(-k);
            assert_rel(normal_cdf(normal_quantile(p)), p, 1e-12);
        }
    }

    #[test]
    fn corollary2_bounds_are_the_normal_interval_of_the_mre() {
        let (e, theta, ell, alpha) = (1.0 / 12.0, 0.7046, 50.0, 0.05);
        let b = corollary2_bounds(e, theta, ell, alpha);
        let sd = (theta * e * (1.0 - e) / 99.0).sqrt();
        assert_eq!(b.expected, e);
        assert!((b.lower - (e - 1.959_963_984_540_054 * sd)).abs() < 1e-14);
        assert!((b.upper - (e + 1.959_963_984_540_054 * sd)).abs() < 1e-14);
    }

    #[test]
    fn bounds_are_clamped_to_the_unit_interval() {
        let b = corollary2_bounds(0.01, 1.0, 10.0, 1e-6);
        assert_eq!(b.lower, 0.0);
        let b = switch_bounds(0.9, 0.1, 0.01);
        assert_eq!((b.lower, b.upper), (b.lower.max(0.0), 1.0));
        assert!(b.lower > 0.0 && b.lower < 0.9);
    }

    #[test]
    fn switch_bounds_use_the_given_variance() {
        let b = switch_bounds(0.5, 1.0 / (4.0 * 99.0), 0.01);
        let half = 2.575_829_303_548_900_4 / (4.0f64 * 99.0).sqrt();
        assert!((b.upper - 0.5 - half).abs() < 1e-14);
        assert!((0.5 - b.lower - half).abs() < 1e-14);
    }

    #[test]
    fn contains_includes_the_ends_and_never_nan() {
        let b = AlarmBounds {
            expected: 0.5,
            lower: 0.25,
            upper: 0.75,
        };
        assert!(b.contains(0.25) && b.contains(0.75) && b.contains(0.5));
        assert!(!b.contains(0.2) && !b.contains(0.8));
        assert!(!b.contains(f64::NAN));
    }
}
