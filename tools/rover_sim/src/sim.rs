//! Running a scenario: physics, driving, IMU synthesis, ground truth, labels.

use rapier3d::prelude::*;
use tipguard_trials::{
    Events, GroundTruth, ImuVector, Label, TIPPED_TILT_RAD, Trial, TrialMeta, TrialSource,
};

use crate::imu::ImuSynth;
use crate::rng::Rng;
use crate::rover::{LEFT_WHEELS, RIGHT_WHEELS, Rover};
use crate::scenario::{Drive, Scenario};
use crate::terrain::{FrictionHooks, Terrain};
use tipguard_profile::{Crawl, StoppingModel};

/// Standard gravity, in m/s^2: the one constant the guards judge by too
/// ([`tipguard_policies::STANDARD_GRAVITY_MPS2`]).
pub const GRAVITY_MPS2: f32 = tipguard_policies::STANDARD_GRAVITY_MPS2 as f32;

/// The rover is at tip-over risk while its stability margin is below this, in rad (10 deg).
pub const RISK_MARGIN_RAD: f32 = 10.0 * std::f32::consts::PI / 180.0;
/// A risk episode ends when the margin is back above this, in rad (12 deg): hysteresis, so
/// the spoke gait does not chop one episode into many.
pub const RISK_CLEAR_MARGIN_RAD: f32 = 12.0 * std::f32::consts::PI / 180.0;
/// Slip while |slip ratio| is above this (0.3).
pub const SLIP_RATIO_LIMIT: f32 = 0.3;
/// A slip episode ends when |slip ratio| is back below this (0.2).
pub const SLIP_CLEAR_RATIO: f32 = 0.2;
/// The slip ratio compares wheel and body travel over the trailing window in which the
/// wheels turned by one spoke stride (2 pi r_eff / spokes), so that the gait itself is not
/// read as slip; the window is at most this long, in s.
pub const SLIP_MAX_WINDOW_S: f32 = 5.0;
/// Two risk (or slip) episodes less than this apart, in s, are one episode: the spoke gait
/// rocks the margin by a few degrees every stride, and an annotator marks one interval.
pub const MERGE_GAP_S: f32 = 1.5;
/// A tipped rover's trial ends this long after it tipped, in s.
pub const AFTER_TIP_S: f32 = 3.0;

/// Why a scenario could not be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulateError {
    /// The physics rate is not a multiple of the IMU rate or is below 400 Hz.
    #[error(
        "physics rate {physics_hz} Hz must be >= 400 and a multiple of the IMU rate {imu_hz} Hz"
    )]
    BadRates {
        /// The scenario's physics rate.
        physics_hz: u32,
        /// The scenario's IMU rate.
        imu_hz: u32,
    },
    /// The scenario's recorded duration is too short for two samples.
    #[error("duration {duration_s} s gives fewer than two samples")]
    TooShort {
        /// The scenario's duration.
        duration_s: f32,
    },
    /// The physics produced a non-finite state (the rover left the world or exploded).
    #[error("physics diverged at t = {time_s} s")]
    Diverged {
        /// Simulated time of the failure, in s.
        time_s: f32,
    },
    /// The trial could not be assembled (a bug: the simulator broke a trial invariant).
    #[error("simulated trial is invalid: {0}")]
    Trial(#[from] tipguard_trials::TrialError),
}

/// Per-sample state the labeller needs besides the trial's ground truth.
struct Record {
    stamps_ns: Vec<u64>,
    samples: Vec<ImuVector>,
    truth: Vec<GroundTruth>,
    /// [`energy_margin`] at each sample, rad: the point of no return's ground truth.
    energy_margin_rad: Vec<f32>,
    wheel_travel_m: Vec<f64>,
    body_travel_m: Vec<f64>,
}

/// Simulates `scenario` with `seed` (terrain randomness, IMU noise) and returns the trial:
/// IMU at the scenario's rate, ground truth and labels per sample, sidecar with scenario,
/// seed, rover and terrain parameters. Same scenario and seed, same trial, bit for bit
/// (on one build: rapier's single-threaded step is deterministic). Open loop: the rover
/// drives the scenario's commands whatever happens ([`simulate_closed_loop`] with
/// [`OpenLoop`]).
pub fn simulate(scenario: &Scenario, seed: u64) -> Result<Trial, SimulateError> {
    let stopping = tipguard_profile::RoverProfile::asguard().stopping;
    Ok(simulate_closed_loop(scenario, seed, &mut OpenLoop, &stopping)?.trial)
}

