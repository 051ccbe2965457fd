//! The in-memory trial: stamps, IMU samples, optional labels and ground truth, metadata.

use crate::label::Label;
use crate::meta::TrialMeta;
use crate::rate::SampleRate;

/// One IMU sample in the project-wide order `[ax, ay, az, gx, gy, gz]`.
///
/// Accelerometer: specific force in m/s^2, body frame (x forward, y left, z up; +9.81 on z
/// when level and at rest). Gyro: body rates in rad/s.
pub type ImuVector = [f32; 6];

/// Number of values in an [`ImuVector`].
pub const IMU_AXES: usize = 6;

/// Column names of the six IMU axes in the project's trial format, in [`ImuVector`] order.
pub const IMU_AXIS_NAMES: [&str; IMU_AXES] = ["ax", "ay", "az", "gx", "gy", "gz"];

/// Index of accelerometer x (m/s^2) in an [`ImuVector`].
pub const AX: usize = 0;
/// Index of accelerometer y (m/s^2) in an [`ImuVector`].
pub const AY: usize = 1;
/// Index of accelerometer z (m/s^2) in an [`ImuVector`].
pub const AZ: usize = 2;
/// Index of gyro x (rad/s) in an [`ImuVector`].
pub const GX: usize = 3;
/// Index of gyro y (rad/s) in an [`ImuVector`].
pub const GY: usize = 4;
/// Index of gyro z (rad/s) in an [`ImuVector`].
pub const GZ: usize = 5;

/// Ground truth for one sample, as only a simulator (or a motion-capture rig) can give it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundTruth {
    /// Roll of the body about its x axis, in rad (ZYX Euler angles; positive = left side up).
    pub roll_rad: f32,
    /// Pitch of the body about its y axis, in rad (ZYX Euler angles; positive = nose down).
    pub pitch_rad: f32,
    /// Smallest angle between the gravity vector through the centre of mass and the tip-over
    /// axes of the support polygon, in rad; zero or negative means the rover is tipping.
    /// Typically 0.6 to 1.0 rad on flat ground for an AsguardIV-class rover.
    pub stability_margin_rad: f32,
    /// Longitudinal slip ratio, dimensionless, in [-1, 1]: 0 when the rover follows its
    /// wheels, 1 when the wheels spin and the rover stands still (or slides against them),
    /// negative when the body outruns its wheels (skid).
    pub slip_ratio: f32,
}

impl GroundTruth {
    /// Angle between the body z axis and the world's up direction, in rad (0 when level,
    /// pi/2 on the side, pi upside down).
    pub fn tilt_rad(&self) -> f32 {
        let c = self.roll_rad.cos() * self.pitch_rad.cos();
        c.clamp(-1.0, 1.0).acos()
    }
}

/// Why a set of vectors does not make a valid [`Trial`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrialError {
    /// A trial needs two samples at least, so that it has a sample rate.
    #[error("a trial needs at least {min} samples, found {found}")]
    TooFewSamples {
        /// Minimum sample count (2).
        min: usize,
        /// Samples given.
        found: usize,
    },
    /// A per-sample vector does not have one entry per stamp.
    #[error("{what} has {found} entries but there are {expected} stamps")]
    LengthMismatch {
        /// Which vector: `samples`, `labels` or `truth`.
        what: &'static str,
        /// Number of stamps.
        expected: usize,
        /// Number of entries found.
        found: usize,
    },
    /// Stamps must strictly increase.
    #[error("stamp {index} is {found_ns} ns, not after the previous stamp {previous_ns} ns")]
    TimeNotIncreasing {
        /// Index of the offending sample.
        index: usize,
        /// The stamp before it, in ns.
        previous_ns: u64,
        /// The offending stamp, in ns.
        found_ns: u64,
    },
    /// A value is NaN or infinite.
    #[error("sample {index}: {field} is {value}, not a finite number")]
    NonFinite {
        /// Index of the offending sample.
        index: usize,
        /// Which field (`ax` .. `gz`, `roll`, `pitch`, `stability_margin`, `slip_ratio`).
        field: &'static str,
        /// The value found.
        value: f32,
    },
}

/// A recorded or simulated run: monotonic stamps, one IMU vector per stamp, optional labels
/// and ground truth, and the sidecar metadata.
///
/// Invariants, checked by [`Trial::new`] and kept by every constructor: at least two samples,
/// stamps strictly increasing, every per-sample vector as long as the stamps, every value
/// finite.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    pub(crate) meta: TrialMeta,
    pub(crate) stamps_ns: Vec<u64>,
    pub(crate) samples: Vec<ImuVector>,
    pub(crate) labels: Option<Vec<Label>>,
    pub(crate) truth: Option<Vec<GroundTruth>>,
}

