//! The rover's tip angles and centre of mass measured on a tilt table, from the rover's own IMU
//! recordings (and its track and wheelbase, measured with a tape).
//!
//! The test (deploy/GEOMETRY.md gives the procedure): the rover stands braked on a table that
//! tilts slowly (at most 1 deg/s near the tip angle) until the wheels on the high side lift
//! and a strap catches the rover, once toward each side it may tip, with the black box
//! recording. Until the wheels lift, the rover turns with the table at the table's slow rate;
//! once its centre of mass passes over the low wheels, it turns faster and faster. The tip
//! angle is the rover's tilt, as its own IMU reads it, at the last moment it still turned with
//! the table ([`lift_angle`]). Read by the IMU the guard itself judges by, an error of the
//! IMU's mounting falls out: the guard compares the same reading with the same angle.
//!
//! Two opposite tip angles give the centre of mass's height and its offset along that axis,
//! for the track or wheelbase measured with a tape ([`fit_geometry`]):
//! `tan(left) = (T/2 - y)/h` and `tan(right) = (T/2 + y)/h`, so `h = T/(tan(left) + tan(right))`.

use std::fmt;

use serde::{Deserialize, Serialize};
use thiserror::Error;
use tipguard_policies::{ImuMount, TipAngles};

/// Which way a rover tips on the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TipDirection {
    /// Over the left wheels (left side down, a negative roll).
    Left,
    /// Over the right wheels (right side down, a positive roll).
    Right,
    /// Over the front axle (nose down, a positive pitch).
    Forward,
    /// Over the rear axle (nose up, a negative pitch).
    Backward,
}

impl TipDirection {
    /// All four, in the order of [`TipAngles`]' fields.
    pub const ALL: [TipDirection; 4] = [
        TipDirection::Left,
        TipDirection::Right,
        TipDirection::Forward,
        TipDirection::Backward,
    ];

    /// Its name: `left`, `right`, `forward`, `backward`.
    pub fn name(self) -> &'static str {
        match self {
            TipDirection::Left => "left",
            TipDirection::Right => "right",
            TipDirection::Forward => "forward",
            TipDirection::Backward => "backward",
        }
    }

    /// The body axis the rover turns about (0: x, 1: y) and the sign of a turn toward this
    /// side: a positive roll is right side down, a positive pitch nose down.
    fn axis_sign(self) -> (usize, f64) {
        match self {
            TipDirection::Right => (0, 1.0),
            TipDirection::Left => (0, -1.0),
            TipDirection::Forward => (1, 1.0),
            TipDirection::Backward => (1, -1.0),
        }
    }

    /// This direction's angle of `angles`.
    pub fn of(self, angles: &TipAngles) -> f64 {
        match self {
            TipDirection::Left => angles.left_rad,
            TipDirection::Right => angles.right_rad,
            TipDirection::Forward => angles.forward_rad,
            TipDirection::Backward => angles.backward_rad,
        }
    }
}

impl fmt::Display for TipDirection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A recording that is not a usable tilt-table test, or tests that give no geometry. Each
/// names the recording and what it lacks.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MeasureError {
    /// Too short, or stamps that do not rise.
    #[error(
        "{name}: {samples} samples over {seconds:.1} s: a tilt test needs at least \
         {MIN_BEFORE_FALL_S} s of slow tilt before the fall, at a steady sample rate with \
         rising stamps"
    )]
    TooShort {
        /// The recording.
        name: String,
        /// Its samples.
        samples: usize,
        /// Its length, in s.
        seconds: f64,
    },
    /// A sample that is not a number.
    #[error("{name}: sample {index} is not finite: the recording is damaged")]
    NotFinite {
        /// The recording.
        name: String,
        /// The sample's index.
        index: usize,
    },
    /// No moment where the rover turned clearly faster than the table.
    #[error(
        "{name}: no wheel lift: the rover never turned clearly faster than the table (the \
         fastest turn was {peak_deg_s:.2} deg/s against the table's {table_deg_s:.2} deg/s); \
         record until the strap catches the rover"
    )]
    NoLift {
        /// The recording.
        name: String,
        /// The fastest turn toward any side, in deg/s.
        peak_deg_s: f64,
        /// The table's rate before it, in deg/s.
        table_deg_s: f64,
    },
    /// The table turned too fast for a static angle, or not at all.
    #[error(
        "{name}: before the lift the rover turned at {table_deg_s:.2} deg/s: a static tip \
         angle needs a table that tilts steadily at {MIN_TABLE_DEG_S} to {MAX_TABLE_DEG_S} \
         deg/s near it"
    )]
    TableRate {
        /// The recording.
        name: String,
        /// The rate measured, in deg/s.
        table_deg_s: f64,
    },
    /// The lift came at a tilt no rover tips at.
    #[error(
        "{name}: the lift came at {tilt_deg:.1} deg toward {direction}: a tilt test tips \
         between {MIN_TIP_DEG} and {MAX_TIP_DEG} deg (is the profile's IMU mounting, \
         `imu_rotation_rpy_deg`, right?)"
    )]
    ImplausibleAngle {
        /// The recording.
        name: String,
        /// The side it tipped toward.
        direction: TipDirection,
        /// The tilt found, in deg.
        tilt_deg: f64,
    },
    /// Tests toward one side without the opposite one.
    #[error(
        "a tilt test toward {have} needs one toward {missing} too: the centre of mass's \
         height and its offset along that axis take both"
    )]
    Unpaired {
        /// The side tested.
        have: TipDirection,
        /// The side missing.
        missing: TipDirection,
    },
    /// No tests at all.
    #[error("no tilt tests: give at least a left and a right one, or a forward and a backward one")]
    NoTests,
    /// More than one fall in one recording.
    #[error(
        "{name}: more than one fall (the rover turned fast twice, {first_s:.1} s and {second_s:.1} \
         s in): record each tilt test on its own, from the level table to one fall"
    )]
    TwoFalls {
        /// The recording.
        name: String,
        /// The earlier fast turn, s from the first sample.
        first_s: f64,
        /// The later one.
        second_s: f64,
    },
    /// An accelerometer bias that is not a standard deviation.
    #[error("an accelerometer bias of {value} m/s^2: it must be a finite number, at least 0")]
    Bias {
        /// What was given.
        value: f64,
    },
}

