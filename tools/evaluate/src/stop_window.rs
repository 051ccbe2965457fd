//! The stop window (issue 31 item 2), frozen before anything was measured with it.
//!
//! **Definition.** A run *tips without a supervisor* when, driven open loop, its ground-truth
//! tilt reaches the trials' tipped limit (`TIPPED_TILT_RAD`, as [`crate::Outcome::tipped`]).
//! Such a run is *stoppable* when some latched stop, commanded at or after the moment its
//! window opens, keeps it upright to the end of the run:
//! - **the window opens** where its IMU first differs clearly from its twin's: the same
//!   dynamic family and seed with the hazard at the twin's harmless size, on the run's own
//!   terrain variant and rover, by more than [`CLEAR_DIFFERENCE`] (0.2 m/s^2 or rad/s) on some
//!   axis, sample by sample. Before it no causal detector can treat the run and its twin apart.
//!   A scenario in no family, or in one without a twin in the catalogue (a user's own family),
//!   has no twin; its window opens at its ground-truth risk onset (the margin first below
//!   `RISK_MARGIN_RAD`, the oracle's moment);
//! - **the grid**: latched stops at every [`GRID_S`] (0.1 s) over the last [`FINE_SPAN_S`]
//!   (4 s) before the open-loop tip-over (exclusive), and before that, from the window's
//!   opening (rounded up to the grid), every [`COARSE_S`] (0.5 s), refined to the 0.1 s grid
//!   between coarse neighbours whose outcomes differ; each stop is a governor that drives at
//!   full speed and commands 0 from then on. A saving range narrower than 0.5 s lying wholly
//!   between two tipping coarse stops more than 4 s before the tip-over is missed (the
//!   0.1 s scan of 2026-12-17 found every dynamic family's saving stops within 4 s of its
//!   tip-over or in ranges wider than that);
//! - **the stopping model**: the rover profile's (actuation delay, braking to rest and holding:
//!   the closed loop's own actuator), as every closed-loop run uses.
//!
//! Where two neighbouring grid stops differ in outcome the edge is refined by bisection to
//! [`REFINE_S`] (0.01 s), for the reported ranges only: whether a run is stoppable is the grid's
//! answer.

use tipguard_profile::StoppingModel;
use tipguard_rover_sim::{
    DatasetEntry, RISK_MARGIN_RAD, SimulateError, StepAt, scenario, simulate, simulate_closed_loop,
};
use tipguard_trials::{TIPPED_TILT_RAD, Trial};

/// A difference on one axis larger than this is clear (m/s^2 or rad/s; the simulated IMU's
/// noise is about a tenth of it).
pub const CLEAR_DIFFERENCE: f32 = 0.2;
/// The grid of latched stop times, s.
pub const GRID_S: f64 = 0.1;
/// How long before the open-loop tip-over the whole grid is scanned, s.
pub const FINE_SPAN_S: f64 = 4.0;
/// The coarse grid before that, s (a multiple of [`GRID_S`]).
pub const COARSE_S: f64 = 0.5;
/// The resolution of the refined edges of the saving ranges, s.
pub const REFINE_S: f64 = 0.01;

/// Where a run's window opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WindowOpens {
    /// The IMU first differs clearly from the twin's.
    Twin,
    /// No twin (a catalogue scenario): the ground-truth risk onset.
    RiskOnset,
    /// The IMU never differs clearly from the twin's, or the run never reaches risk.
    Never,
}

/// One run's stop window.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StopWindow {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// The dynamic family, or `None` for a catalogue scenario.
    pub family: Option<String>,
    /// The run tips over with no supervisor.
    pub tips_unsupervised: bool,
    /// When it tips open loop, s.
    pub tips_at_s: Option<f32>,
    /// How its window opens.
    pub opens: WindowOpens,
    /// When, s.
    pub opens_at_s: Option<f32>,
    /// The latched stop times that keep it upright, as `[first, last]` ranges (edges refined).
    pub saving_s: Vec<[f32; 2]>,
    /// Some grid stop in the window keeps it upright.
    pub stoppable: bool,
    /// Grid stops simulated.
    pub grid_stops: usize,
}

/// The first sample at which `a` and `b` differ clearly: by more than [`CLEAR_DIFFERENCE`] on
/// some axis, sample by sample (the window's rule for a run against its twin).
pub fn first_clear_difference(a: &Trial, b: &Trial) -> Option<usize> {
    a.samples().iter().zip(b.samples()).position(|(a, b)| {
        a.iter()
            .zip(b)
            .any(|(x, y)| (x - y).abs() > CLEAR_DIFFERENCE)
    })
}

fn tip_index(trial: &Trial) -> Option<usize> {
    trial
        .truth()?
        .iter()
        .position(|g| g.tilt_rad() >= TIPPED_TILT_RAD)
}