impl Trial {
    /// Builds a trial, checking the invariants listed on [`Trial`].
    pub fn new(
        meta: TrialMeta,
        stamps_ns: Vec<u64>,
        samples: Vec<ImuVector>,
        labels: Option<Vec<Label>>,
        truth: Option<Vec<GroundTruth>>,
    ) -> Result<Self, TrialError> {
        let n = stamps_ns.len();
        if n < 2 {
            return Err(TrialError::TooFewSamples { min: 2, found: n });
        }
        let check_len = |what, found| {
            if found == n {
                Ok(())
            } else {
                Err(TrialError::LengthMismatch {
                    what,
                    expected: n,
                    found,
                })
            }
        };
        check_len("samples", samples.len())?;
        if let Some(l) = &labels {
            check_len("labels", l.len())?;
        }
        if let Some(t) = &truth {
            check_len("truth", t.len())?;
        }
        for (index, w) in stamps_ns.windows(2).enumerate() {
            if w[1] <= w[0] {
                return Err(TrialError::TimeNotIncreasing {
                    index: index + 1,
                    previous_ns: w[0],
                    found_ns: w[1],
                });
            }
        }
        for (index, s) in samples.iter().enumerate() {
            for (axis, v) in s.iter().enumerate() {
                if !v.is_finite() {
                    return Err(TrialError::NonFinite {
                        index,
                        field: IMU_AXIS_NAMES[axis],
                        value: *v,
                    });
                }
            }
        }
        if let Some(truth) = &truth {
            for (index, g) in truth.iter().enumerate() {
                let fields = [
                    ("roll", g.roll_rad),
                    ("pitch", g.pitch_rad),
                    ("stability_margin", g.stability_margin_rad),
                    ("slip_ratio", g.slip_ratio),
                ];
                for (field, value) in fields {
                    if !value.is_finite() {
                        return Err(TrialError::NonFinite {
                            index,
                            field,
                            value,
                        });
                    }
                }
            }
        }
        Ok(Trial {
            meta,
            stamps_ns,
            samples,
            labels,
            truth,
        })
    }

    /// The sidecar metadata.
    pub fn meta(&self) -> &TrialMeta {
        &self.meta
    }

    /// The sidecar metadata, to amend (the name, the notes) before writing.
    pub fn meta_mut(&mut self) -> &mut TrialMeta {
        &mut self.meta
    }

    /// Sample stamps in ns, strictly increasing (the file's `t` column times 1e9).
    pub fn stamps_ns(&self) -> &[u64] {
        &self.stamps_ns
    }

    /// Each sample's time since the first, in s (a figure's time axis).
    pub fn elapsed_s(&self) -> Vec<f64> {
        let t0 = self.stamps_ns.first().copied().unwrap_or(0);
        self.stamps_ns
            .iter()
            .map(|&s| (s - t0) as f64 * 1e-9)
            .collect()
    }

    /// IMU samples in `[ax, ay, az, gx, gy, gz]` order, one per stamp.
    pub fn samples(&self) -> &[ImuVector] {
        &self.samples
    }

    /// Labels, one per stamp, if the trial is annotated.
    pub fn labels(&self) -> Option<&[Label]> {
        self.labels.as_deref()
    }

    /// Ground truth, one per stamp, if the trial has it (simulated trials do).
    pub fn truth(&self) -> Option<&[GroundTruth]> {
        self.truth.as_deref()
    }

    /// Number of samples (at least 2).
    pub fn len(&self) -> usize {
        self.stamps_ns.len()
    }