/// What watches the IMU in a closed-loop simulation and limits the rover's speed: a
/// supervisor and the controller obeying it, seen from the rover.
pub trait Governor {
    /// Sample `index` (stamped `stamp_ns`, the simulator's clock) has just been measured;
    /// `truth` is the rover's true state at that moment (for an oracle only: a real detector
    /// must not read it). Returns the speed limit commanded from now on, a fraction of the
    /// scenario's speed in [0, 1]; the rover acts on it after the stopping model's actuation
    /// delay and slows at its braking deceleration.
    fn on_sample(
        &mut self,
        index: usize,
        stamp_ns: u64,
        sample: &ImuVector,
        truth: &GroundTruth,
    ) -> f32;
}

/// No supervisor: the rover always drives the scenario's speed.
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenLoop;

impl Governor for OpenLoop {
    fn on_sample(&mut self, _: usize, _: u64, _: &ImuVector, _: &GroundTruth) -> f32 {
        1.0
    }
}

/// A scripted command: full speed before the sample stamped `at_ns`, then `limit` from that
/// sample on (a latched stop at 0). For probing the stopping model and when a stop still
/// helps; it does not look at the IMU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepAt {
    /// Stamp of the first sample that commands `limit`, ns (the simulator's clock).
    pub at_ns: u64,
    /// The limit commanded from then on, a fraction of the scenario's speed in [0, 1].
    pub limit: f32,
}

impl StepAt {
    /// Full speed until `at_s` seconds, then `limit`.
    pub fn at_seconds(at_s: f64, limit: f32) -> StepAt {
        StepAt {
            at_ns: (at_s * 1e9) as u64,
            limit,
        }
    }
}

impl Governor for StepAt {
    fn on_sample(&mut self, _: usize, stamp_ns: u64, _: &ImuVector, _: &GroundTruth) -> f32 {
        if stamp_ns >= self.at_ns {
            self.limit
        } else {
            1.0
        }
    }
}

/// A closed-loop trial and what the governor made the rover do.
#[derive(Debug, Clone)]
pub struct ClosedLoopRun {
    /// The trial as recorded (IMU, ground truth, labels).
    pub trial: Trial,
    /// The limit the governor commanded after each sample.
    pub commanded: Vec<f32>,
    /// The limit the drive applied at each sample (after the actuation delay and the braking
    /// ramp): the fraction of the scenario's speed actually driven.
    pub applied: Vec<f32>,
    /// The chassis's ground speed at each sample, m/s.
    pub speed_mps: Vec<f32>,
    /// Distance the chassis travelled up to each sample, m.
    pub distance_m: Vec<f32>,
}

/// The controller's side of the closed loop: commanded limits take effect after the actuation
/// delay; a lower limit is reached at the braking deceleration, a higher one at once (the
/// scenario's own speed steps are not ramped either).
struct Actuator {
    /// (time the command acts, limit), oldest first.
    pending: std::collections::VecDeque<(f32, f32)>,
    target: f32,
    applied: f32,
    delay_s: f32,
    decel_mps2: f32,
    crawl: Option<Crawl>,
    /// While a crawl stop is under way: when it ends and the rover brakes to rest.
    crawl_until_s: Option<f32>,
}

impl Actuator {
    fn new(stopping: &StoppingModel) -> Actuator {
        Actuator {
            pending: std::collections::VecDeque::new(),
            target: 1.0,
            applied: 1.0,
            delay_s: stopping.actuation_delay_s,
            decel_mps2: stopping.braking_decel_mps2,
            crawl: stopping.crawl,
            crawl_until_s: None,
        }
    }

    /// `limit` is commanded at `t_s`. With a crawl, a stop (limit 0) is carried out as the
    /// crawl's ceiling for its time from the stop's first command, then 0; any limit above 0
    /// ends the crawl (a reset), so the next stop crawls again.
    fn command(&mut self, t_s: f32, limit: f32) {
        let limit = limit.clamp(0.0, 1.0);
        let limit = match self.crawl {
            Some(crawl) if limit == 0.0 => {
                let until = *self.crawl_until_s.get_or_insert(t_s + crawl.for_s);
                if t_s < until {
                    crawl.scale.clamp(0.0, 1.0)
                } else {
                    0.0
                }
            }
            _ => {
                self.crawl_until_s = None;
                limit
            }
        };
        self.pending.push_back((t_s + self.delay_s, limit));
    }

