//! Hyperband's schedule (Li et al. 2018) with HpBandSter's formulas, as BOHB runs it: the
//! budgets between `min_epochs` and `max_epochs` a factor `eta` apart, and for iteration
//! `i` a bracket of successive halving that starts `n_0` configurations at its smallest
//! budget and keeps the best `1/eta` at each next one. The iterations cycle from the most
//! aggressive bracket (many configurations, smallest budget) to plain full-budget runs.

use super::space::Budget;

/// One successive-halving stage: how many configurations run at what budget.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stage {
    /// Configurations run in this stage.
    pub configs: usize,
    /// Epochs each runs (the budget, rounded to whole epochs).
    pub epochs: usize,
}

/// Slack for floating-point logarithms and powers that should land on an integer (with
/// `eta = sqrt(5)`, `eta^2` is 5.000000000000001 or 4.999999999999999).
const SLACK: f64 = 1e-9;

/// Number of distinct budgets (HpBandSter's `max_SH_iter`).
pub fn stages_max(b: &Budget) -> usize {
    ((b.max_epochs / b.min_epochs).ln() / b.eta.ln() + SLACK).floor() as usize + 1
}

/// The budgets, smallest first: `max * eta^-(s_max-1) .. max`.
pub fn budgets(b: &Budget) -> Vec<f64> {
    let s = stages_max(b);
    (0..s)
        .map(|k| b.max_epochs * b.eta.powi(-((s - 1 - k) as i32)))
        .collect()
}

/// The bracket run at iteration `i` (0-based).
pub fn bracket(b: &Budget, i: usize) -> Vec<Stage> {
    let smax = stages_max(b);
    let s = smax - 1 - (i % smax);
    // HpBandSter's rule: the ratio is floored first, `int(floor(smax / (s + 1)) * eta^s)`
    // (Li et al. take the ceiling of the product; BOHB's implementation does this).
    let n0 = ((smax / (s + 1)) as f64 * b.eta.powi(s as i32) + SLACK).floor();
    let all = budgets(b);
    (0..=s)
        .map(|k| Stage {
            configs: ((n0 * b.eta.powi(-(k as i32)) + SLACK).floor() as usize).max(1),
            epochs: all[smax - 1 - s + k].round().max(1.0) as usize,
        })
        .collect()
}

/// Random search's equivalent of iteration `i`: as many full-budget runs as the bracket's
/// epochs buy (at least one), so both spend about the same budget per iteration.
pub fn random_bracket(b: &Budget, i: usize) -> Vec<Stage> {
    let spent: usize = bracket(b, i).iter().map(|s| s.configs * s.epochs).sum();
    let full = b.full_epochs();
    vec![Stage {
        configs: ((spent as f64 / full as f64).round() as usize).max(1),
        epochs: full,
    }]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Budget {
        Budget {
            min_epochs: 20.0,
            max_epochs: 100.0,
            eta: 5f64.sqrt(),
        }
    }

    #[test]
    fn the_papers_budget_has_three_stages_of_20_45_and_100_epochs() {
        let b = paper();
        assert_eq!(stages_max(&b), 3);
        let stages = |i| {
            bracket(&b, i)
                .iter()
                .map(|s| (s.configs, s.epochs))
                .collect::<Vec<_>>()
        };
        assert_eq!(stages(0), [(5, 20), (2, 45), (1, 100)]);
        assert_eq!(stages(1), [(2, 45), (1, 100)]);
        assert_eq!(stages(2), [(3, 100)]);
        assert_eq!(stages(3), stages(0));
        // 10 configurations per round of three brackets, 5 at the full budget.
        let per_round: usize = (0..3).map(|i| bracket(&b, i)[0].configs).sum();
        assert_eq!(per_round, 10);
    }

    #[test]
    fn hpbandsters_defaults_give_its_textbook_brackets() {
        // min 1, max 27, eta 3: brackets 27-9-3-1 / 9-3-1 / 6-2 / 4, as HpBandSter's
        // `get_next_iteration` makes them (`n0 = int(floor(4 / (s + 1)) * 3^s)`).
        let b = Budget {
            min_epochs: 1.0,
            max_epochs: 27.0,
            eta: 3.0,
        };
        let first: Vec<usize> = (0..4).map(|i| bracket(&b, i)[0].configs).collect();
        assert_eq!(first, [27, 9, 6, 4]);
        let sizes: Vec<usize> = bracket(&b, 0).iter().map(|s| s.configs).collect();
        assert_eq!(sizes, [27, 9, 3, 1]);
        let epochs: Vec<usize> = bracket(&b, 0).iter().map(|s| s.epochs).collect();
        assert_eq!(epochs, [1, 3, 9, 27]);
    }

    #[test]
    fn random_search_spends_about_the_same_budget() {
        let b = paper();
        for i in 0..3 {
            let hb: usize = bracket(&b, i).iter().map(|s| s.configs * s.epochs).sum();
            let r = random_bracket(&b, i)[0];
            assert_eq!(r.epochs, 100);
            assert!((r.configs * 100).abs_diff(hb) <= 50, "{i}: {hb} vs {r:?}");
        }
    }
}