/// The least the table may turn, in deg/s, before the lift: a table that stands still gives no
/// lift to time.
pub const MIN_TABLE_DEG_S: f64 = 0.05;
/// The most, in deg/s: faster, the rover's own inertia carries it past the static angle.
pub const MAX_TABLE_DEG_S: f64 = 1.0;
/// A tip angle below this, in degrees, is not a rover's on a table.
pub const MIN_TIP_DEG: f64 = 5.0;
/// Nor above this.
pub const MAX_TIP_DEG: f64 = 80.0;
/// The recording needs this much slow tilt before the fall, in s.
pub const MIN_BEFORE_FALL_S: f64 = 8.0;
/// The table's rate is judged over this long, ending this far before the fall's fastest
/// moment, in s (the fall from the lift to its fastest moment takes about a second).
const BASELINE_S: f64 = 5.0;
const BASELINE_GAP_S: f64 = 3.0;
/// The tilt at the lift is carried from the readings over this long before it, in s.
const LINE_S: f64 = 2.0;

/// One tilt test's tip angle, as the IMU read it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LiftAngle {
    /// The recording.
    pub name: String,
    /// The side it tipped toward (the way it fell).
    pub direction: TipDirection,
    /// The tilt toward that side at the lift, in rad.
    pub angle_rad: f64,
    /// Its standard uncertainty, in rad: the line's, the lift's timing and the
    /// accelerometer's turn-on bias together.
    pub sigma_rad: f64,
    /// The lift's time from the recording's first sample, in s.
    pub at_s: f64,
    /// The table's rate before it, in rad/s.
    pub table_radps: f64,
}

