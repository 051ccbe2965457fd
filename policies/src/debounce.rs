//! Cross-axis debounce of one level: k axes voting on n of the last m judged forecasts.

use serde::{Deserialize, Serialize};

use crate::AXES;
use crate::checks::{ConfigError, MIN_POSITIVE, check_closed, check_count};

/// The longest debounce window, in judged forecasts: the history is one `u64` bit per forecast.
pub const MAX_WINDOW_TICKS: u32 = 64;

/// `[detector.warning]`, `[detector.slow_down]`, `[detector.emergency_stop]`: the debounce of
/// one level. The level is requested when at least `k_axes` axes vote on at least `n_ticks` of
/// the last `m_ticks` judged forecasts; an axis votes when its ratio to threshold is at least
/// `severity` (`severity * release_ratio` while the level is already requested: hysteresis).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DebounceConfig {
    /// Whether the detector may request this level at all.
    pub enabled: bool,
    /// Axes that must vote on the same tick (1 to 6).
    pub k_axes: u32,
    /// Voting ticks needed in the window (1 to `m_ticks`).
    pub n_ticks: u32,
    /// Window length in judged forecasts (1 to 64).
    pub m_ticks: u32,
    /// Ratio to the per-axis threshold an axis needs to vote (dimensionless, 1e-3 to 1e6).
    pub severity: f64,
}

impl Default for DebounceConfig {
    /// The Warning level's default (`DetectorConfig::default().warning`; a test keeps them
    /// equal): one axis at three times its threshold on 12 of the last 20 judged forecasts.
    fn default() -> DebounceConfig {
        DebounceConfig {
            enabled: true,
            k_axes: 1,
            n_ticks: 12,
            m_ticks: 20,
            severity: 3.0,
        }
    }
}

impl DebounceConfig {
    pub(crate) fn validate(&self, section: &str) -> Result<(), ConfigError> {
        check_count(
            &format!("detector.{section}.k_axes"),
            self.k_axes,
            1,
            AXES as u32,
        )?;
        check_count(
            &format!("detector.{section}.m_ticks"),
            self.m_ticks,
            1,
            MAX_WINDOW_TICKS,
        )?;
        check_count(
            &format!("detector.{section}.n_ticks"),
            self.n_ticks,
            1,
            self.m_ticks,
        )?;
        check_closed(
            &format!("detector.{section}.severity"),
            self.severity,
            MIN_POSITIVE,
            1.0e6,
        )?;
        Ok(())
    }
}

/// One vote record: bits 0..=5 the axes that voted, bit 6 an axis voted on MSE, bit 7 on MAE.
pub(crate) type VoteMask = u8;
pub(crate) const VOTE_MSE: VoteMask = 1 << 6;
pub(crate) const VOTE_MAE: VoteMask = 1 << 7;
const VOTE_AXES: VoteMask = 0x3F;

/// A ratio votes at `threshold` when it is at least the threshold, or NaN: a diverged forecast
/// must not read as a quiet one.
#[inline]
fn votes(ratio: f32, threshold: f32) -> bool {
    ratio.is_nan() || ratio >= threshold
}

/// The debounce of one level.
///
/// On each judged forecast every axis votes whose combined ratio to threshold is at least
/// `severity` (while the level is requested: `severity * release_ratio`, the hysteresis that
/// keeps a level from chattering at its threshold). The forecast *counts* when at least `k_axes`
/// axes vote, and the level is requested while at least `n_ticks` of the last `m_ticks` judged
/// forecasts counted. A non-finite ratio (a diverged model) always votes.
///
/// State is one `u64` bit history and a fixed array of vote masks: nothing is allocated.
#[derive(Debug, Clone)]
pub struct Debouncer {
    enabled: bool,
    k_axes: u32,
    n_ticks: u32,
    m_ticks: u32,
    window_mask: u64,
    enter_ratio: f32,
    hold_ratio: f32,
    /// Bit 0 = the latest judged forecast counted.
    history: u64,
    /// Vote mask of each forecast in the window that counted (0 when it did not), ring-indexed
    /// by `head`.
    votes: [VoteMask; MAX_WINDOW_TICKS as usize],
    head: usize,
    requested: bool,
}