    /// The scale to apply at `t_s` to a commanded speed of `speed_mps`, `dt` after the last.
    fn step(&mut self, t_s: f32, dt: f32, speed_mps: f32) -> f32 {
        while let Some(&(at, limit)) = self.pending.front() {
            if at > t_s {
                break;
            }
            self.target = limit;
            self.pending.pop_front();
        }
        if self.target >= self.applied {
            self.applied = self.target;
        } else {
            // Slowing from scale a to b at speed v takes (a - b) v / decel: per step the scale
            // drops by decel dt / v (at least a floor speed, so a crawl still stops in time).
            let drop = self.decel_mps2 * dt / speed_mps.abs().max(0.05);
            self.applied = (self.applied - drop).max(self.target);
        }
        self.applied
    }
}

/// [`simulate`] with `governor` in the loop: after every IMU sample it commands a speed limit,
/// which the rover obeys as `stopping` says (the delay, then braking; at limit 0 the wheels
/// are held, on a slope too). Deterministic for a scenario, seed and deterministic governor.
pub fn simulate_closed_loop(
    scenario: &Scenario,
    seed: u64,
    governor: &mut impl Governor,
    stopping: &StoppingModel,
) -> Result<ClosedLoopRun, SimulateError> {
    let imu_hz = scenario.imu.rate_hz;
    if scenario.physics_hz < 400 || imu_hz == 0 || !scenario.physics_hz.is_multiple_of(imu_hz) {
        return Err(SimulateError::BadRates {
            physics_hz: scenario.physics_hz,
            imu_hz,
        });
    }
    let n_samples = (scenario.duration_s * imu_hz as f32).floor() as usize;
    if n_samples < 2 {
        return Err(SimulateError::TooShort {
            duration_s: scenario.duration_s,
        });
    }
    let substeps = (scenario.physics_hz / imu_hz) as usize;
    let dt = 1.0 / scenario.physics_hz as f32;
    let cfg = &scenario.rover;

    let terrain = Terrain::generate(&scenario.terrain, seed);
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -GRAVITY_MPS2);
    world.integration_parameters.dt = dt;
    terrain.insert(&mut world);
    let hooks = FrictionHooks { terrain: &terrain };

    // Start: body z along the ground normal, body x along the heading, spokes just clear.
    let mut start_rng = Rng::new(seed, "start");
    let jitter = scenario.start_jitter;
    let mut wobble = |max: f32| (start_rng.range(-1.0, 1.0) as f32) * max;
    let (dx, dy) = (wobble(jitter.position_m), wobble(jitter.position_m));
    let heading = scenario.start.heading_rad + wobble(jitter.heading_deg).to_radians();
    let [sx, sy] = [scenario.start.at_m[0] + dx, scenario.start.at_m[1] + dy];
    let normal = terrain.normal_at(sx, sy);
    let rotation =
        Rotation::from_rotation_arc(Vector::Z, normal) * Rotation::from_rotation_z(heading);
    let hub = Vector::new(sx, sy, terrain.height_at(sx, sy)) + normal * (cfg.wheel_radius_m + 0.01);
    let rover = Rover::insert(&mut world, cfg, Pose::from_parts(hub, rotation));

    let settle_steps = (scenario.settle_s / dt).round() as usize;
    for _ in 0..settle_steps {
        world.step_with_events(&hooks, &());
    }

    let mut imu = ImuSynth::new(
        &world,
        rover.chassis,
        cfg,
        &scenario.imu,
        scenario.physics_hz,
        seed,
    );
    let r_eff = f64::from(cfg.rolling_radius_m());
    let mut driver = Driver::new(&scenario.drive);
    let speed_scale = 1.0 + scenario.speed_jitter * Rng::new(seed, "speed").range(-1.0, 1.0) as f32;
    let mut rec = Record {
        stamps_ns: Vec::with_capacity(n_samples),
        samples: Vec::with_capacity(n_samples),
        truth: Vec::with_capacity(n_samples),
        energy_margin_rad: Vec::with_capacity(n_samples),
        wheel_travel_m: Vec::with_capacity(n_samples),
        body_travel_m: Vec::with_capacity(n_samples),
    };
    let (mut wheel_travel, mut body_travel) = (0.0f64, 0.0f64);
    let mut actuator = Actuator::new(stopping);
    let mut commanded = Vec::with_capacity(n_samples);
    let mut applied = Vec::with_capacity(n_samples);
    let mut speed = Vec::with_capacity(n_samples);
    let mut distance = Vec::with_capacity(n_samples);
    let mut travelled_m = 0.0f64;
    let mut tipped_at: Option<usize> = None;
    let sample_ns = 1_000_000_000 / u64::from(imu_hz);
    for i in 0..n_samples {
        for s in 0..substeps {
            let t = (i * substeps + s) as f32 * dt;
            let (v_cmd, w_cmd) = driver.command(t, &world.bodies[rover.chassis]);
            let k = actuator.step(t, dt, v_cmd * speed_scale);
            let (v_cmd, w_cmd) = (v_cmd * speed_scale * k, w_cmd * speed_scale * k);
            let left = (v_cmd - w_cmd * 0.5 * cfg.track_m) / r_eff as f32;
            let right = (v_cmd + w_cmd * 0.5 * cfg.track_m) / r_eff as f32;
            let mut speeds = [0.0; 4];
            LEFT_WHEELS.iter().for_each(|&k| speeds[k] = left);
            RIGHT_WHEELS.iter().for_each(|&k| speeds[k] = right);
            rover.set_wheel_speeds(&mut world, cfg, speeds);

            world.step_with_events(&hooks, &());

            imu.after_step(&world, dt);
            let chassis = &world.bodies[rover.chassis];
            let axle = chassis.rotation() * Vector::Y;
            let spin: f32 = rover
                .wheels
                .iter()
                .map(|&h| (world.bodies[h].angvel() - chassis.angvel()).dot(axle))
                .sum::<f32>()
                / 4.0;
            let forward = chassis.rotation() * Vector::X;
            let dw = f64::from(spin * dt) * r_eff;
            let db = f64::from(chassis.linvel().dot(forward) * dt);
            // Travel counted in the direction the wheels turn, so reversing is not slip.
            wheel_travel += dw.abs();
            body_travel += db * dw.signum();
            travelled_m += f64::from(chassis.linvel().length() * dt);
        }
        let ideal = imu.take_ideal();
        if ideal.iter().any(|x| !x.is_finite()) {
            return Err(SimulateError::Diverged {
                time_s: i as f32 / imu_hz as f32,
            });
        }
        let (g, energy) = ground_truth(&world, &rover, cfg.wheel_radius_m);
        if tipped_at.is_none() && g.tilt_rad() >= TIPPED_TILT_RAD {
            tipped_at = Some(i);
        }
        let stamp_ns = i as u64 * sample_ns;
        let measured = imu.measure(ideal);
        let limit = governor.on_sample(i, stamp_ns, &measured, &g);
        actuator.command((i * substeps) as f32 * dt + substeps as f32 * dt, limit);
        commanded.push(limit);
        applied.push(actuator.applied);
        speed.push(world.bodies[rover.chassis].linvel().length());
        distance.push(travelled_m as f32);
        rec.stamps_ns.push(stamp_ns);
        rec.samples.push(measured);
        rec.truth.push(g);
        rec.energy_margin_rad.push(energy);
        rec.wheel_travel_m.push(wheel_travel);
        rec.body_travel_m.push(body_travel);
        if let Some(k) = tipped_at
            && (i - k) as f32 >= AFTER_TIP_S * imu_hz as f32
        {
            break;
        }
    }
    let stride_m = std::f64::consts::TAU * r_eff / f64::from(cfg.spokes);
    fill_slip(
        &mut rec,
        stride_m,
        (SLIP_MAX_WINDOW_S * imu_hz as f32).round() as usize,
    );
    let labels = label(
        &rec.truth,
        &rec.energy_margin_rad,
        (MERGE_GAP_S * imu_hz as f32).round() as usize,
    );

    let mut meta = TrialMeta::named(format!("{}_s{seed}", scenario.name));
    meta.source = TrialSource::Simulated;
    meta.scenario = Some(scenario.name.clone());
    meta.seed = Some(seed);
    meta.rover = json_value(&scenario.rover).map(|mut v| {
        // Derived figures beside the parameters, so that readers of the trial (a tilt guard,
        // an evaluation) need not recompute them.
        if let Some(map) = v.as_object_mut() {
            let derived = [
                ("derived_com_height_m", cfg.com_height_m()),
                (
                    "derived_static_tip_angle_side_rad",
                    cfg.static_tip_angle_side_rad(),
                ),
                (
                    "derived_static_tip_angle_fore_aft_rad",
                    cfg.static_tip_angle_fore_aft_rad(),
                ),
                ("derived_rolling_radius_m", cfg.rolling_radius_m()),
                ("derived_total_mass_kg", cfg.total_mass_kg()),
            ];
            for (k, x) in derived {
                if let Some(n) = json_value(&x) {
                    map.insert(k.to_owned(), n);
                }
            }
        }
        v
    });
    meta.terrain = json_value(&scenario.terrain);
    meta.generator = Some(format!("tipguard-rover-sim {}", env!("CARGO_PKG_VERSION")));
    meta.notes = Some(scenario.description.clone());
    let trial = Trial::new(
        meta,
        rec.stamps_ns,
        rec.samples,
        Some(labels),
        Some(rec.truth),
    )?;
    Ok(ClosedLoopRun {
        trial,
        commanded,
        applied,
        speed_mps: speed,
        distance_m: distance,
    })
}