/// Finds the tip angle in one tilt-table test: `stamps_ns` and `samples` (`[ax, ay, az, gx,
/// gy, gz]` in the sensor frame, m/s^2 and rad/s) as the IMU recorded them, `mount` the IMU's
/// mounting rotation (the profile's), `accel_bias_mps2` the accelerometer's turn-on bias
/// (one standard deviation; it moves every tilt reading between power-ups, by bias / g rad).
///
/// The fall is the fastest turn about the body's x or y axis; its sign says the side. The
/// table's rate is the median turn rate over 5 s ending 3 s before the fall, its noise their
/// spread. Counting back from the fall, the rate stays clearly above the table's (six spreads,
/// a fifth of the table's rate or 0.5 deg/s, whichever is largest) from a first sample on;
/// before that, the last sample whose rate was within one spread of the table's turned with
/// it. The lift is taken midway between the two, with the table's travel between them as a
/// uniform uncertainty, and the tilt there is the accelerometer's tilt over the 2 s before
/// them carried along the table's rate.
///
/// # Errors
/// [`MeasureError`] naming `name` and what the recording lacks.
pub fn lift_angle(
    name: &str,
    stamps_ns: &[u64],
    samples: &[[f32; 6]],
    mount: &ImuMount,
    accel_bias_mps2: f64,
) -> Result<LiftAngle, MeasureError> {
    if !(accel_bias_mps2.is_finite() && accel_bias_mps2 >= 0.0) {
        return Err(MeasureError::Bias {
            value: accel_bias_mps2,
        });
    }
    let n = samples.len().min(stamps_ns.len());
    let seconds = match (stamps_ns.first(), stamps_ns.get(n.wrapping_sub(1))) {
        (Some(&a), Some(&b)) if n > 1 => b.saturating_sub(a) as f64 * 1e-9,
        _ => 0.0,
    };
    let too_short = || MeasureError::TooShort {
        name: name.to_owned(),
        samples: n,
        seconds,
    };
    if n < 2 || stamps_ns.windows(2).any(|w| w[1] <= w[0]) {
        return Err(too_short());
    }
    let dt = seconds / (n - 1) as f64;
    if let Some(index) = samples[..n]
        .iter()
        .position(|s| s.iter().any(|x| !x.is_finite()))
    {
        return Err(MeasureError::NotFinite {
            name: name.to_owned(),
            index,
        });
    }
    let t: Vec<f64> = stamps_ns[..n]
        .iter()
        .map(|&s| (s - stamps_ns[0]) as f64 * 1e-9)
        .collect();
    // Body frame: roll (+ right side down) and pitch (+ nose down) from the accelerometer, as
    // the tilt guard reads them, and the turn rates about x and y.
    let mut roll_pitch = Vec::with_capacity(n);
    let mut rates = Vec::with_capacity(n);
    for s in &samples[..n] {
        let f = mount.to_body([s[0], s[1], s[2]]);
        let w = mount.to_body([s[3], s[4], s[5]]);
        roll_pitch.push([f[1].atan2(f[2]), (-f[0]).atan2(f[2])]);
        rates.push([w[0], w[1]]);
    }
    // The fall: the fastest turn about x or y.
    let (peak, axis) = (0..n)
        .flat_map(|i| [(i, 0usize), (i, 1usize)])
        .max_by(|a, b| rates[a.0][a.1].abs().total_cmp(&rates[b.0][b.1].abs()))
        .unwrap_or((0, 0));
    let sign = rates[peak][axis].signum();
    let direction = *TipDirection::ALL
        .iter()
        .find(|d| d.axis_sign() == (axis, sign))
        .unwrap_or(&TipDirection::Right);
    let toward = |i: usize| sign * roll_pitch[i][axis];
    let rate = |i: usize| sign * rates[i][axis];
    if t[peak] < MIN_BEFORE_FALL_S {
        return Err(too_short());
    }
    let index_at = |s: f64| t.partition_point(|&x| x < s);
    let base_end = index_at(t[peak] - BASELINE_GAP_S);
    let base_start = index_at(t[peak] - BASELINE_GAP_S - BASELINE_S);
    let mut base: Vec<f64> = (base_start..base_end).map(rate).collect();
    let table = median(&mut base);
    let mut spread: Vec<f64> = base.iter().map(|r| (r - table).abs()).collect();
    let noise = (1.4826 * median(&mut spread)).max(1e-4);
    let table_deg_s = table.to_degrees();
    if !(MIN_TABLE_DEG_S..=MAX_TABLE_DEG_S).contains(&table_deg_s) {
        return Err(MeasureError::TableRate {
            name: name.to_owned(),
            table_deg_s,
        });
    }
    let clear = (6.0 * noise).max(0.2 * table).max(0.5f64.to_radians());
    // Back from the fall: the first sample of the run of clearly faster turning that ends in
    // the fall, then the last sample before it that turned with the table.
    let mut first_fast = peak;
    while first_fast > base_end && rate(first_fast - 1) - table > clear {
        first_fast -= 1;
    }
    if rate(peak) - table <= clear {
        return Err(MeasureError::NoLift {
            name: name.to_owned(),
            peak_deg_s: rate(peak).to_degrees(),
            table_deg_s,
        });
    }
    let mut lift = first_fast;
    while lift > base_end && rate(lift) - table > noise {
        lift -= 1;
    }
    // One fall a recording: a turn about either axis at half the fall's rate or more, before
    // it (and more than 0.5 s before its start) or more than 2 s after its fastest moment (a
    // caught rover's swing), is another fall or a table tilted by hand, not a tilt test.
    let fall_rate = rate(peak).abs();
    let quiet_from = index_at(t[first_fast] - 0.5);
    let quiet_after = index_at(t[peak] + 2.0);
    if let Some(other) = (0..quiet_from)
        .chain(quiet_after..n)
        .find(|&i| rates[i][0].abs().max(rates[i][1].abs()) >= 0.5 * fall_rate)
    {
        let (a, b) = if other < peak {
            (t[other], t[peak])
        } else {
            (t[peak], t[other])
        };
        return Err(MeasureError::TwoFalls {
            name: name.to_owned(),
            first_s: a,
            second_s: b,
        });
    }
    // The lift lies between the last sample that turned with the table and the first that
    // turned clearly faster (a rover's tyres and contacts give a little before it tips): the
    // middle of the two, the tilt there carried from the 2 s before them along the table's
    // rate, with the interval as a uniform uncertainty.
    let line_start = index_at(t[lift] - LINE_S).min(lift.saturating_sub(2));
    // The tilt is carried along the rate the gyro measured over those 2 s, not the table's
    // rate judged earlier: a table that slowed (an operator easing off, a winch under load)
    // would otherwise read high.
    let mut near: Vec<f64> = (line_start..=lift).map(rate).collect();
    let near_rate = median(&mut near);
    let at = 0.5 * (t[lift] + t[first_fast]);
    let (angle, line_sigma) = ramp_at(&t[line_start..=lift], line_start, at, near_rate, &toward);
    let tilt_deg = angle.to_degrees();
    if !(MIN_TIP_DEG..=MAX_TIP_DEG).contains(&tilt_deg) {
        return Err(MeasureError::ImplausibleAngle {
            name: name.to_owned(),
            direction,
            tilt_deg,
        });
    }
    let timing = near_rate * (t[first_fast] - t[lift]).max(dt) / 12f64.sqrt();
    let bias = accel_bias_mps2 / tipguard_policies::STANDARD_GRAVITY_MPS2;
    Ok(LiftAngle {
        name: name.to_owned(),
        direction,
        angle_rad: angle,
        sigma_rad: (line_sigma * line_sigma + timing * timing + bias * bias).sqrt(),
        at_s: at,
        table_radps: table,
    })
}