impl Debouncer {
    /// A debouncer from a validated level configuration and the detector's release ratio.
    pub fn new(config: &DebounceConfig, release_ratio: f64) -> Debouncer {
        let m_ticks = config.m_ticks.clamp(1, MAX_WINDOW_TICKS);
        Debouncer {
            enabled: config.enabled,
            k_axes: config.k_axes,
            n_ticks: config.n_ticks,
            m_ticks,
            window_mask: if m_ticks == 64 {
                u64::MAX
            } else {
                (1u64 << m_ticks) - 1
            },
            enter_ratio: config.severity as f32,
            hold_ratio: (config.severity * release_ratio) as f32,
            history: 0,
            votes: [0; MAX_WINDOW_TICKS as usize],
            head: 0,
            requested: false,
        }
    }

    /// Whether the level is requested after the latest judged forecast.
    #[inline]
    pub fn is_requested(&self) -> bool {
        self.requested
    }

    /// Judged forecasts that counted within the window.
    #[inline]
    pub fn counted(&self) -> u32 {
        self.history.count_ones()
    }

    /// The ratio an axis needs to vote now (entry ratio, or the lower hold ratio while
    /// requested).
    #[inline]
    pub fn vote_ratio(&self) -> f32 {
        if self.requested {
            self.hold_ratio
        } else {
            self.enter_ratio
        }
    }