/// A JSON value that prints f32 fields as written (`0.7`, not `0.699999988079071`):
/// serde_json's `to_value` widens f32 to f64 first, its text writer does not.
fn json_value<T: serde::Serialize>(v: &T) -> Option<serde_json::Value> {
    serde_json::from_str(&serde_json::to_string(v).ok()?).ok()
}

/// Roll, pitch and stability margin from the current state, and the [`energy_margin`]; the
/// slip ratio is filled in later from the travel record.
fn ground_truth(world: &PhysicsWorld, rover: &Rover, wheel_radius_m: f32) -> (GroundTruth, f32) {
    let chassis = &world.bodies[rover.chassis];
    let up_body = chassis.rotation().inverse() * Vector::Z;
    let roll_rad = up_body.y.atan2(up_body.z);
    let pitch_rad = (-up_body.x).atan2((up_body.y * up_body.y + up_body.z * up_body.z).sqrt());
    let mut mass = chassis.mass();
    let mut com = chassis.center_of_mass() * mass;
    // Each wheel touches the ground one radius below its hub along the body's -z (the body
    // lies parallel to the ground it stands on): exact on a plane, for any slope.
    let down = chassis.rotation() * -Vector::Z;
    let mut contacts = [Vector::ZERO; 4];
    for (k, &h) in rover.wheels.iter().enumerate() {
        let w = &world.bodies[h];
        mass += w.mass();
        com += w.center_of_mass() * w.mass();
        contacts[k] = w.translation() + down * wheel_radius_m;
    }
    let com = com / mass;
    let tilt = up_body.z.clamp(-1.0, 1.0).acos();
    let on_side = std::f32::consts::FRAC_PI_2 - tilt;
    let truth = GroundTruth {
        roll_rad,
        pitch_rad,
        stability_margin_rad: stability_margin(com, &contacts).min(on_side),
        slip_ratio: 0.0,
    };
    (
        truth,
        energy_margin(com, &contacts, chassis.angvel()).min(on_side),
    )
}