/// The median of `xs` (reordered), 0 for none.
fn median(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    xs.sort_by(f64::total_cmp);
    let m = xs.len() / 2;
    if xs.len() % 2 == 1 {
        xs[m]
    } else {
        0.5 * (xs[m - 1] + xs[m])
    }
}

/// The tilt at `at` of a table that turns at `rate` (rad/s, the gyro's median), from the
/// readings `y(first + k)` at `t[k]`: the mean of each reading carried along the ramp to `at`,
/// and its standard error, with the readings' serial correlation taken into account (the
/// effective count of an AR(1) series, n (1 - r) / (1 + r)): a rover that rocks on its
/// contacts scatters its readings in runs, not one by one.
fn ramp_at(t: &[f64], first: usize, at: f64, rate: f64, y: &impl Fn(usize) -> f64) -> (f64, f64) {
    let carried: Vec<f64> = (0..t.len())
        .map(|k| y(first + k) + rate * (at - t[k]))
        .collect();
    let n = carried.len() as f64;
    let mean = carried.iter().sum::<f64>() / n;
    let dev: Vec<f64> = carried.iter().map(|c| c - mean).collect();
    let var = dev.iter().map(|d| d * d).sum::<f64>() / (n - 1.0).max(1.0);
    let lag1 = dev.windows(2).map(|w| w[0] * w[1]).sum::<f64>();
    let r = if var > 0.0 {
        (lag1 / ((n - 1.0).max(1.0) * var)).clamp(0.0, 0.99)
    } else {
        0.0
    };
    let effective = (n * (1.0 - r) / (1.0 + r)).max(1.0);
    (mean, (var / effective).sqrt())
}

/// One side's tip angle from all its tests: their mean, with the larger of the least certain
/// test's uncertainty and the tests' spread (their standard deviation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SideAngle {
    /// The side.
    pub direction: TipDirection,
    /// The tip angle, in rad.
    pub angle_rad: f64,
    /// Its standard uncertainty, in rad.
    pub sigma_rad: f64,
    /// How many tests it combines.
    pub tests: usize,
}

/// The centre of mass's height and its offset along one axis, from one pair of opposite tip
/// angles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PairFit {
    /// The height over the wheels' contact plane, in m, and its standard uncertainty.
    pub com_height_m: (f64, f64),
    /// The offset (+ left for the sideways pair, + forward for the fore-aft pair), in m, and
    /// its standard uncertainty.
    pub offset_m: (f64, f64),
}

/// What the tilt tests give the tilt guard.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeometryFit {
    /// Each side tested.
    pub sides: Vec<SideAngle>,
    /// From the left and right tests, if both were made.
    pub sideways: Option<PairFit>,
    /// From the forward and backward tests, if both were made.
    pub fore_aft: Option<PairFit>,
    /// The geometry the guard is to judge by (see [`fit_geometry`]).
    pub measured: MeasuredGeometry,
}

/// The centre of mass measured on a tilt table (`tipguard geometry`): in a profile's
/// `[measured_geometry]`, the tilt guard judges by it, instead of the centre of mass the
/// rover section's masses imply, and by each tip angle less `tip_angle_uncertainty_deg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasuredGeometry {
    /// Height over the wheels' contact plane, in m.
    pub com_height_m: f64,
    /// Ahead of the wheel rectangle's centre, in m.
    pub com_forward_m: f64,
    /// Left of the centre line, in m.
    pub com_left_m: f64,
    /// How uncertain the tip angles of this geometry are, in degrees: two standard
    /// uncertainties of the least certain side.
    pub tip_angle_uncertainty_deg: f64,
    /// Where the figures come from: the tests and the command.
    pub source: String,
    /// The track the centre of mass was fitted for, in m: the profile's `rover.track_m` at
    /// the measurement. A profile whose track has changed since is refused: measure again.
    pub track_m: f64,
    /// The wheelbase it was fitted for, in m (`rover.wheelbase_m` then).
    pub wheelbase_m: f64,
    /// The IMU's mounting the tilt was read with (`rover.imu_rotation_rpy_deg` then), deg.
    pub imu_rotation_rpy_deg: [f64; 3],
}

impl MeasuredGeometry {
    /// The tip angles of this geometry on a rover of `track_m` and `wheelbase_m`, before the
    /// uncertainty is taken off.
    pub fn tip_angles(&self, track_m: f64, wheelbase_m: f64) -> TipAngles {
        TipAngles::new(
            track_m,
            wheelbase_m,
            self.com_height_m,
            self.com_forward_m,
            self.com_left_m,
        )
    }
}

/// The rover a fit is made for: what its profile says before the measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TypedRover {
    /// The track, measured with a tape, in m.
    pub track_m: f64,
    /// The wheelbase, measured with a tape, in m.
    pub wheelbase_m: f64,
    /// The centre of mass the profile gives (height, forward, left), in m.
    pub com_m: [f64; 3],
    /// The IMU's mounting the tilt is read with, deg.
    pub imu_rotation_rpy_deg: [f64; 3],
}