    /// Forget every vote: after a window reset the detector starts from no evidence.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self) {
        self.history = 0;
        self.votes = [0; MAX_WINDOW_TICKS as usize];
        self.requested = false;
    }

    /// Feed one judged forecast: `combined[i]` is axis `i`'s ratio (mode applied) and
    /// `mse_ratio`/`mae_ratio` say which detector made it vote. Returns whether the level is
    /// requested now.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    #[inline]
    pub fn update(
        &mut self,
        combined: &[f32; AXES],
        mse_ratio: &[f32; AXES],
        mae_ratio: &[f32; AXES],
    ) -> bool {
        let threshold = self.vote_ratio();
        let mut mask: VoteMask = 0;
        for axis in 0..AXES {
            if votes(combined[axis], threshold) {
                mask |= 1 << axis;
                if votes(mse_ratio[axis], threshold) {
                    mask |= VOTE_MSE;
                }
                if votes(mae_ratio[axis], threshold) {
                    mask |= VOTE_MAE;
                }
            }
        }
        let counts = (mask & VOTE_AXES).count_ones() >= self.k_axes;
        // head < m_ticks always: a compare, not a division.
        self.head = if self.head + 1 >= self.m_ticks as usize {
            0
        } else {
            self.head + 1
        };
        self.votes[self.head] = if counts { mask } else { 0 };
        self.history = ((self.history << 1) | u64::from(counts)) & self.window_mask;
        self.requested = self.enabled && self.history.count_ones() >= self.n_ticks;
        self.requested
    }

    /// The axes (bits 0..=5) and detectors ([`VOTE_MSE`], [`VOTE_MAE`]) of every forecast in
    /// the window that counted.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: `O(m_ticks)`.
    #[inline]
    pub(crate) fn window_votes(&self) -> VoteMask {
        self.votes[..self.m_ticks as usize]
            .iter()
            .fold(0, |all, mask| all | mask)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(k_axes: u32, n_ticks: u32, m_ticks: u32, severity: f64) -> DebounceConfig {
        DebounceConfig {
            enabled: true,
            k_axes,
            n_ticks,
            m_ticks,
            severity,
        }
    }

    /// Ratios with `axes` at `over` and the rest at 0.
    fn ratios(axes: &[usize], over: f32) -> [f32; AXES] {
        let mut r = [0.0; AXES];
        for &axis in axes {
            r[axis] = over;
        }
        r
    }

    fn feed(d: &mut Debouncer, r: [f32; AXES]) -> bool {
        d.update(&r, &r, &[0.0; AXES])
    }

    #[test]
    fn needs_k_axes_on_the_same_tick() {
        let mut d = Debouncer::new(&config(2, 1, 1, 1.0), 1.0);
        assert!(!feed(&mut d, ratios(&[0], 5.0)));
        assert!(feed(&mut d, ratios(&[0, 4], 1.0)));
    }

    #[test]
    fn needs_n_of_the_last_m_ticks() {
        let mut d = Debouncer::new(&config(1, 2, 3, 1.0), 1.0);
        assert!(!feed(&mut d, ratios(&[1], 2.0)));
        assert!(!feed(&mut d, ratios(&[], 0.0)));
        // Two of the last three.
        assert!(feed(&mut d, ratios(&[2], 2.0)));
        // Ticks: over, quiet, over, quiet -> last three hold one.
        assert!(!feed(&mut d, ratios(&[], 0.0)));
    }

    #[test]
    fn a_single_spike_does_not_request() {
        let mut d = Debouncer::new(&config(1, 2, 3, 1.0), 1.0);
        assert!(!feed(&mut d, ratios(&[0, 1, 2, 3, 4, 5], 100.0)));
        for _ in 0..5 {
            assert!(!feed(&mut d, ratios(&[], 0.0)));
        }
    }

    #[test]
    fn severity_scales_the_vote() {
        let mut d = Debouncer::new(&config(1, 1, 1, 2.0), 1.0);
        assert!(!feed(&mut d, ratios(&[0], 1.99)));
        assert!(feed(&mut d, ratios(&[0], 2.0)));
    }

    #[test]
    fn hysteresis_holds_below_the_entry_ratio() {
        let mut d = Debouncer::new(&config(1, 1, 1, 1.0), 0.8);
        assert!(!feed(&mut d, ratios(&[0], 0.9)));
        assert!(feed(&mut d, ratios(&[0], 1.0)));
        assert!(feed(&mut d, ratios(&[0], 0.85)), "held above 0.8");
        assert!(!feed(&mut d, ratios(&[0], 0.79)), "released below 0.8");
        assert!(!feed(&mut d, ratios(&[0], 0.9)), "must re-enter at 1.0");
    }

    #[test]
    fn non_finite_ratio_votes() {
        let mut d = Debouncer::new(&config(1, 1, 1, 1.0), 1.0);
        assert!(feed(&mut d, ratios(&[3], f32::NAN)));
    }

    #[test]
    fn disabled_level_never_requests() {
        let mut d = Debouncer::new(
            &DebounceConfig {
                enabled: false,
                ..config(1, 1, 1, 1.0)
            },
            1.0,
        );
        assert!(!feed(&mut d, ratios(&[0, 1, 2], 10.0)));
    }

    #[test]
    fn window_votes_name_axes_and_detectors() {
        let mut d = Debouncer::new(&config(1, 1, 2, 1.0), 1.0);
        d.update(&ratios(&[0], 2.0), &ratios(&[0], 2.0), &ratios(&[], 0.0));
        d.update(&ratios(&[5], 2.0), &ratios(&[], 0.0), &ratios(&[5], 2.0));
        assert_eq!(d.window_votes(), 0b1 | 0b10_0000 | VOTE_MSE | VOTE_MAE);
        // The first tick leaves the two-tick window.
        d.update(&ratios(&[], 0.0), &ratios(&[], 0.0), &ratios(&[], 0.0));
        assert_eq!(d.window_votes(), 0b10_0000 | VOTE_MAE);
    }

    #[test]
    fn full_64_tick_window() {
        let mut d = Debouncer::new(&config(1, 64, 64, 1.0), 1.0);
        for _ in 0..63 {
            assert!(!feed(&mut d, ratios(&[0], 1.0)));
        }
        assert!(feed(&mut d, ratios(&[0], 1.0)));
        assert_eq!(d.counted(), 64);
    }

    #[test]
    fn reset_forgets_votes() {
        let mut d = Debouncer::new(&config(1, 1, 3, 1.0), 1.0);
        assert!(feed(&mut d, ratios(&[0], 1.0)));
        d.reset();
        assert!(!d.is_requested());
        assert_eq!(d.counted(), 0);
        assert_eq!(d.window_votes(), 0);
    }
}