/// One tip-over axis of the support polygon, seen from the centre of mass.
struct Edge {
    /// Unit vector along the edge.
    axis: Vector,
    /// World up with its component along the edge removed, normalised.
    up: Vector,
    /// Unit normal of the edge in the plane perpendicular to it, toward the polygon.
    inward: Vector,
    /// The perpendicular from the edge to the centre of mass.
    lever: Vector,
}

impl Edge {
    /// The angle by which gravity must turn about the edge to bring the centre of mass over
    /// it; negative once the centre of mass is beyond.
    fn margin(&self) -> f32 {
        self.lever.dot(self.inward).atan2(self.lever.dot(self.up))
    }
}

/// The four edges of the support polygon (front-left, front-right, rear-left, rear-right
/// contact points), or `None` when one stands vertical (the rover lies on its side).
fn edges(com: Vector, contacts: &[Vector; 4]) -> Option<[Edge; 4]> {
    // Edges around the polygon: left, front, right, rear (indices into FL, FR, RL, RR).
    const EDGES: [(usize, usize); 4] = [(0, 2), (0, 1), (1, 3), (2, 3)];
    let centroid = contacts.iter().copied().sum::<Vector>() / 4.0;
    let mut out = EDGES.map(|_| None);
    for (slot, (i, j)) in out.iter_mut().zip(EDGES) {
        let axis = (contacts[j] - contacts[i]).normalize_or_zero();
        let up = Vector::Z - axis * axis.z;
        if axis == Vector::ZERO || up.length() < 1e-6 {
            return None;
        }
        let up = up.normalize();
        let perp = |v: Vector| v - axis * v.dot(axis);
        let mut inward = axis.cross(up);
        if inward.dot(perp(centroid - contacts[i])) < 0.0 {
            inward = -inward;
        }
        *slot = Some(Edge {
            axis,
            up,
            inward,
            lever: perp(com - contacts[i]),
        });
    }
    Some(out.map(|e| e.expect("every edge was filled")))
}