impl TypedRover {
    /// What `profile` says: its lengths as written (0.6, not the f32's 0.6000000238418579),
    /// the centre of mass the guard judges by now ([`crate::RoverProfile::guard_com_m`]) and the
    /// IMU's mounting.
    pub fn of(profile: &crate::RoverProfile) -> TypedRover {
        let r = &profile.rover;
        let written = |x: f32| x.to_string().parse::<f64>().unwrap_or(f64::from(x));
        TypedRover {
            track_m: written(r.track_m),
            wheelbase_m: written(r.wheelbase_m),
            com_m: profile.guard_com_m(),
            imu_rotation_rpy_deg: r.imu_rotation_rpy_deg.map(f64::from),
        }
    }
}

/// The geometry from tilt tests, for the rover `typed` (its track and wheelbase measured with a
/// tape): each pair of opposite sides gives a height and an offset; the guard judges by the
/// higher of the two heights (the smaller tip angles: with one height for both pairs, the
/// formula then gives the other pair angles below those measured, never above), each pair's
/// offset; an axis without a pair keeps `typed`'s offset and the height is at least `typed`'s,
/// so that axis's angles never exceed the profile's. The uncertainty is two standard
/// uncertainties of the least certain side.
///
/// # Errors
/// [`MeasureError::NoTests`] without tests; [`MeasureError::Unpaired`] for a side tested
/// without its opposite.
pub fn fit_geometry(
    lifts: &[LiftAngle],
    typed: &TypedRover,
    source: String,
) -> Result<GeometryFit, MeasureError> {
    let (track_m, wheelbase_m) = (typed.track_m, typed.wheelbase_m);
    let [typed_height, typed_forward, typed_left] = typed.com_m;
    let sides: Vec<SideAngle> = TipDirection::ALL
        .iter()
        .filter_map(|&d| side_angle(d, lifts))
        .collect();
    let get = |d: TipDirection| sides.iter().find(|s| s.direction == d).copied();
    let pair = |a: TipDirection, b: TipDirection, span: f64| match (get(a), get(b)) {
        (Some(a), Some(b)) => Ok(Some(pair_fit(a, b, span))),
        (Some(s), None) | (None, Some(s)) => Err(MeasureError::Unpaired {
            have: s.direction,
            missing: if s.direction == a { b } else { a },
        }),
        (None, None) => Ok(None),
    };
    // Left then right: the offset comes out + toward the right side's larger angle, i.e. +
    // left; forward then backward: + forward.
    let sideways = pair(TipDirection::Left, TipDirection::Right, track_m)?;
    let fore_aft = pair(TipDirection::Forward, TipDirection::Backward, wheelbase_m)?;
    let heights = [sideways, fore_aft].into_iter().flatten();
    let Some(measured_height) = heights.map(|p| p.com_height_m.0).reduce(f64::max) else {
        return Err(MeasureError::NoTests);
    };
    // An axis without its pair is judged by no test: its angles must not grow from the other
    // pair's height, so the height is at least the profile's there.
    let com_height_m = if sideways.is_none() || fore_aft.is_none() {
        measured_height.max(typed_height)
    } else {
        measured_height
    };
    let sigma = sides.iter().map(|s| s.sigma_rad).fold(0.0, f64::max);
    if !sigma.is_finite() {
        return Err(MeasureError::NoTests);
    }
    // Rounded up to a hundredth of a degree, so the file's figure is never less than the fit's.
    let uncertainty_deg = (2.0 * sigma.to_degrees() * 100.0).ceil() / 100.0;
    Ok(GeometryFit {
        measured: MeasuredGeometry {
            com_height_m,
            com_forward_m: fore_aft.map_or(typed_forward, |p| p.offset_m.0),
            com_left_m: sideways.map_or(typed_left, |p| p.offset_m.0),
            tip_angle_uncertainty_deg: uncertainty_deg,
            source,
            track_m,
            wheelbase_m,
            imu_rotation_rpy_deg: typed.imu_rotation_rpy_deg,
        },
        sides,
        sideways,
        fore_aft,
    })
}

fn side_angle(direction: TipDirection, lifts: &[LiftAngle]) -> Option<SideAngle> {
    let of: Vec<&LiftAngle> = lifts.iter().filter(|l| l.direction == direction).collect();
    if of.is_empty() {
        return None;
    }
    let k = of.len() as f64;
    let mean = of.iter().map(|l| l.angle_rad).sum::<f64>() / k;
    let own = of.iter().map(|l| l.sigma_rad).fold(0.0, f64::max);
    // The tests' spread is the rover's own variation from one test to the next (its contacts,
    // its tyres, the IMU's turn-on bias): the guard must hold for the next test, so the side's
    // uncertainty is that spread itself, not the spread of the mean.
    let spread = if of.len() > 1 {
        (of.iter().map(|l| (l.angle_rad - mean).powi(2)).sum::<f64>() / (k - 1.0)).sqrt()
    } else {
        0.0
    };
    Some(SideAngle {
        direction,
        angle_rad: mean,
        sigma_rad: own.max(spread),
        tests: of.len(),
    })
}