/// The stop window of `entry` under `stopping`; see the module docs. Runs that do not tip
/// without a supervisor are not scanned (one open-loop simulation).
///
/// # Errors
/// The simulator's.
pub fn stop_window(
    entry: &DatasetEntry,
    stopping: &StoppingModel,
) -> Result<StopWindow, SimulateError> {
    let s = &entry.scenario;
    let open = simulate(s, entry.seed)?;
    let stamp_s = |trial: &Trial, i: usize| trial.stamps_ns()[i] as f64 * 1e-9;
    let tips_at = tip_index(&open).map(|i| stamp_s(&open, i));
    let family = s.family.clone();
    let mut window = StopWindow {
        scenario: s.name.clone(),
        seed: entry.seed,
        family: family.clone(),
        tips_unsupervised: tips_at.is_some(),
        tips_at_s: tips_at.map(|t| t as f32),
        opens: WindowOpens::Never,
        opens_at_s: None,
        saving_s: Vec::new(),
        stoppable: false,
        grid_stops: 0,
    };
    let Some(tips_at) = tips_at else {
        return Ok(window);
    };
    // A family of the catalogue has its twin there; a user's family without one opens at
    // the risk onset, as a run in no family does.
    let twin = family.as_deref().and_then(scenario);
    let opens_at = match twin {
        Some(mut twin) => {
            // The twin on the run's own terrain variant and rover: only the hazard's size
            // differs.
            twin.terrain.bumps = s.terrain.bumps;
            twin.terrain.random_rocks = s.terrain.random_rocks;
            twin.rover = s.rover.clone();
            twin.imu = s.imu.clone();
            let twin = simulate(&twin, entry.seed)?;
            let at = first_clear_difference(&open, &twin).map(|i| stamp_s(&open, i));
            window.opens = if at.is_some() {
                WindowOpens::Twin
            } else {
                WindowOpens::Never
            };
            at
        }
        None => {
            let at = open
                .truth()
                .and_then(|t| {
                    t.iter()
                        .position(|g| g.stability_margin_rad < RISK_MARGIN_RAD)
                })
                .map(|i| stamp_s(&open, i));
            window.opens = if at.is_some() {
                WindowOpens::RiskOnset
            } else {
                WindowOpens::Never
            };
            at
        }
    };
    window.opens_at_s = opens_at.map(|t| t as f32);
    let Some(opens_at) = opens_at else {
        return Ok(window);
    };
    let saves = |t: f64| upright_from(entry, t, 0.0, stopping);
    // Grid times as integer steps of GRID_S, so that coarse and fine points coincide.
    let grid = grid_steps(opens_at, tips_at);
    let (first, end) = (grid.start, grid.end);
    let fine_from = first.max(((tips_at - FINE_SPAN_S) / GRID_S).floor() as i64);
    let coarse = (COARSE_S / GRID_S).round() as i64;
    let mut tried: Vec<(i64, bool)> = Vec::new();
    let at = |k: i64| k as f64 * GRID_S;
    for k in (first..fine_from)
        .step_by(coarse as usize)
        .chain(fine_from..end)
    {
        tried.push((k, saves(at(k))?));
    }
    // Refine between coarse neighbours that differ, down to the grid.
    loop {
        let gap = tried
            .windows(2)
            .find(|w| w[1].0 - w[0].0 > 1 && w[0].1 != w[1].1)
            .map(|w| (w[0].0, w[1].0));
        let Some((lo, hi)) = gap else { break };
        let mut fill = Vec::new();
        for k in lo + 1..hi {
            fill.push((k, saves(at(k))?));
        }
        tried.extend(fill);
        tried.sort_by_key(|&(k, _)| k);
    }
    window.grid_stops = tried.len();
    window.stoppable = tried.iter().any(|&(_, saved)| saved);
    // The saving ranges, their edges refined between grid neighbours that differ.
    let mut i = 0;
    while i < tried.len() {
        if !tried[i].1 {
            i += 1;
            continue;
        }
        let start = match i.checked_sub(1).map(|p| tried[p]) {
            Some((k, false)) if tried[i].0 - k == 1 => {
                refine(at(k), at(tried[i].0), false, &saves)?
            }
            _ => at(tried[i].0),
        };
        let mut j = i;
        while j + 1 < tried.len() && tried[j + 1].1 {
            j += 1;
        }
        let finish = match tried.get(j + 1) {
            Some(&(k, false)) if k - tried[j].0 == 1 => {
                refine(at(tried[j].0), at(k), true, &saves)?
            }
            _ => at(tried[j].0),
        };
        window.saving_s.push([start as f32, finish as f32]);
        i = j + 1;
    }
    Ok(window)
}

/// Whether `entry` stays upright to its end when driven at full speed and, from `at_s` (s,
/// the run's own clock) on, at `limit` of it (0: a latched stop), under `stopping`.
///
/// # Errors
/// The simulator's.
pub fn upright_from(
    entry: &DatasetEntry,
    at_s: f64,
    limit: f32,
    stopping: &StoppingModel,
) -> Result<bool, SimulateError> {
    let mut governor = StepAt::at_seconds(at_s, limit);
    let run = simulate_closed_loop(&entry.scenario, entry.seed, &mut governor, stopping)?;
    Ok(tip_index(&run.trial).is_none())
}

