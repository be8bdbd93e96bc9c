//! `meshwatch calibrate`: the detectors' empirical behaviour on a segment
//! known to be nominal ([`crate::replay::WindowStats`]), next to what the
//! Markov chain of CUSIGN predicts, and a mission fragment with the
//! calibrated `theta`.

use std::collections::BTreeMap;

use serde::Serialize;

/// `meshwatch calibrate`: the detectors' empirical behaviour on a segment
/// known to be nominal, next to the Markov chain's (Lemma
/// lem:CUSIGN_exp_AR, Proposition pro:CUSIGN_distribution).
#[derive(Clone, Debug, Serialize)]
pub struct Calibration {
    /// Start of the segment, s from the log's first message.
    pub from_s: f64,
    /// End of the segment (the log's end when it ends first), s.
    pub to_s: f64,
    /// Per element and sign (`px+`, `px-`, ...), per sign over the elements
    /// (`pooled+`, `pooled-`) and over everything (`pooled`).
    pub alarm_rates: BTreeMap<String, EmpiricalRate>,
    /// The residual signs' switch rate per element (1/2 for independent fair
    /// signs) and the share of positive signs (`p+`, eq:binomial_probs).
    pub residual_switch_rate: BTreeMap<String, f64>,
    /// The share of positive residual signs per element (`p+`, eq:binomial_probs; 1/2 for the paper's fair signs).
    pub residual_p_plus: BTreeMap<String, f64>,
    /// The residual spread of the segment, `[position m, velocity m/s]`,
    /// and the noise levels that give it under the mission's
    /// `noise.process_model` (docs/model.md, *Noise levels*).
    pub residual_std: Option<[f64; 2]>,
    /// Those noise levels.
    pub noise: Option<crate::noise::NoiseLevels>,
    /// A mission fragment with the calibrated values, to paste in.
    pub fragment: String,
}

/// One alarm rate measured on the segment, next to what the Markov chain of CUSIGN gives.
#[derive(Clone, Debug, Serialize)]
pub struct EmpiricalRate {
    /// Residual samples counted.
    pub samples: u64,
    /// The share of them that raised an alarm, `A`.
    pub rate: f64,
    /// `E[A]` of the chain.
    pub expected: f64,
    /// The variance of the MRE estimate `A_hat` over the samples.
    pub mre_variance: f64,
    /// `theta E (1 - E) / (2 ell - 1)` with the chain's `theta`.
    pub expected_variance: f64,
    /// The empirical `theta`: variance over `E (1 - E) / (2 ell - 1)`.
    pub theta: f64,
    /// The chain's `theta` (fair signs, the mission's `tau` and `ell`).
    pub expected_theta: f64,
}