/// Smallest angle, over the four edges of the support polygon (front-left, front-right,
/// rear-left, rear-right contact points), by which gravity through the centre of mass must
/// turn about that edge to bring the centre of mass over it; negative once it is beyond.
///
/// On flat ground this is the static tip angle: atan((T/2)/h) sideways, atan(l/h) fore and
/// aft. Gravity only (no inertial forces): the label follows posture, not impacts.
pub fn stability_margin(com: Vector, contacts: &[Vector; 4]) -> f32 {
    match edges(com, contacts) {
        Some(edges) => edges.iter().map(Edge::margin).fold(f32::INFINITY, f32::min),
        None => -std::f32::consts::FRAC_PI_2, // an edge standing vertical: on its side
    }
}

/// [`stability_margin`] with the rover's motion: about each edge, the rotational kinetic
/// energy with which the body turns toward it (`angvel`, the chassis's angular velocity,
/// rad/s) is spent lifting the centre of mass toward the point over the edge, and the margin
/// is the angle still left once it is spent. With the lever `r` from the edge to the centre
/// of mass, the margin `theta` and its rate `theta'` from the rotation about the edge, the
/// centre of mass rises by `|r| (1 - cos theta)` to the top and the energy lifts it by
/// `|r|^2 theta'^2 / (2 g_perp)` (a point mass at the centre of mass; `g_perp` is the part of
/// gravity across the edge): `cos theta_left = cos theta + |r| theta'^2 / (2 g_perp)`, and
/// past 1 the energy carries the rover over (negative). Equal to the static margin at rest or
/// turning away from every edge: the ground truth of a dynamic tip-over's point of no return.
pub fn energy_margin(com: Vector, contacts: &[Vector; 4], angvel: Vector) -> f32 {
    let Some(edges) = edges(com, contacts) else {
        return -std::f32::consts::FRAC_PI_2;
    };
    let mut margin = f32::INFINITY;
    for e in &edges {
        let theta = e.margin();
        let r2 = e.lever.length_squared();
        // d theta / dt under a rotation of the lever about the edge at w . axis.
        let d = e.axis.cross(e.lever) * angvel.dot(e.axis);
        let rate = if r2 > 1e-12 {
            (e.lever.dot(e.up) * d.dot(e.inward) - e.lever.dot(e.inward) * d.dot(e.up)) / r2
        } else {
            0.0
        };
        let left = if theta > 0.0 && rate < 0.0 {
            let g_perp = GRAVITY_MPS2 * (1.0 - e.axis.z * e.axis.z).sqrt();
            let c = theta.cos() + r2.sqrt() * rate * rate / (2.0 * g_perp);
            if c <= 1.0 {
                c.acos()
            } else {
                -(2.0 - c).clamp(-1.0, 1.0).acos()
            }
        } else {
            theta
        };
        margin = margin.min(left);
    }
    margin
}

fn fill_slip(rec: &mut Record, stride_m: f64, max_window: usize) {
    let mut j = 0;
    for i in 0..rec.truth.len() {
        // Shortest trailing window holding one stride of wheel travel, at most max_window.
        j = j.max(i.saturating_sub(max_window));
        while j + 1 < i && rec.wheel_travel_m[i] - rec.wheel_travel_m[j + 1] >= stride_m {
            j += 1;
        }
        let dw = rec.wheel_travel_m[i] - rec.wheel_travel_m[j];
        let db = rec.body_travel_m[i] - rec.body_travel_m[j];
        // Normalised by at least one stride, so that a standing rover rocking on its spokes
        // reads about 0, while a rover sliding on locked wheels still reads 1.
        let denom = dw.max(db.abs()).max(stride_m);
        // Positive when the wheels outrun the body (spin), negative when the body outruns
        // its wheels (skid); clamped to 1 when the body slides against its wheels.
        rec.truth[i].slip_ratio = ((dw - db) / denom).clamp(-1.0, 1.0) as f32;
    }
}

