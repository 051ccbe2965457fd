//! Fault injection for replays, decided before the first sample: [`plan`] turns a trial's
//! stamps and samples and a set of [`Faults`] into the exact emissions (send time, sample) and
//! how the stream ends. Pure and seeded, so `tipguard replay` and the tests that check each
//! fault's reaction through the tick run the very same plan.
//!
//! What each fault makes the supervisor do (the policies' sample guard and stale deadline;
//! `tests/faults.rs` checks each row through the tick):
//!
//! | fault | `tipguard replay` flag | the supervisor |
//! |---|---|---|
//! | dropped sample(s) | `--drop-rate P`, `--drop-burst AT:LEN` | `SEQUENCE_GAP` (Warning), window refill; the window broken again and again for `detector.max_blind_ms` (2 s): `WINDOW_REFILLING` EmergencyStop |
//! | NaN | `--nan AT[:LEN]` | sample rejected, `NON_FINITE`; 3 in a row: EmergencyStop; single ones that keep the window from refilling for `detector.max_blind_ms`: `WINDOW_REFILLING` EmergencyStop |
//! | stuck axis | `--stuck AXIS:AT:LEN` | `STUCK_AXIS` after 100 equal values: EmergencyStop |
//! | spike | `--spike AXIS:AT:VALUE` | at full scale `SATURATED` (SlowDown); smaller: a residual |
//! | delay | `--delay AT:MS` | past the stale deadline `STALE_INPUT` EmergencyStop; a time gap on resume |
//! | jitter | `--jitter-ms J` | nothing while J stays under the stale deadline and the gap limit |
//! | duplicate | `--duplicate AT` | the copy is rejected, `TIME_ORDER` (Warning) |
//! | reorder | `--reorder AT` | the late one is rejected, `TIME_ORDER`, and a `SEQUENCE_GAP` |
//! | stop mid-stream | `--stop-after N` | `STALE_INPUT` EmergencyStop after the deadline |
//! | die | `--die-after N` | as stop; the dead node's resources are removed at the next start |

use tipguard_wire::AXES;
use tipguard_wire::ImuSample;

/// The faults to inject, parsed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// Probability of dropping each sample.
    pub drop_rate: f64,
    /// `(at, len)` bursts of dropped samples.
    pub drop_bursts: Vec<(usize, usize)>,
    /// `(at, len)` runs of NaN samples.
    pub nans: Vec<(usize, usize)>,
    /// `(axis, at, len)` stuck axes.
    pub stuck: Vec<(usize, usize, usize)>,
    /// `(axis, at, value)` spikes.
    pub spikes: Vec<(usize, usize, f32)>,
    /// `(at, ns)` pauses.
    pub delays: Vec<(usize, u64)>,
    /// Largest jitter (ns).
    pub jitter_ns: u64,
    /// Samples sent twice.
    pub duplicates: Vec<usize>,
    /// Samples sent after their successor.
    pub reorders: Vec<usize>,
    /// Stop after this many emissions.
    pub stop_after: Option<usize>,
    /// Die after this many emissions.
    pub die_after: Option<usize>,
    /// Seed of the random faults.
    pub seed: u64,
}

/// One sample to publish `at_ns` after the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Emission {
    /// Send time after the start (ns).
    pub at_ns: u64,
    /// The sample (the trial's stamp; `seq` = index in the trial).
    pub sample: ImuSample,
}

/// How the replay ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// After the last sample.
    Finish,
    /// Silent after `--stop-after`.
    Stop,
    /// `abort()` after `--die-after`.
    Die,
}

/// The whole replay, decided before the first sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// In send order.
    pub emissions: Vec<Emission>,
    /// What happens after them.
    pub end: End,
    /// Samples dropped.
    pub dropped: usize,
}