impl Calibration {
    /// The calibration of window statistics gathered on `[from_s, to_s]` under `setup`.
    pub fn new(
        stats: &crate::replay::WindowStats,
        setup: &crate::setup::DetectorSetup,
        from_s: f64,
        to_s: f64,
    ) -> Self {
        let ell = setup.mission.detector.ell;
        let expected_theta = crate::detect::chain::theta(setup.mission.detector.tau, 0.5, ell);
        let rate = |n: u64, alarms: u64, sum: f64, sum_sq: f64, expected: f64| {
            let nf = n.max(1) as f64;
            let mean = sum / nf;
            let var = (sum_sq / nf - mean * mean).max(0.0);
            let r = alarms as f64 / nf;
            let bern = |e: f64| e * (1.0 - e) / (2.0 * ell - 1.0);
            EmpiricalRate {
                samples: n,
                rate: r,
                expected,
                mre_variance: var,
                expected_variance: expected_theta * bern(expected),
                theta: if r > 0.0 && r < 1.0 {
                    var / bern(r)
                } else {
                    f64::NAN
                },
                expected_theta,
            }
        };
        let mut alarm_rates = BTreeMap::new();
        let (mut n, mut a, mut s, mut ss) = (0u64, 0u64, 0.0, 0.0);
        let mut by_sign = [(0u64, 0u64, 0.0, 0.0); 2];
        for (q, element) in crate::observer::ELEMENTS.iter().enumerate() {
            for (k, sign) in ["+", "-"].iter().enumerate() {
                let i = 2 * q + k;
                let e = if k == 0 {
                    setup.expected_plus
                } else {
                    setup.expected_minus
                };
                alarm_rates.insert(
                    format!("{element}{sign}"),
                    rate(
                        stats.samples[i],
                        stats.alarms[i],
                        stats.sum[i],
                        stats.sum_sq[i],
                        e,
                    ),
                );
                n += stats.samples[i];
                a += stats.alarms[i];
                s += stats.sum[i];
                ss += stats.sum_sq[i];
                let b = &mut by_sign[k];
                b.0 += stats.samples[i];
                b.1 += stats.alarms[i];
                b.2 += stats.sum[i];
                b.3 += stats.sum_sq[i];
            }
        }
        for (k, name) in ["pooled+", "pooled-"].iter().enumerate() {
            let (n, a, s, ss) = by_sign[k];
            let e = if k == 0 {
                setup.expected_plus
            } else {
                setup.expected_minus
            };
            alarm_rates.insert(name.to_string(), rate(n, a, s, ss, e));
        }
        let pooled = rate(n, a, s, ss, setup.expected_plus);
        let mut fragment = format!(
            "# meshwatch calibrate, {:.1} s to {:.1} s: {} samples, alarm rate {:.5} (chain {:.5})\n[detector]\ntheta = {:.4}\n",
            from_s, to_s, pooled.samples, pooled.rate, pooled.expected, pooled.theta
        );
        let residual_std = stats.spread();
        let model = setup.mission.noise.process_model;
        let noise = residual_std
            .and_then(|s| crate::noise::levels_for_spread(setup.dynamics.dt, model, s))
            .map(|(levels, _)| levels);
        if let (Some(levels), Some(s)) = (noise, residual_std) {
            fragment.push_str(&format!(
                "# residual spread {:.5} m, {:.5} m/s: the noise levels that give it ({} process noise)\n[noise]\nprocess_std = {:.6}\nmeasurement_std = {:.6}\n",
                s[0],
                s[1],
                model.as_str(),
                levels.process_std,
                levels.measurement_std
            ));
            if model != crate::mission::ProcessModel::default() {
                fragment.push_str(&format!("process_model = \"{}\"\n", model.as_str()));
            }
        }
        alarm_rates.insert("pooled".into(), pooled);
        let mut residual_switch_rate = BTreeMap::new();
        let mut residual_p_plus = BTreeMap::new();
        for (q, element) in crate::observer::ELEMENTS.iter().enumerate() {
            let n = stats.sign_samples[q].max(1) as f64;
            residual_switch_rate.insert(element.to_string(), stats.sign_switches[q] as f64 / n);
            residual_p_plus.insert(element.to_string(), stats.positive[q] as f64 / n);
        }
        Calibration {
            from_s,
            to_s,
            alarm_rates,
            residual_switch_rate,
            residual_p_plus,
            residual_std,
            noise,
            fragment,
        }
    }

    /// The table `meshwatch calibrate` prints.
    pub fn render(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let _ = writeln!(o, "segment {:.1} s to {:.1} s", self.from_s, self.to_s);
        let _ = writeln!(
            o,
            "{:<8} {:>9} {:>9} {:>9} {:>11} {:>11} {:>7} {:>7}",
            "rate", "samples", "A", "E[A]", "var A_hat", "theory", "theta", "chain"
        );
        for (k, r) in &self.alarm_rates {
            let _ = writeln!(
                o,
                "{k:<8} {:>9} {:>9.5} {:>9.5} {:>11.3e} {:>11.3e} {:>7.4} {:>7.4}",
                r.samples,
                r.rate,
                r.expected,
                r.mre_variance,
                r.expected_variance,
                r.theta,
                r.expected_theta
            );
        }
        let _ = writeln!(o, "residual signs: p+ {:?}", self.residual_p_plus);
        let _ = writeln!(
            o,
            "residual sign-switch rate (1/2 if independent): {:?}",
            self.residual_switch_rate
        );
        let _ = writeln!(o, "\n{}", self.fragment);
        o
    }
}