/// Labels from the ground truth: `tipped_over` from the point of no return, `tip_over_risk`
/// while the margin is low (with hysteresis), `slip` while |slip ratio| is high (with
/// hysteresis), `normal` otherwise; in that order of precedence. Then gaps shorter than
/// `merge_gap` samples between two risk episodes become risk, and likewise for slip.
///
/// The point of no return is the start of the last run, before the rover reaches the tipped
/// tilt, in which the static margin or the energy margin (`energy_margin_rad`, one per sample,
/// see [`energy_margin`]) is <= 0: where the centre of mass is beyond an edge, or the body
/// turns toward one with the energy to carry it over. The risk label follows the static
/// margin (posture): the energy margin also dips at every bounce that is not a pivot about
/// an edge, so it only says, looking back from a tip-over, where it became unavoidable.
pub fn label(truth: &[GroundTruth], energy_margin_rad: &[f32], merge_gap: usize) -> Vec<Label> {
    let tipped = truth.iter().position(|g| g.tilt_rad() >= TIPPED_TILT_RAD);
    let beyond = |i: usize| {
        truth[i].stability_margin_rad <= 0.0 || energy_margin_rad.get(i).is_some_and(|&m| m <= 0.0)
    };
    let pnr = tipped.map(|k| {
        let mut p = k;
        while p > 0 && beyond(p - 1) {
            p -= 1;
        }
        p
    });
    let (mut at_risk, mut slipping) = (false, false);
    let mut labels: Vec<Label> = truth
        .iter()
        .enumerate()
        .map(|(i, g)| {
            let m = g.stability_margin_rad;
            at_risk = if at_risk {
                m < RISK_CLEAR_MARGIN_RAD
            } else {
                m < RISK_MARGIN_RAD
            };
            let s = g.slip_ratio.abs();
            slipping = if slipping {
                s > SLIP_CLEAR_RATIO
            } else {
                s > SLIP_RATIO_LIMIT
            };
            if pnr.is_some_and(|p| i >= p) {
                Label::TippedOver
            } else if at_risk {
                Label::TipOverRisk
            } else if slipping {
                Label::Slip
            } else {
                Label::Normal
            }
        })
        .collect();
    fill_gaps(&mut labels, Label::TipOverRisk, merge_gap);
    fill_gaps(&mut labels, Label::Slip, merge_gap);
    labels
}

/// Relabels runs of lower-severity labels shorter than `max_gap` that lie between two runs
/// of `label` as `label`.
fn fill_gaps(labels: &mut [Label], label: Label, max_gap: usize) {
    let mut last_end: Option<usize> = None; // one past the last sample labelled `label`
    for i in 0..labels.len() {
        if labels[i] == label {
            if let Some(e) = last_end
                && i > e
                && i - e < max_gap
                && labels[e..i].iter().all(|&l| l < label)
            {
                labels[e..i].fill(label);
            }
            last_end = Some(i + 1);
        }
    }
}

/// Turns a [`Drive`] into (speed, yaw rate) commands over time.
struct Driver<'a> {
    drive: &'a Drive,
    next_waypoint: usize,
}

impl<'a> Driver<'a> {
    fn new(drive: &'a Drive) -> Self {
        Driver {
            drive,
            next_waypoint: 0,
        }
    }

    /// (forward speed in m/s, yaw rate in rad/s) at recorded time `t_s`.
    fn command(&mut self, t_s: f32, chassis: &RigidBody) -> (f32, f32) {
        match self.drive {
            Drive::Script(segments) => {
                let mut t0 = 0.0;
                for s in segments {
                    if t_s < t0 + s.duration_s {
                        return (s.speed_mps, s.yaw_rate_radps);
                    }
                    t0 += s.duration_s;
                }
                (0.0, 0.0)
            }
            Drive::Waypoints {
                points_m,
                speed_mps,
                reach_m,
            } => {
                let p = chassis.translation();
                while let Some(w) = points_m.get(self.next_waypoint) {
                    if (w[0] - p.x).hypot(w[1] - p.y) > *reach_m {
                        break;
                    }
                    self.next_waypoint += 1;
                }
                let Some(w) = points_m.get(self.next_waypoint) else {
                    return (0.0, 0.0);
                };
                let fwd = chassis.rotation() * Vector::X;
                let heading = fwd.y.atan2(fwd.x);
                let bearing = (w[1] - p.y).atan2(w[0] - p.x);
                let err = wrap_pi(bearing - heading);
                const HEADING_GAIN: f32 = 1.5; // 1/s
                const MAX_YAW_RATE: f32 = 0.6; // rad/s
                let w_cmd = (HEADING_GAIN * err).clamp(-MAX_YAW_RATE, MAX_YAW_RATE);
                (speed_mps * err.cos().max(0.0), w_cmd)
            }
        }
    }
}

