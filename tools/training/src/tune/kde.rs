//! BOHB's model (Falkner et al. 2018, as HpBandSter's `CG_BOHB` implements it): for the
//! largest budget with enough results, the best `top_n_percent` of its configurations and
//! the rest each get a multivariate kernel density, a product of one kernel per coordinate
//! (Gaussian on the ordered ones, Aitchison-Aitken on the choices) with statsmodels'
//! normal-reference bandwidths. A proposal draws `num_samples` candidates around good
//! configurations (bandwidths widened by `bandwidth_factor`) and keeps the one that
//! maximises `l(x) / g(x)`; a `random_fraction` of proposals is uniform, so the search never
//! stops exploring.
//!
//! Every draw comes from the caller's [`SplitMix64`], so a seed and the same results give
//! the same proposals: what a resumed study needs.
//!
//! Deliberate departures from HpBandSter, each where its behaviour is undefined or needs
//! scipy: a categorical bandwidth is capped at `(c - 1) / c` (statsmodels does not cap it,
//! and above that the Aitchison-Aitken kernel goes negative); the kernel divides by the
//! declared number of choices, not the number present in the data (statsmodels' count,
//! which divides by zero when every point has one value); the truncated normal is drawn by
//! rejection, clamped to its mean after 64 misses (about once in 10,000 draws at the
//! widest bandwidths, where 87 % of a normal falls outside `[0, 1]`), instead of scipy's
//! `truncnorm`.

use tipguard_trials::SplitMix64;

use super::space::Kind;

/// BOHB's settings (HpBandSter's defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Share of proposals drawn uniformly, whatever the model says (1/3).
    pub random_fraction: f64,
    /// Percent of a budget's results that make the "good" density (15).
    pub top_n_percent: usize,
    /// Candidates drawn per proposal (64).
    pub num_samples: usize,
    /// Widening of the good density's bandwidths when drawing candidates (3).
    pub bandwidth_factor: f64,
    /// Smallest bandwidth (1e-3).
    pub min_bandwidth: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            random_fraction: 1.0 / 3.0,
            top_n_percent: 15,
            num_samples: 64,
            bandwidth_factor: 3.0,
            min_bandwidth: 1e-3,
        }
    }
}

/// A product-kernel density over points of the unit cube (categorical coordinates are
/// indices).
#[derive(Debug, Clone, PartialEq)]
pub struct Kde {
    data: Vec<Vec<f64>>,
    bandwidth: Vec<f64>,
    kinds: Vec<Kind>,
}