/// Height and offset from the angles `a` (the side the offset is away from: left, forward) and
/// `b` over `span` (the track, the wheelbase), with uncertainties propagated by central
/// differences.
fn pair_fit(a: SideAngle, b: SideAngle, span: f64) -> PairFit {
    let solve = |ta: f64, tb: f64| {
        let (ta, tb) = (ta.tan(), tb.tan());
        let h = span / (ta + tb);
        (h, 0.5 * span * (tb - ta) / (ta + tb))
    };
    let (h, off) = solve(a.angle_rad, b.angle_rad);
    let step = 1e-6;
    let d = |da: f64, db: f64| {
        let (h1, o1) = solve(a.angle_rad + da, b.angle_rad + db);
        let (h0, o0) = solve(a.angle_rad - da, b.angle_rad - db);
        ((h1 - h0) / (2.0 * step), (o1 - o0) / (2.0 * step))
    };
    let (dh_a, do_a) = d(step, 0.0);
    let (dh_b, do_b) = d(0.0, step);
    let (sa, sb) = (a.sigma_rad, b.sigma_rad);
    PairFit {
        com_height_m: (h, (dh_a * dh_a * sa * sa + dh_b * dh_b * sb * sb).sqrt()),
        offset_m: (off, (do_a * do_a * sa * sa + do_b * do_b * sb * sb).sqrt()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f64 = tipguard_policies::STANDARD_GRAVITY_MPS2;
    const NS: u64 = 10_000_000;

    /// A quiet tilt test toward `side` at 100 Hz: level for 2 s, the table at `rate_deg_s`
    /// until the tilt reaches `tip_deg`, then a fall whose rate doubles every 0.1 s, 1.5 s.
    fn recording(side: TipDirection, tip_deg: f64, rate_deg_s: f64) -> (Vec<u64>, Vec<[f32; 6]>) {
        let mut rates = steady(0.0, 200);
        rates.extend(steady(
            rate_deg_s,
            (tip_deg / (rate_deg_s * 0.01)).ceil() as usize,
        ));
        rates.extend(fall(rate_deg_s));
        from_rates(side, &rates)
    }

    /// A recording toward `side` from per-sample turn rates (deg/s, 100 Hz): roll a gives
    /// f = g (0, sin a, cos a), pitch a gives f = g (-sin a, 0, cos a).
    fn from_rates(side: TipDirection, rates: &[f64]) -> (Vec<u64>, Vec<[f32; 6]>) {
        let (axis, sign) = side.axis_sign();
        let mut tilt = 0.0f64;
        let (mut stamps, mut samples) = (Vec::new(), Vec::new());
        for (i, &rate) in rates.iter().enumerate() {
            tilt += rate * 0.01;
            let (a, w) = (tilt.to_radians() * sign, rate.to_radians() * sign);
            let s = if axis == 0 {
                [0.0, G * a.sin(), G * a.cos(), w, 0.0, 0.0]
            } else {
                [-G * a.sin(), 0.0, G * a.cos(), 0.0, w, 0.0]
            };
            stamps.push(i as u64 * NS);
            samples.push(s.map(|x| x as f32));
        }
        (stamps, samples)
    }

    /// `n` samples at `rate` deg/s.
    fn steady(rate: f64, n: usize) -> Vec<f64> {
        vec![rate; n]
    }

    /// A fall: the rate doubling every 0.1 s from `from`, 1.5 s.
    fn fall(from: f64) -> Vec<f64> {
        (1..=150)
            .map(|k| from * 2f64.powf(k as f64 / 10.0))
            .collect()
    }

    /// The rover of a fit: track 0.5 m, wheelbase 0.6 m, the centre of mass `com`.
    fn rover(com: [f64; 3]) -> TypedRover {
        TypedRover {
            track_m: 0.5,
            wheelbase_m: 0.6,
            com_m: com,
            imu_rotation_rpy_deg: [0.0; 3],
        }
    }

    fn level() -> ImuMount {
        ImuMount::from_rpy_deg([0.0; 3])
    }

    #[test]
    fn a_quiet_test_gives_its_tip_angle_and_side() {
        for (side, tip) in [
            (TipDirection::Left, 38.0),
            (TipDirection::Right, 41.5),
            (TipDirection::Forward, 44.0),
            (TipDirection::Backward, 47.0),
        ] {
            let (t, s) = recording(side, tip, 0.5);
            let lift = lift_angle("quiet", &t, &s, &level(), 0.0).unwrap();
            assert_eq!(lift.direction, side);
            let err = lift.angle_rad.to_degrees() - tip;
            assert!(err.abs() < 0.05, "{side}: {err} deg off");
            assert!((lift.table_radps.to_degrees() - 0.5).abs() < 1e-6);
        }
    }

    #[test]
    fn the_accelerometer_bias_is_part_of_the_uncertainty() {
        let (t, s) = recording(TipDirection::Right, 40.0, 0.5);
        let quiet = lift_angle("quiet", &t, &s, &level(), 0.0).unwrap();
        let biased = lift_angle("biased", &t, &s, &level(), 0.05).unwrap();
        let expected = (quiet.sigma_rad.powi(2) + (0.05 / G).powi(2)).sqrt();
        assert!((biased.sigma_rad - expected).abs() < 1e-12);
    }

    #[test]
    fn a_recording_that_is_no_tilt_test_is_refused_by_name() {
        // Never falls: the table turns at a steady rate to the end.
        let (t, s) = recording(TipDirection::Right, 90.0, 0.5);
        let cut = 200 + 60 * 100;
        let e = lift_angle("steady.csv", &t[..cut], &s[..cut], &level(), 0.0).unwrap_err();
        assert!(matches!(e, MeasureError::NoLift { .. }), "{e}");
        assert!(
            e.to_string().starts_with("steady.csv: no wheel lift"),
            "{e}"
        );
        // A table at 3 deg/s: too fast for a static angle.
        let (t, s) = recording(TipDirection::Right, 40.0, 3.0);
        let e = lift_angle("fast.csv", &t, &s, &level(), 0.0).unwrap_err();
        assert!(matches!(e, MeasureError::TableRate { .. }), "{e}");
        // Too short before the fall.
        let (t, s) = recording(TipDirection::Right, 2.0, 0.5);
        let e = lift_angle("short.csv", &t, &s, &level(), 0.0).unwrap_err();
        assert!(matches!(e, MeasureError::TooShort { .. }), "{e}");
        // A damaged sample.
        let (t, mut s) = recording(TipDirection::Right, 40.0, 0.5);
        s[1234][2] = f32::NAN;
        let e = lift_angle("nan.csv", &t, &s, &level(), 0.0).unwrap_err();
        assert_eq!(
            e,
            MeasureError::NotFinite {
                name: "nan.csv".into(),
                index: 1234
            }
        );
        // Stamps that go back.
        let (mut t, s) = recording(TipDirection::Right, 40.0, 0.5);
        t[10] = t[9];
        let e = lift_angle("stamps.csv", &t, &s, &level(), 0.0).unwrap_err();
        assert!(matches!(e, MeasureError::TooShort { .. }), "{e}");
    }

    #[test]
    fn the_imu_mounting_is_undone_before_the_tilt_is_read() {
        // An IMU turned 90 deg about z: its x is the body's y. A roll of the body reads as
        // the sensor's pitch axis; the mount turns it back.
        let mount = ImuMount::from_rpy_deg([0.0, 0.0, 90.0]);
        let (t, s) = recording(TipDirection::Right, 40.0, 0.5);
        let sensor: Vec<[f32; 6]> = s
            .iter()
            .map(|x| {
                let f = mount.to_sensor([x[0], x[1], x[2]].map(f64::from));
                let w = mount.to_sensor([x[3], x[4], x[5]].map(f64::from));
                [f[0], f[1], f[2], w[0], w[1], w[2]].map(|v| v as f32)
            })
            .collect();
        let lift = lift_angle("turned", &t, &sensor, &mount, 0.0).unwrap();
        assert_eq!(lift.direction, TipDirection::Right);
        assert!((lift.angle_rad.to_degrees() - 40.0).abs() < 0.05);
        let unturned = lift_angle("unturned", &t, &sensor, &level(), 0.0).unwrap();
        assert_ne!(unturned.direction, TipDirection::Right);
    }

    fn exact(direction: TipDirection, angles: &TipAngles, sigma_deg: f64) -> LiftAngle {
        LiftAngle {
            name: direction.name().into(),
            direction,
            angle_rad: direction.of(angles),
            sigma_rad: sigma_deg.to_radians(),
            at_s: 0.0,
            table_radps: 0.0,
        }
    }

    #[test]
    fn four_exact_angles_give_back_the_geometry() {
        let truth = TipAngles::new(0.5, 0.6, 0.28, 0.03, -0.02);
        let lifts: Vec<LiftAngle> = TipDirection::ALL
            .iter()
            .map(|&d| exact(d, &truth, 0.1))
            .collect();
        let fit = fit_geometry(&lifts, &rover([0.3, 0.0, 0.0]), "test".into()).unwrap();
        let m = &fit.measured;
        assert!((m.com_height_m - 0.28).abs() < 1e-9);
        assert!((m.com_forward_m - 0.03).abs() < 1e-9);
        assert!((m.com_left_m + 0.02).abs() < 1e-9);
        assert!((m.tip_angle_uncertainty_deg - 0.2).abs() < 1e-9);
        // The propagated uncertainties are the derivatives' (h = T / (tan a + tan b)).
        let s = fit.sideways.unwrap();
        let (ta, tb) = (truth.left_rad.tan(), truth.right_rad.tan());
        let dh = |t: f64| 0.5 * (1.0 + t * t) / (ta + tb).powi(2) * 0.1f64.to_radians();
        let expected = (dh(ta).powi(2) + dh(tb).powi(2)).sqrt();
        assert!((s.com_height_m.1 / expected - 1.0).abs() < 1e-4);
    }

    #[test]
    fn pairs_that_disagree_take_the_higher_centre_of_mass() {
        let side = TipAngles::new(0.5, 0.6, 0.30, 0.0, 0.01);
        let fore = TipAngles::new(0.5, 0.6, 0.27, 0.02, 0.0);
        let lifts = [
            exact(TipDirection::Left, &side, 0.1),
            exact(TipDirection::Right, &side, 0.1),
            exact(TipDirection::Forward, &fore, 0.1),
            exact(TipDirection::Backward, &fore, 0.1),
        ];
        let fit = fit_geometry(&lifts, &rover([0.3, 0.0, 0.0]), "test".into()).unwrap();
        assert!((fit.measured.com_height_m - 0.30).abs() < 1e-9);
        // Every angle the guard judges by is at most the measured one.
        let judged = fit.measured.tip_angles(0.5, 0.6);
        for l in &lifts {
            assert!(
                l.direction.of(&judged) <= l.angle_rad + 1e-12,
                "{}",
                l.direction
            );
        }
    }

    #[test]
    fn one_side_without_its_opposite_is_refused() {
        let truth = TipAngles::new(0.5, 0.6, 0.3, 0.0, 0.0);
        let lifts = [
            exact(TipDirection::Left, &truth, 0.1),
            exact(TipDirection::Right, &truth, 0.1),
            exact(TipDirection::Forward, &truth, 0.1),
        ];
        let e = fit_geometry(&lifts, &rover([0.3, 0.0, 0.0]), String::new()).unwrap_err();
        assert_eq!(
            e,
            MeasureError::Unpaired {
                have: TipDirection::Forward,
                missing: TipDirection::Backward
            }
        );
        assert_eq!(
            fit_geometry(&[], &rover([0.3, 0.0, 0.0]), String::new()).unwrap_err(),
            MeasureError::NoTests
        );
        // One pair: the other axis keeps the profile's offset.
        let fit = fit_geometry(&lifts[..2], &rover([0.3, 0.011, 0.0]), String::new()).unwrap();
        assert_eq!(fit.measured.com_forward_m, 0.011);
        assert!(fit.fore_aft.is_none());
    }

    #[test]
    fn repeats_of_a_side_are_averaged_and_their_scatter_counts() {
        let mut a = exact(
            TipDirection::Left,
            &TipAngles::new(0.5, 0.6, 0.3, 0.0, 0.0),
            0.01,
        );
        let mut b = a.clone();
        a.angle_rad -= 0.5f64.to_radians();
        b.angle_rad += 0.5f64.to_radians();
        let side = side_angle(TipDirection::Left, &[a.clone(), b.clone()]).unwrap();
        assert!((side.angle_rad - 0.5 * (a.angle_rad + b.angle_rad)).abs() < 1e-12);
        // Two tests 1 deg apart: the rover's own spread between tests, 0.71 deg (their
        // standard deviation), not the 0.007 each claims nor the 0.5 of their mean: the guard
        // must hold for the next test too.
        assert!((side.sigma_rad.to_degrees() - 0.5f64.sqrt()).abs() < 1e-9);
        assert_eq!(side.tests, 2);
    }

    #[test]
    fn a_table_that_slows_before_the_lift_is_read_at_its_last_rate_not_high() {
        // 0.5 deg/s to 39.7 deg, then 0.1 deg/s for 3 s to 40 deg, where it tips: the tilt
        // carried at the earlier 0.5 deg/s would read about 0.5 deg high.
        let mut rates = steady(0.0, 200);
        rates.extend(steady(0.5, (39.7 / 0.5 * 100.0) as usize));
        rates.extend(steady(0.1, 300));
        rates.extend(fall(0.1));
        let (t, s) = from_rates(TipDirection::Right, &rates);
        let lift = lift_angle("slowing", &t, &s, &level(), 0.0).unwrap();
        let err = lift.angle_rad.to_degrees() - 40.0;
        assert!(err.abs() < 0.05, "{err} deg off");
    }

    #[test]
    fn a_recording_with_two_falls_is_refused() {
        let mut rates = steady(0.0, 200);
        rates.extend(steady(0.5, 7600)); // to 38 deg
        rates.extend(fall(0.5)); // the first fall, caught
        rates.extend(steady(0.0, 200));
        rates.extend(steady(0.5, 1200));
        rates.extend(fall(0.5)); // and a second one
        let (t, s) = from_rates(TipDirection::Right, &rates);
        let result = lift_angle("twice", &t, &s, &level(), 0.0);
        assert!(
            matches!(result, Err(MeasureError::TwoFalls { .. })),
            "{result:?}"
        );
    }

    #[test]
    fn a_bias_that_is_not_a_number_is_refused() {
        let (t, s) = recording(TipDirection::Right, 40.0, 0.5);
        for bias in [f64::NAN, -0.1, f64::INFINITY] {
            let result = lift_angle("bias", &t, &s, &level(), bias);
            assert!(
                matches!(result, Err(MeasureError::Bias { .. })),
                "{bias}: {result:?}"
            );
        }
    }

    #[test]
    fn one_pair_never_raises_the_untested_axis_above_the_profiles_angles() {
        // Sideways tests say the centre of mass is lower than the profile's 0.30 m: the
        // untested fore-aft angles must not grow from it.
        let measured = TipAngles::new(0.5, 0.6, 0.27, 0.0, 0.0);
        let lifts = [
            exact(TipDirection::Left, &measured, 0.1),
            exact(TipDirection::Right, &measured, 0.1),
        ];
        let typed = [0.30, 0.0, 0.0];
        let fit = fit_geometry(&lifts, &rover(typed), String::new()).unwrap();
        let judged = fit.measured.tip_angles(0.5, 0.6);
        let formula = TipAngles::new(0.5, 0.6, 0.30, 0.0, 0.0);
        assert!(judged.forward_rad <= formula.forward_rad + 1e-12);
        assert!(judged.backward_rad <= formula.backward_rad + 1e-12);
        // The tested pair is judged at most as measured.
        assert!(judged.left_rad <= measured.left_rad + 1e-12);
    }
}