fn wrap_pi(a: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    (a + std::f32::consts::PI).rem_euclid(tau) - std::f32::consts::PI
}

/// Events of a trial; an unlabelled trial (a BorealTC run) counts as normal throughout,
/// so it has no events. A convenience over [`Events::from_trial`].
pub fn events(trial: &Trial) -> Events {
    Events::from_trial(trial).unwrap_or_else(|| {
        let normal = vec![Label::Normal; trial.len()];
        Events::derive(trial.stamps_ns(), &normal, trial.truth(), TIPPED_TILT_RAD)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default rover's contacts on flat ground (FL, FR, RL, RR) and its centre of mass.
    fn flat_rover() -> (Vector, [Vector; 4]) {
        let (l, t) = (0.3, 0.25);
        let contacts = [
            Vector::new(l, t, 0.0),
            Vector::new(l, -t, 0.0),
            Vector::new(-l, t, 0.0),
            Vector::new(-l, -t, 0.0),
        ];
        (Vector::new(0.0, 0.0, 0.3), contacts)
    }

    #[test]
    fn the_energy_margin_is_the_static_one_at_rest_and_shrinks_with_a_roll_toward_an_edge() {
        let (com, contacts) = flat_rover();
        let rest = stability_margin(com, &contacts);
        assert!((rest - (0.25f32 / 0.3).atan()).abs() < 1e-5, "{rest}");
        assert_eq!(energy_margin(com, &contacts, Vector::ZERO), rest);
        // Yawing turns the rover toward no edge.
        assert_eq!(
            energy_margin(com, &contacts, Vector::new(0.0, 0.0, 2.0)),
            rest
        );
        // Rolling at 1 rad/s: the energy lifts the centre of mass by |r| w^2 / 2g.
        let slow = energy_margin(com, &contacts, Vector::new(1.0, 0.0, 0.0));
        let r = (0.25f32 * 0.25 + 0.3 * 0.3).sqrt();
        let expected = (rest.cos() + r / (2.0 * GRAVITY_MPS2)).acos();
        assert!((slow - expected).abs() < 1e-4, "{slow} against {expected}");
        assert!(slow < rest);
        // Fast enough, the energy carries the rover over: the margin is negative.
        let fast = energy_margin(com, &contacts, Vector::new(6.0, 0.0, 0.0));
        assert!(fast < 0.0, "{fast}");
        // The faster, the smaller.
        let medium = energy_margin(com, &contacts, Vector::new(3.0, 0.0, 0.0));
        assert!(fast < medium && medium < slow, "{fast} {medium} {slow}");
    }

    #[test]
    fn a_tip_over_becomes_unavoidable_where_the_energy_margin_reaches_zero() {
        let g = |margin_deg: f32, tilt_deg: f32| GroundTruth {
            roll_rad: tilt_deg.to_radians(),
            pitch_rad: 0.0,
            stability_margin_rad: margin_deg.to_radians(),
            slip_ratio: 0.0,
        };
        // The static margin stays above the risk limit until the rover is going over; the
        // energy margin reached zero two samples earlier, and stayed there.
        let truth = [
            g(30.0, 10.0),
            g(25.0, 15.0),
            g(20.0, 20.0),
            g(-5.0, 45.0),
            g(-60.0, 85.0),
        ];
        let energy = [30f32, 25.0, -1.0, -5.0, -60.0].map(f32::to_radians);
        let labels = label(&truth, &energy, 1);
        assert_eq!(labels[..2], [Label::Normal, Label::Normal]);
        assert!(
            labels[2..].iter().all(|&l| l == Label::TippedOver),
            "{labels:?}"
        );
        // Without the motion, it becomes unavoidable only where the centre of mass is beyond.
        let labels = label(&truth, &[], 1);
        assert_eq!(labels[2], Label::Normal, "{labels:?}");
        assert_eq!(labels[3], Label::TippedOver, "{labels:?}");
    }
}