/// xorshift64*: small, seeded, the same stream everywhere.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The emissions of a trial (`stamps_ns`, `samples` of equal length) under `faults`, paced at
/// `speed` times real time (0: all at once).
pub fn plan(stamps_ns: &[u64], samples: &[[f32; AXES]], faults: &Faults, speed: f64) -> Plan {
    let mut rng = Rng(faults.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let t0 = stamps_ns.first().copied().unwrap_or(0);
    let within = |ranges: &[(usize, usize)], i: usize| {
        ranges
            .iter()
            .any(|&(at, len)| (at..at.saturating_add(len)).contains(&i))
    };
    let mut emissions = Vec::with_capacity(samples.len());
    let mut dropped = 0;
    let mut shift_ns = 0u64;
    for (i, (&stamp, raw)) in stamps_ns.iter().zip(samples).enumerate() {
        for &(at, ns) in &faults.delays {
            if at == i {
                shift_ns += ns;
            }
        }
        let random_drop = faults.drop_rate > 0.0 && rng.unit() < faults.drop_rate;
        let jitter = if faults.jitter_ns > 0 {
            (rng.unit() * faults.jitter_ns as f64) as u64
        } else {
            0
        };
        if random_drop || within(&faults.drop_bursts, i) {
            dropped += 1;
            continue;
        }
        let mut values = *raw;
        for &(axis, at, len) in &faults.stuck {
            if (at..at.saturating_add(len)).contains(&i) {
                values[axis] = samples[at.min(samples.len() - 1)][axis];
            }
        }
        for &(axis, at, value) in &faults.spikes {
            if at == i {
                values[axis] += value;
            }
        }
        if within(&faults.nans, i) {
            values = [f32::NAN; AXES];
        }
        let paced = if speed > 0.0 {
            ((stamp - t0) as f64 / speed) as u64
        } else {
            0
        };
        let emission = Emission {
            at_ns: paced + shift_ns + jitter,
            sample: ImuSample {
                seq: i as u64,
                stamp_ns: stamp,
                values,
            },
        };
        emissions.push(emission);
        if faults.duplicates.contains(&i) {
            emissions.push(emission);
        }
    }
    // Reorder by sample index: the emission of sample AT goes after that of AT + 1.
    for &at in &faults.reorders {
        let pos = emissions.iter().position(|e| e.sample.seq == at as u64);
        if let Some(p) = pos
            && p + 1 < emissions.len()
        {
            let (a, b) = (emissions[p], emissions[p + 1]);
            emissions[p] = Emission {
                at_ns: a.at_ns,
                ..b
            };
            emissions[p + 1] = Emission {
                at_ns: b.at_ns,
                ..a
            };
        }
    }
    let mut end = End::Finish;
    let cut = match (faults.stop_after, faults.die_after) {
        (Some(s), Some(d)) if d <= s => Some((d, End::Die)),
        (Some(s), _) => Some((s, End::Stop)),
        (None, Some(d)) => Some((d, End::Die)),
        (None, None) => None,
    };
    if let Some((n, kind)) = cut
        && n < emissions.len()
    {
        emissions.truncate(n);
        end = kind;
    }
    Plan {
        emissions,
        end,
        dropped,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn trial(n: usize) -> (Vec<u64>, Vec<[f32; AXES]>) {
        let stamps = (0..n as u64).map(|i| 1_000 * MS + i * 10 * MS).collect();
        let samples = (0..n)
            .map(|i| [i as f32, 0.0, 9.81, 0.0, 0.0, 0.01])
            .collect();
        (stamps, samples)
    }

    fn seqs(plan: &Plan) -> Vec<u64> {
        plan.emissions.iter().map(|e| e.sample.seq).collect()
    }

    #[test]
    fn without_faults_every_sample_goes_at_its_pace() {
        let (t, s) = trial(5);
        let p = plan(&t, &s, &Faults::default(), 2.0);
        assert_eq!(seqs(&p), [0, 1, 2, 3, 4]);
        assert_eq!(p.emissions[4].at_ns, 20 * MS, "40 ms of trial at 2x");
        assert_eq!(
            p.emissions[4].sample.stamp_ns, t[4],
            "stamps are the trial's"
        );
        assert_eq!(p.end, End::Finish);
        assert!(
            plan(&t, &s, &Faults::default(), 0.0)
                .emissions
                .iter()
                .all(|e| e.at_ns == 0)
        );
    }

    #[test]
    fn drops_leave_sequence_gaps() {
        let (t, s) = trial(10);
        let f = Faults {
            drop_bursts: vec![(3, 2)],
            ..Faults::default()
        };
        let p = plan(&t, &s, &f, 1.0);
        assert_eq!(seqs(&p), [0, 1, 2, 5, 6, 7, 8, 9]);
        assert_eq!(p.dropped, 2);
        let rate = Faults {
            drop_rate: 0.5,
            seed: 7,
            ..Faults::default()
        };
        let (t, s) = trial(1000);
        let p = plan(&t, &s, &rate, 1.0);
        assert!((400..600).contains(&p.dropped), "{}", p.dropped);
        assert_eq!(p, plan(&t, &s, &rate, 1.0), "seeded: the same plan");
    }

    #[test]
    fn value_faults_change_only_their_samples() {
        let (t, s) = trial(10);
        let f = Faults {
            nans: vec![(2, 2)],
            stuck: vec![(0, 5, 3)],
            spikes: vec![(3, 9, 4.0)],
            ..Faults::default()
        };
        let p = plan(&t, &s, &f, 1.0);
        let v = |i: usize| p.emissions[i].sample.values;
        assert!(v(1).iter().all(|x| x.is_finite()));
        assert!(v(2).iter().chain(&v(3)).all(|x| x.is_nan()));
        assert_eq!([v(5)[0], v(6)[0], v(7)[0], v(8)[0]], [5.0, 5.0, 5.0, 8.0]);
        assert_eq!(v(9)[3], 4.0);
    }

    #[test]
    fn delay_shifts_later_samples_and_jitter_does_not_accumulate() {
        let (t, s) = trial(5);
        let f = Faults {
            delays: vec![(2, 500 * MS)],
            ..Faults::default()
        };
        let p = plan(&t, &s, &f, 1.0);
        assert_eq!(p.emissions[1].at_ns, 10 * MS);
        assert_eq!(p.emissions[2].at_ns, 520 * MS);
        assert_eq!(p.emissions[4].at_ns, 540 * MS);
        let j = Faults {
            jitter_ns: 5 * MS,
            ..Faults::default()
        };
        let p = plan(&t, &s, &j, 1.0);
        for (i, e) in p.emissions.iter().enumerate() {
            let paced = i as u64 * 10 * MS;
            assert!((paced..paced + 5 * MS).contains(&e.at_ns));
        }
    }

    #[test]
    fn duplicates_reorders_stops_and_deaths() {
        let (t, s) = trial(6);
        let f = Faults {
            duplicates: vec![1],
            reorders: vec![3],
            ..Faults::default()
        };
        assert_eq!(seqs(&plan(&t, &s, &f, 1.0)), [0, 1, 1, 2, 4, 3, 5]);
        let stop = Faults {
            stop_after: Some(4),
            ..Faults::default()
        };
        let p = plan(&t, &s, &stop, 1.0);
        assert_eq!((p.emissions.len(), p.end), (4, End::Stop));
        let die = Faults {
            stop_after: Some(4),
            die_after: Some(2),
            ..Faults::default()
        };
        let p = plan(&t, &s, &die, 1.0);
        assert_eq!((p.emissions.len(), p.end), (2, End::Die));
    }
}