impl Kde {
    /// Fits statsmodels' `KDEMultivariate(bw='normal_reference')`: per coordinate
    /// `1.06 * std * n^(-1 / (d + 4))`, then no smaller than `min_bandwidth` (HpBandSter
    /// clips it so). A categorical bandwidth is the Aitchison-Aitken lambda, at most
    /// `(c - 1) / c` (the uniform kernel).
    pub fn fit(data: Vec<Vec<f64>>, kinds: &[Kind], min_bandwidth: f64) -> Kde {
        let n = data.len().max(1) as f64;
        let d = kinds.len() as f64;
        let bandwidth = kinds
            .iter()
            .enumerate()
            .map(|(k, kind)| {
                let mean = data.iter().map(|x| x[k]).sum::<f64>() / n;
                let var = data.iter().map(|x| (x[k] - mean).powi(2)).sum::<f64>() / n;
                let bw = (1.06 * var.sqrt() * n.powf(-1.0 / (d + 4.0))).max(min_bandwidth);
                match kind {
                    Kind::Continuous => bw,
                    Kind::Categorical(c) => bw.min((*c as f64 - 1.0) / *c as f64),
                }
            })
            .collect();
        Kde {
            data,
            bandwidth,
            kinds: kinds.to_vec(),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True with no point.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The density at `x`.
    pub fn pdf(&self, x: &[f64]) -> f64 {
        let sum: f64 = self
            .data
            .iter()
            .map(|p| {
                p.iter()
                    .zip(x)
                    .zip(self.kinds.iter().zip(&self.bandwidth))
                    .map(|((&pk, &xk), (kind, &bw))| match kind {
                        Kind::Continuous => {
                            let z = (xk - pk) / bw;
                            (-0.5 * z * z).exp() / (bw * (2.0 * std::f64::consts::PI).sqrt())
                        }
                        Kind::Categorical(c) => {
                            if xk == pk {
                                1.0 - bw
                            } else {
                                bw / (*c as f64 - 1.0)
                            }
                        }
                    })
                    .product::<f64>()
            })
            .sum();
        sum / self.data.len().max(1) as f64
    }
}

/// The good and bad densities of one budget.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// Epochs of the results it was fitted on.
    pub epochs: usize,
    good: Kde,
    bad: Kde,
}

/// A uniform point of the cube.
pub fn uniform(kinds: &[Kind], rng: &mut SplitMix64) -> Vec<f64> {
    kinds
        .iter()
        .map(|k| match k {
            Kind::Continuous => rng.next_f64(),
            Kind::Categorical(c) => rng.below(*c) as f64,
        })
        .collect()
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut SplitMix64) -> f64 {
    let u1 = rng.next_f64().max(f64::MIN_POSITIVE);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// A draw of N(mean, sd) truncated to [0, 1], by rejection (then clamped after 64 tries).
fn truncated_normal(mean: f64, sd: f64, rng: &mut SplitMix64) -> f64 {
    for _ in 0..64 {
        let x = mean + sd * normal(rng);
        if (0.0..=1.0).contains(&x) {
            return x;
        }
    }
    mean.clamp(0.0, 1.0)
}

impl Model {
    /// Fits the model on `(point, loss)` results of one budget, or `None` when there are
    /// too few: both densities need more points than dimensions (HpBandSter's rule, with
    /// `min_points = d + 1` in each). Results are ranked by loss, ties by their order.
    pub fn fit(
        results: &[(Vec<f64>, f64)],
        epochs: usize,
        kinds: &[Kind],
        s: &Settings,
    ) -> Option<Model> {
        let d = kinds.len();
        let min_points = d + 1;
        let n = results.len();
        let n_good = min_points.max(s.top_n_percent * n / 100);
        let n_bad = min_points.max((100 - s.top_n_percent) * n / 100);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| results[a].1.total_cmp(&results[b].1).then(a.cmp(&b)));
        let pick = |idx: &[usize]| idx.iter().map(|&i| results[i].0.clone()).collect();
        let good: Vec<Vec<f64>> = pick(&order[..n_good.min(n)]);
        let bad: Vec<Vec<f64>> = pick(&order[n_good.min(n)..(n_good + n_bad).min(n)]);
        if good.len() <= d || bad.len() <= d {
            return None;
        }
        Some(Model {
            epochs,
            good: Kde::fit(good, kinds, s.min_bandwidth),
            bad: Kde::fit(bad, kinds, s.min_bandwidth),
        })
    }

    /// The candidate among `num_samples` draws around good points that maximises
    /// `l(x) / g(x)`.
    pub fn propose(&self, s: &Settings, rng: &mut SplitMix64) -> Vec<f64> {
        let mut best: Option<(f64, Vec<f64>)> = None;
        for _ in 0..s.num_samples.max(1) {
            let datum = &self.good.data[rng.below(self.good.len())];
            let x: Vec<f64> = datum
                .iter()
                .zip(self.good.kinds.iter().zip(&self.good.bandwidth))
                .map(|(&m, (kind, &bw))| {
                    let bw = bw.max(s.min_bandwidth);
                    match kind {
                        Kind::Continuous => truncated_normal(m, s.bandwidth_factor * bw, rng),
                        Kind::Categorical(c) => {
                            if rng.next_f64() < 1.0 - bw {
                                m
                            } else {
                                rng.below(*c) as f64
                            }
                        }
                    }
                })
                .collect();
            // HpBandSter minimises g / l, each floored at 1e-32.
            let score = self.bad.pdf(&x).max(1e-32) / self.good.pdf(&x).max(1e-32);
            if best.as_ref().is_none_or(|(b, _)| score < *b) {
                best = Some((score, x));
            }
        }
        best.expect("at least one candidate").1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_density_integrates_to_one_and_peaks_at_its_data() {
        let kinds = [Kind::Continuous, Kind::Categorical(3)];
        let kde = Kde::fit(
            vec![vec![0.3, 0.0], vec![0.35, 0.0], vec![0.7, 2.0]],
            &kinds,
            1e-3,
        );
        // Riemann sum over the continuous axis (wide enough for the Gaussian tails), summed
        // over the three choices.
        let mut total = 0.0;
        let h = 1e-3;
        for i in -2000..3000 {
            for c in 0..3 {
                total += kde.pdf(&[i as f64 * h, c as f64]) * h;
            }
        }
        assert!((total - 1.0).abs() < 1e-6, "{total}");
        assert!(kde.pdf(&[0.32, 0.0]) > kde.pdf(&[0.32, 1.0]));
        assert!(kde.pdf(&[0.32, 0.0]) > kde.pdf(&[0.9, 0.0]));
    }

    #[test]
    fn the_model_proposes_near_the_good_results() {
        // Loss = distance to 0.8 on one axis: the model should propose near 0.8 far more
        // often than a uniform draw lands there.
        let kinds = [Kind::Continuous, Kind::Continuous];
        let mut rng = SplitMix64::new(7);
        let results: Vec<(Vec<f64>, f64)> = (0..40)
            .map(|_| {
                let x = uniform(&kinds, &mut rng);
                let loss = (x[0] - 0.8).abs();
                (x, loss)
            })
            .collect();
        let s = Settings::default();
        let m = Model::fit(&results, 10, &kinds, &s).expect("enough points");
        let near = (0..200)
            .filter(|_| (m.propose(&s, &mut rng)[0] - 0.8).abs() < 0.1)
            .count();
        // A uniform draw is within 0.1 of 0.8 a fifth of the time.
        assert!(near > 120, "{near} of 200 proposals near the optimum");
    }

    #[test]
    fn too_few_results_give_no_model() {
        let kinds = [Kind::Continuous; 3];
        let results: Vec<(Vec<f64>, f64)> = (0..7)
            .map(|i| (vec![i as f64 / 7.0; 3], i as f64))
            .collect();
        assert!(Model::fit(&results, 1, &kinds, &Settings::default()).is_none());
        let results: Vec<(Vec<f64>, f64)> = (0..8)
            .map(|i| (vec![i as f64 / 8.0; 3], i as f64))
            .collect();
        assert!(Model::fit(&results, 1, &kinds, &Settings::default()).is_some());
    }
}