/// The grid's steps (times `k * GRID_S`) from the window's opening (rounded up) to the
/// open-loop tip-over (exclusive).
fn grid_steps(opens_at_s: f64, tips_at_s: f64) -> std::ops::Range<i64> {
    let step = |t: f64| (t / GRID_S - 1e-9).ceil() as i64;
    step(opens_at_s)..step(tips_at_s)
}

/// Between `lo` and `hi` whose outcomes differ, the saving edge to [`REFINE_S`]: with
/// `saving_below` the last saving time (`lo` saves, `hi` does not), else the first (`hi`
/// saves). Bisection assumes one change between them; more would show as an edge that moves.
fn refine(
    mut lo: f64,
    mut hi: f64,
    saving_below: bool,
    saves: &impl Fn(f64) -> Result<bool, SimulateError>,
) -> Result<f64, SimulateError> {
    while hi - lo > REFINE_S + 1e-9 {
        let mid = 0.5 * (lo + hi);
        if saves(mid)? == saving_below {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(if saving_below { lo } else { hi })
}

impl StopWindow {
    /// Every time of the 0.1 s grid ([`GRID_S`]) from the window's opening to the open-loop
    /// tip-over (exclusive); none when the run does not tip or its window never opens.
    pub fn grid_s(&self) -> Vec<f64> {
        match (self.opens_at_s, self.tips_at_s) {
            (Some(o), Some(t)) => grid_steps(f64::from(o), f64::from(t))
                .map(|k| k as f64 * GRID_S)
                .collect(),
            _ => Vec::new(),
        }
    }

    /// A latched stop at `t_s` (s, the run's own clock) keeps the run upright: `t_s` lies in
    /// one of its saving ranges, edges included.
    pub fn saves_at(&self, t_s: f64) -> bool {
        self.saving_s
            .iter()
            .any(|&[a, b]| (f64::from(a)..=f64::from(b)).contains(&t_s))
    }

    /// The window is open at `t_s` (s, the run's own clock): it opened then or before.
    pub fn open_at(&self, t_s: f64) -> bool {
        self.opens_at_s.is_some_and(|o| t_s >= f64::from(o))
    }

    /// Issue 31 item 5: the label of each sample (stamped `stamps_ns`, the run's own clock)
    /// for a source that learns when a stop saves the rover: `Some(true)` where a latched stop
    /// then keeps the run upright and driving on does not (inside a saving range of a run that
    /// tips without a supervisor), `Some(false)` where it does not (every sample of a run that
    /// stays upright, and a tipping run's samples outside its saving ranges once its window is
    /// open), `None` before the window opens, where the run cannot be told from its twin (or,
    /// in no family, from harmless driving before its risk onset), and on every sample of a
    /// tipping run whose window never opens.
    pub fn labels(&self, stamps_ns: &[u64]) -> Vec<Option<bool>> {
        let opens_at = match (self.tips_unsupervised, self.opens_at_s) {
            (false, _) => return vec![Some(false); stamps_ns.len()],
            (true, None) => return vec![None; stamps_ns.len()],
            (true, Some(at)) => f64::from(at),
        };
        stamps_ns
            .iter()
            .map(|&ns| {
                let t = ns as f64 * 1e-9;
                let saves = self.saves_at(t);
                (t >= opens_at || saves).then_some(saves)
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(tips: bool, opens_at_s: Option<f32>, saving_s: Vec<[f32; 2]>) -> StopWindow {
        StopWindow {
            scenario: "tip_over_x".into(),
            seed: 1,
            family: None,
            tips_unsupervised: tips,
            tips_at_s: tips.then_some(9.0),
            opens: if opens_at_s.is_some() {
                WindowOpens::RiskOnset
            } else {
                WindowOpens::Never
            },
            opens_at_s,
            stoppable: !saving_s.is_empty(),
            saving_s,
            grid_stops: 0,
        }
    }

    #[test]
    fn a_sample_is_labelled_saving_only_inside_a_saving_range_of_a_run_that_tips() {
        let stamps: Vec<u64> = (0..10).map(|s| s * 1_000_000_000).collect();
        let w = window(true, Some(3.0), vec![[4.0, 5.5], [7.0, 7.0]]);
        let labels = w.labels(&stamps);
        let expect = [
            None,
            None,
            None,
            Some(false),
            Some(true),
            Some(true),
            Some(false),
            Some(true),
            Some(false),
            Some(false),
        ];
        assert_eq!(labels, expect);
        // Upright without a supervisor: a stop never saves what needs no saving.
        let upright = window(false, Some(3.0), vec![]);
        assert!(upright.labels(&stamps).iter().all(|&l| l == Some(false)));
        // Tipping, the window never open: nothing to learn from.
        let never = window(true, None, vec![]);
        assert!(never.labels(&stamps).iter().all(|&l| l.is_none()));
    }
}