    /// Always false: a trial has two samples at least. Present for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.stamps_ns.is_empty()
    }

    /// Duration from the first to the last stamp, in ns.
    pub fn duration_ns(&self) -> u64 {
        self.stamps_ns[self.stamps_ns.len() - 1] - self.stamps_ns[0]
    }

    /// The sample rate detected from the stamps (median interval; see [`SampleRate`]).
    pub fn sample_rate(&self) -> SampleRate {
        SampleRate::detect(&self.stamps_ns).expect("a trial has two strictly increasing stamps")
    }

    /// The samples `range` of the trial as a trial of its own, same metadata, stamps kept as
    /// they are (not shifted to 0). Fails if the range holds fewer than two samples or
    /// reaches past the end.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Result<Trial, TrialError> {
        let n = self.len();
        if range.start > range.end || range.end > n {
            return Err(TrialError::LengthMismatch {
                what: "slice range",
                expected: n,
                found: range.end,
            });
        }
        Trial::new(
            self.meta.clone(),
            self.stamps_ns[range.clone()].to_vec(),
            self.samples[range.clone()].to_vec(),
            self.labels.as_ref().map(|l| l[range.clone()].to_vec()),
            self.truth.as_ref().map(|t| t[range].to_vec()),
        )
    }

    /// Takes the trial apart into (meta, stamps, samples, labels, truth).
    #[allow(clippy::type_complexity)] // a plain destructuring; a struct for it would add nothing
    pub fn into_parts(
        self,
    ) -> (
        TrialMeta,
        Vec<u64>,
        Vec<ImuVector>,
        Option<Vec<Label>>,
        Option<Vec<GroundTruth>>,
    ) {
        (
            self.meta,
            self.stamps_ns,
            self.samples,
            self.labels,
            self.truth,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> TrialMeta {
        TrialMeta::named("t")
    }

    #[test]
    fn new_accepts_a_valid_trial() {
        let t = Trial::new(meta(), vec![0, 10], vec![[0.0; 6]; 2], None, None).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t.duration_ns(), 10);
    }

    #[test]
    fn new_rejects_a_single_sample() {
        let e = Trial::new(meta(), vec![0], vec![[0.0; 6]], None, None).unwrap_err();
        assert_eq!(e, TrialError::TooFewSamples { min: 2, found: 1 });
    }

    #[test]
    fn new_rejects_mismatched_lengths() {
        let e = Trial::new(
            meta(),
            vec![0, 1],
            vec![[0.0; 6]; 2],
            Some(vec![Label::Normal]),
            None,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            TrialError::LengthMismatch {
                what: "labels",
                expected: 2,
                found: 1
            }
        ));
    }

    #[test]
    fn new_rejects_duplicated_stamps() {
        let e = Trial::new(meta(), vec![0, 5, 5], vec![[0.0; 6]; 3], None, None).unwrap_err();
        assert!(matches!(e, TrialError::TimeNotIncreasing { index: 2, .. }));
    }

    #[test]
    fn new_rejects_nan_in_samples_and_truth() {
        let mut s = vec![[0.0; 6]; 2];
        s[1][GY] = f32::NAN;
        let e = Trial::new(meta(), vec![0, 1], s, None, None).unwrap_err();
        assert!(matches!(
            e,
            TrialError::NonFinite {
                index: 1,
                field: "gy",
                ..
            }
        ));
        let g = GroundTruth {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            stability_margin_rad: f32::INFINITY,
            slip_ratio: 0.0,
        };
        let e = Trial::new(
            meta(),
            vec![0, 1],
            vec![[0.0; 6]; 2],
            None,
            Some(vec![g; 2]),
        )
        .unwrap_err();
        assert!(matches!(
            e,
            TrialError::NonFinite {
                index: 0,
                field: "stability_margin",
                ..
            }
        ));
    }

    #[test]
    fn slice_keeps_stamps_and_checks_its_range() {
        let t = Trial::new(
            meta(),
            vec![0, 10, 20, 30],
            vec![[1.0; 6], [2.0; 6], [3.0; 6], [4.0; 6]],
            Some(vec![Label::Normal, Label::Slip, Label::Slip, Label::Normal]),
            None,
        )
        .unwrap();
        let s = t.slice(1..3).unwrap();
        assert_eq!(s.stamps_ns(), &[10, 20]);
        assert_eq!(s.samples()[1], [3.0; 6]);
        assert_eq!(s.labels(), Some(&[Label::Slip, Label::Slip][..]));
        assert!(matches!(
            t.slice(2..3),
            Err(TrialError::TooFewSamples { .. })
        ));
        assert!(matches!(
            t.slice(2..9),
            Err(TrialError::LengthMismatch { .. })
        ));
    }

    #[test]
    fn tilt_is_zero_level_and_right_angle_on_the_side() {
        let mut g = GroundTruth {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            stability_margin_rad: 0.5,
            slip_ratio: 0.0,
        };
        assert!(g.tilt_rad().abs() < 1e-6);
        g.roll_rad = std::f32::consts::FRAC_PI_2;
        assert!((g.tilt_rad() - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
    }
}
