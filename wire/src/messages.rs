//! The four `#[repr(C)]` messages on the wire. Their layout is a stable contract with C, C++ and
//! Python peers: `include/tipguard.h` mirrors it and `tests/layout.rs` checks every offset.

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::{AXES, Cause, Level};

/// Stages of one supervisor tick, as timed in [`SupervisorStatus::stage_ns`].
pub const STAGES: usize = 5;
/// The stage names in [`SupervisorStatus::stage_ns`] order (the index is the stage's
/// identity on the wire; [`STAGE_ORDER`] is the order they run in).
pub const STAGE_NAMES: [&str; STAGES] = ["receive", "guard", "forecast", "policy", "publish"];
/// The order the stages run in, as indices into [`STAGE_NAMES`]: the tick decides and the
/// command is published before the forecaster runs (receive, guard, policy, publish,
/// forecast): the decision on a sample needs no forecast from the window ending at it.
pub const STAGE_ORDER: [usize; STAGES] = [0, 1, 3, 4, 2];

/// The wire contract's version, carried by every message the supervisor publishes and every
/// reset request, and checked by each receiver: a message of another version is refused (a
/// controller stops). Version 2 added the run id and the receive time to [`SafetyCommand`],
/// the policy hash and the stale-drop count to [`SupervisorStatus`], and the version fields
/// themselves. Version 3 (issue 30) added the drive permit and the stop profile to
/// [`SafetyCommand`], the request kind (reset or start) to [`ResetRequest`], the restart
/// interlock, the latch store's state and the model and profile hashes to
/// [`SupervisorStatus`], and to each of the three a black channel (`source_id`, `key_epoch`,
/// `mac`: zero until issue 34's deployment gives keys). The iceoryx2 type names carry the
/// version too (`...V3`), so a peer built against another layout cannot even connect.
/// [`ImuSample`] is unchanged since version 1. The value is the drive gate's
/// ([`tipguard_gate::WIRE_VERSION`]), which judges it.
pub const WIRE_VERSION: u8 = tipguard_gate::WIRE_VERSION;

/// Default speed ceiling of [`Level::SlowDown`] in [`SafetyCommand::speed_limit`]: a controller
/// never drives faster than this on a SlowDown, whatever the message's scale says.
pub const SLOW_DOWN_CEILING: f32 = tipguard_gate::SLOW_DOWN_CEILING;

/// Bytes of the message authentication code in each message's black channel (HMAC-SHA256
/// truncated to 128 bits, issue 34; zero until keys are deployed).
pub const MAC_LEN: usize = 16;

/// `SupervisorStatus::residual_seq` when no residual was computed yet.
pub const NO_RESIDUAL: u64 = u64::MAX;

/// One IMU sample from the driver (or `tipguard replay`): 40 bytes, alignment 8.
///
/// | offset | size | field      | type       | unit / meaning                                   |
/// |--------|------|------------|------------|--------------------------------------------------|
/// | 0      | 8    | `seq`      | `u64`      | driver sequence number, +1 per sample            |
/// | 8      | 8    | `stamp_ns` | `u64`      | sensor stamp, ns, monotonic                      |
/// | 16     | 24   | `values`   | `[f32; 6]` | ax, ay, az (m/s^2, specific force), gx, gy, gz (rad/s) |
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("TipguardImuSample")]
#[repr(C)]
pub struct ImuSample {
    /// Sequence number from the driver, +1 per sample.
    pub seq: u64,
    /// Sensor time stamp (ns, monotonic; CLOCK_MONOTONIC of the host for a local driver).
    pub stamp_ns: u64,
    /// accel x, y, z (m/s^2, specific force: +9.81 on z when level and at rest), then gyro x,
    /// y, z (rad/s); body frame x forward, y left, z up. The project-wide axis order.
    pub values: [f32; AXES],
}

impl ImuSample {
    /// A sample from specific force (m/s^2) and body rates (rad/s).
    pub fn new(seq: u64, stamp_ns: u64, accel_mps2: [f32; 3], gyro_radps: [f32; 3]) -> ImuSample {
        let [ax, ay, az] = accel_mps2;
        let [gx, gy, gz] = gyro_radps;
        ImuSample {
            seq,
            stamp_ns,
            values: [ax, ay, az, gx, gy, gz],
        }
    }

    /// The specific force (m/s^2).
    #[inline]
    pub fn accel_mps2(&self) -> [f32; 3] {
        [self.values[0], self.values[1], self.values[2]]
    }

    /// The body rates (rad/s).
    #[inline]
    pub fn gyro_radps(&self) -> [f32; 3] {
        [self.values[3], self.values[4], self.values[5]]
    }
}

/// Why a [`SafetyCommand`] was published, in [`SafetyCommand::kind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CommandKind {
    /// The tick of a received sample: the policy stepped on it.
    Sample = 0,
    /// No new sample within the heartbeat interval, the stale deadline not reached: the last
    /// decision repeated (the policy was not stepped).
    Heartbeat = 1,
    /// No sample past the stale deadline: the policy's deadline check ran (EmergencyStop).
    Deadline = 2,
    /// No sample since start: EmergencyStop with `STALE_INPUT`, not latched.
    AwaitingInput = 3,
    /// The supervisor is shutting down: EmergencyStop, the last command it sends.
    Shutdown = 4,
    /// An operator's [`ResetRequest`] was accepted: the policy's decision right after the
    /// release (SlowDown, from where the holds step down). Sent at once, between ticks.
    Reset = 5,
}

impl CommandKind {
    /// The kind of a wire value.
    pub const fn from_u8(value: u8) -> Option<CommandKind> {
        match value {
            0 => Some(CommandKind::Sample),
            1 => Some(CommandKind::Heartbeat),
            2 => Some(CommandKind::Deadline),
            3 => Some(CommandKind::AwaitingInput),
            4 => Some(CommandKind::Shutdown),
            5 => Some(CommandKind::Reset),
            _ => None,
        }
    }
}

/// How the drive carries out a stop, in [`SafetyCommand::stop_profile`]: the rover profile's
/// choice (issue 31 chooses per family), never a command to drive on. Every profile ends at
/// speed 0; an unknown value is carried out as [`StopProfile::BrakeAndHold`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum StopProfile {
    /// Brake at once and hold (the default, and all version 3 supervisors send so far).
    BrakeAndHold = 0,
    /// A controlled stop at the rover profile's deceleration (a hard brake on a slope can
    /// itself slide or tip the rover).
    Controlled = 1,
    /// Crawl at most at the SlowDown ceiling down to a stop where the profile allows.
    Crawl = 2,
}

impl StopProfile {
    /// The profile of a wire value; an unknown one is [`StopProfile::BrakeAndHold`].
    pub const fn from_u8(value: u8) -> StopProfile {
        match value {
            1 => StopProfile::Controlled,
            2 => StopProfile::Crawl,
            _ => StopProfile::BrakeAndHold,
        }
    }
}

/// The supervisor's command to the motion controllers, every tick (also its heartbeat):
/// 96 bytes, alignment 8.
///
/// | offset | size | field         | type  | unit / meaning                                        |
/// |--------|------|---------------|-------|-------------------------------------------------------|
/// | 0      | 8    | `seq`         | `u64` | command sequence number, +1 per command, 0 first      |
/// | 8      | 8    | `stamp_ns`    | `u64` | supervisor CLOCK_MONOTONIC at publish, ns             |
/// | 16     | 8    | `run_id`      | `u64` | the supervisor run, nonzero, new at every start       |
/// | 24     | 8    | `sample_seq`  | `u64` | the last sample seen (this tick's for `Sample`)       |
/// | 32     | 8    | `cause_seq`   | `u64` | the sample at which the current level was raised      |
/// | 40     | 8    | `received_ns` | `u64` | CLOCK_MONOTONIC when `sample_seq` was received; 0 before the first |
/// | 48     | 4    | `cause`       | `u32` | cause bits of the level (`Cause`)                     |
/// | 52     | 4    | `active`      | `u32` | every cause bit raised on the tick                    |
/// | 56     | 4    | `speed_scale` | `f32` | 1.0, slow-down factor, 0.0                            |
/// | 60     | 4    | `permit_ns`   | `u32` | how long this command lets the drive move, ns         |
/// | 64     | 4    | `source_id`   | `u32` | black channel: the sender's role id (0: no keys yet)  |
/// | 68     | 4    | `key_epoch`   | `u32` | black channel: the key's epoch (0: no keys yet)       |
/// | 72     | 1    | `level`       | `u8`  | 0 Nominal, 1 Warning, 2 SlowDown, 3 EmergencyStop     |
/// | 73     | 1    | `requested`   | `u8`  | level requested before holds and latch                |
/// | 74     | 1    | `kind`        | `u8`  | [`CommandKind`]                                       |
/// | 75     | 1    | `version`     | `u8`  | [`WIRE_VERSION`]                                      |
/// | 76     | 1    | `stop_profile`| `u8`  | [`StopProfile`]: how a stop is carried out            |
/// | 77     | 3    | `reserved`    | `u8[3]` | 0                                                   |
/// | 80     | 16   | `mac`         | `u8[16]` | black channel: MAC over bytes 0..80 (0: no keys yet) |
///
/// A controller obeys it through the drive gate ([`tipguard_gate::Gate`], fed by
/// [`SafetyCommand::gate_view`]): one run id (a new one only with a fresh start, `seq` 0),
/// sequence numbers that never go back, one iceoryx2 origin, the speed of
/// [`SafetyCommand::speed_limit`] (never `speed_scale` as it is) and only while the command's
/// permit holds.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("TipguardSafetyCommandV3")]
#[repr(C)]
pub struct SafetyCommand {
    /// Command sequence number, +1 per command, 0 for a run's first; a controller sees lost
    /// commands by it, and a sequence that goes back is a stop.
    pub seq: u64,
    /// Supervisor CLOCK_MONOTONIC at publish (ns): comparable with the controller's own
    /// CLOCK_MONOTONIC on the same host.
    pub stamp_ns: u64,
    /// The supervisor run (`SupervisorStatus::run_id`), nonzero, new at every start.
    pub run_id: u64,
    /// Sequence number of the last sample seen (this tick's on [`CommandKind::Sample`]).
    pub sample_seq: u64,
    /// Sequence number of the sample at which the current level was raised.
    pub cause_seq: u64,
    /// The supervisor's CLOCK_MONOTONIC when sample `sample_seq` was received (ns), the tick's
    /// time input: with the samples, what an offline run needs to replay the decisions bit for
    /// bit. 0 before the first sample.
    pub received_ns: u64,
    /// Cause bits of the current level ([`Cause::bits`]).
    pub cause: u32,
    /// Every cause bit raised on the tick, whatever level it maps to.
    pub active: u32,
    /// Speed scale for the drive: 1.0, the configured slow-down factor, 0.0. Obey
    /// [`SafetyCommand::speed_limit`], which caps it by the level.
    pub speed_scale: f32,
    /// The drive permit (ns): how long after its stamp (and its receipt) this command lets
    /// the drive move; the gate caps it by its own deadline and stops the drive when it ends
    /// without a newer command. The supervisor grants its stale deadline
    /// (`sample_guard.stale_after_ms`): the silence after which it would stop the rover
    /// itself.
    pub permit_ns: u32,
    /// Black channel: the sender's configured role id; 0 until keys are deployed (issue 34).
    pub source_id: u32,
    /// Black channel: the epoch of the key the MAC is made with; 0 until keys are deployed.
    pub key_epoch: u32,
    /// Commanded [`Level`] as its stable `u8`.
    pub level: u8,
    /// Level requested on the tick before holds and the latch.
    pub requested: u8,
    /// [`CommandKind`] as `u8`.
    pub kind: u8,
    /// [`WIRE_VERSION`].
    pub version: u8,
    /// [`StopProfile`] as `u8`: how the drive carries out a stop (never a licence to move).
    pub stop_profile: u8,
    /// Zero.
    pub reserved: [u8; 3],
    /// Black channel: the message authentication code over every byte before it; zero until
    /// keys are deployed (issue 34).
    pub mac: [u8; MAC_LEN],
}

impl SafetyCommand {
    /// An EmergencyStop that no policy decided (awaiting input, shutdown); run id and receive
    /// time 0 until the publisher fills them.
    pub fn stop(seq: u64, stamp_ns: u64, sample_seq: u64, kind: CommandKind, cause: Cause) -> Self {
        SafetyCommand {
            seq,
            stamp_ns,
            run_id: 0,
            sample_seq,
            cause_seq: sample_seq,
            received_ns: 0,
            cause: cause.bits(),
            active: cause.bits(),
            speed_scale: 0.0,
            permit_ns: 0,
            source_id: 0,
            key_epoch: 0,
            level: Level::EmergencyStop.as_u8(),
            requested: Level::EmergencyStop.as_u8(),
            kind: kind as u8,
            version: WIRE_VERSION,
            stop_profile: StopProfile::BrakeAndHold as u8,
            reserved: [0; 3],
            mac: [0; MAC_LEN],
        }
    }

    /// The fields the drive gate judges ([`tipguard_gate::Gate::admit`]).
    pub fn gate_view(&self) -> tipguard_gate::Command {
        tipguard_gate::Command {
            run_id: self.run_id,
            seq: self.seq,
            stamp_ns: self.stamp_ns,
            permit_ns: self.permit_ns,
            speed_scale: self.speed_scale,
            level: self.level,
            kind: self.kind,
            version: self.version,
        }
    }

    /// The commanded level; an unknown wire value is an EmergencyStop (fail safe).
    pub fn level(&self) -> Level {
        Level::from_u8(self.level).unwrap_or(Level::EmergencyStop)
    }

    /// The command kind, `None` for an unknown wire value.
    pub fn kind(&self) -> Option<CommandKind> {
        CommandKind::from_u8(self.kind)
    }

    /// The fastest a controller may drive on this command, as a fraction of full speed in
    /// [0, 1]: the message's `speed_scale` capped by the ceiling of its level (Nominal and
    /// Warning 1.0, SlowDown `slow_down_ceiling`, EmergencyStop 0.0). 0.0, a stop, for
    /// anything a controller cannot trust: another [`WIRE_VERSION`], an unknown level or kind,
    /// a kind that is always a stop (deadline, awaiting input, shutdown) with another level,
    /// a scale that is NaN. `slow_down_ceiling` is the controller's own (default
    /// [`SLOW_DOWN_CEILING`]); a message can lower a speed, never raise it past its level.
    /// The drive gate's rule ([`tipguard_gate::speed_limit`]); the permit is the gate's.
    pub fn speed_limit(&self, slow_down_ceiling: f32) -> f32 {
        tipguard_gate::speed_limit(&self.gate_view(), slow_down_ceiling)
    }
}

/// What the supervisor reports every tick for monitors and logs: 352 bytes, alignment 8.
/// Per-axis arrays are in the sample order ax, ay, az, gx, gy, gz; residual figures are in the
/// model's normalised units. The offsets are in `include/tipguard.h`.
///
/// The last fields answer operator resets ([`ResetRequest`]): `run_id` and `stop_id` are what
/// a request must name, and `reset_request_id`, `reset_result` and `reset_cause` the answer to
/// the last request handled (a status is published at once after each one).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("TipguardSupervisorStatusV3")]
#[repr(C)]
pub struct SupervisorStatus {
    /// Status sequence number, +1 per status (offset 0).
    pub seq: u64,
    /// Supervisor monotonic clock at publish, ns (8).
    pub stamp_ns: u64,
    /// Last sample seen (16).
    pub sample_seq: u64,
    /// Samples ticked since start (24).
    pub ticks: u64,
    /// Samples rejected by the sample guard since start (32).
    pub samples_rejected: u64,
    /// Ticks over the compute budget since start (40).
    pub overruns_total: u64,
    /// Heap allocations on the tick thread since the loop started; 0 in a healthy build (48).
    pub heap_allocs: u64,
    /// Allocations on the tick thread served from the supervisor's fixed preallocated pool (56):
    /// iceoryx2 0.10 boxes a small shared state per loaned sample.
    pub pool_allocs: u64,
    /// Sample at which the last residual completed, [`NO_RESIDUAL`] before the first (64).
    pub residual_seq: u64,
    /// Last residual's MSE per axis, (normalised units)^2 (72).
    pub mse: [f32; AXES],
    /// Last residual's MAE per axis, normalised units (96).
    pub mae: [f32; AXES],
    /// MSE thresholds per axis (120).
    pub mse_threshold: [f32; AXES],
    /// MAE thresholds per axis (144).
    pub mae_threshold: [f32; AXES],
    /// Tilt guard's roll estimate, rad (168).
    pub roll_rad: f32,
    /// Tilt guard's pitch estimate, rad (172).
    pub pitch_rad: f32,
    /// Margin to the nearest static tip angle, rad (176).
    pub tilt_margin_rad: f32,
    /// Compute time of the last tick, receive to publish, ns (180).
    pub tick_ns: u32,
    /// Largest tick compute time since start, ns (184).
    pub tick_max_ns: u32,
    /// The per-tick compute budget, ns (188).
    pub budget_ns: u32,
    /// Last tick's time per stage ([`STAGE_NAMES`]), ns (192).
    pub stage_ns: [u32; STAGES],
    /// Largest time per stage since start, ns (212).
    pub stage_max_ns: [u32; STAGES],
    /// Consecutive overruns, as fed to the policy (232).
    pub consecutive_overruns: u32,
    /// Every cause bit raised on the last tick (236).
    pub active: u32,
    /// Sample-guard fault bits of the last sample (240).
    pub faults: u32,
    /// Accepted samples until the detector judges again, 0 while it judges (244).
    pub samples_until_judged: u32,
    /// Commanded level (248).
    pub level: u8,
    /// The wake-up mode: 0 WaitSet, 1 Listener, 2 busy poll (249).
    pub wake_mode: u8,
    /// [`ResetResult`] of the last reset request handled, as `u8`; 0 before the first (250).
    pub reset_result: u8,
    /// [`WIRE_VERSION`] (251).
    pub version: u8,
    /// [`Interlock`] as `u8` (252): 1 while the restart interlock holds the rover stopped
    /// until the operator's start.
    pub interlock: u8,
    /// [`LatchStoreState`] as `u8` (253): whether the durable latch store is written.
    pub latch_store: u8,
    /// Zero (254).
    pub reserved: [u8; 2],
    /// This supervisor run's identity: nonzero, different at every start (256). A
    /// [`ResetRequest`] must name it, so a request meant for an earlier run is refused.
    pub run_id: u64,
    /// The stop number (264): EmergencyStops entered (latched or protective), counted on
    /// from the rover's latch store across runs; the id of the current stop while the level
    /// is EmergencyStop (the last one's otherwise); 0 before the first. A [`ResetRequest`]
    /// must name the stop it acknowledges, so it can never clear a later one.
    pub stop_id: u64,
    /// `request_id` of the last reset request handled, 0 before the first (272).
    pub reset_request_id: u64,
    /// With [`ResetResult::CausePersists`]: the cause bits still requesting EmergencyStop;
    /// 0 otherwise (280).
    pub reset_cause: u32,
    /// Reset requests accepted since start (284).
    pub resets_accepted: u32,
    /// Hash of the effective policy the supervisor runs (thresholds from the model
    /// included), printed in full with it at start (288): a monitor sees which policy is in
    /// force.
    pub policy_hash: u64,
    /// The supervisor's CLOCK_MONOTONIC when sample `sample_seq` was received, ns; 0 before the
    /// first (296).
    pub received_ns: u64,
    /// Samples never judged since start (304): taken from the queue older than the stale
    /// deadline (a backlog after a stall, dropped unjudged), plus the sequence numbers missing
    /// at forward gaps (lost when the stall-sized queue overflowed, or never sent).
    pub samples_dropped: u64,
    /// The model's seal (312): the first 64 bits of its `content_sha256`, as the supervisor
    /// checked it at start; 0 from a peer that checked none.
    pub model_hash: u64,
    /// Content hash of the rover profile (320): 0 for now, also with a profile (where
    /// expected hashes live is issue 34's deployment design; the effective policy's hash
    /// already covers the profile's geometry).
    pub profile_hash: u64,
    /// Black channel: the sender's configured role id (328); 0 until keys are deployed.
    pub source_id: u32,
    /// Black channel: the key's epoch (332); 0 until keys are deployed.
    pub key_epoch: u32,
    /// Black channel: the MAC over bytes 0..336 (336); zero until keys are deployed.
    pub mac: [u8; MAC_LEN],
}

/// The restart interlock's state, in [`SupervisorStatus::interlock`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Interlock {
    /// No interlock: the run started after a clean shutdown, or the operator started it.
    None = 0,
    /// The last run did not end cleanly (a crash, kill, power cut): the rover stays stopped
    /// (`RESTART`) until the operator's start ([`ResetKind::Start`]).
    AwaitingStart = 1,
}

/// The durable latch store's state, in [`SupervisorStatus::latch_store`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum LatchStoreState {
    /// The store holds the current stop.
    Ok = 0,
    /// The store could not be read or written (`LATCH_STORE`).
    Failed = 1,
}

impl Default for SupervisorStatus {
    fn default() -> Self {
        SupervisorStatus {
            seq: 0,
            stamp_ns: 0,
            sample_seq: 0,
            ticks: 0,
            samples_rejected: 0,
            overruns_total: 0,
            heap_allocs: 0,
            pool_allocs: 0,
            residual_seq: NO_RESIDUAL,
            mse: [0.0; AXES],
            mae: [0.0; AXES],
            mse_threshold: [0.0; AXES],
            mae_threshold: [0.0; AXES],
            roll_rad: 0.0,
            pitch_rad: 0.0,
            tilt_margin_rad: 0.0,
            tick_ns: 0,
            tick_max_ns: 0,
            budget_ns: 0,
            stage_ns: [0; STAGES],
            stage_max_ns: [0; STAGES],
            consecutive_overruns: 0,
            active: 0,
            faults: 0,
            samples_until_judged: 0,
            level: Level::EmergencyStop.as_u8(),
            wake_mode: 0,
            reset_result: ResetResult::None as u8,
            version: WIRE_VERSION,
            interlock: Interlock::None as u8,
            latch_store: LatchStoreState::Ok as u8,
            reserved: [0; 2],
            run_id: 0,
            stop_id: 0,
            reset_request_id: 0,
            reset_cause: 0,
            resets_accepted: 0,
            policy_hash: 0,
            received_ns: 0,
            samples_dropped: 0,
            model_hash: 0,
            profile_hash: 0,
            source_id: 0,
            key_epoch: 0,
            mac: [0; MAC_LEN],
        }
    }
}

impl SupervisorStatus {
    /// The answer to the last reset request, `None` for an unknown wire value.
    pub fn reset_result(&self) -> Option<ResetResult> {
        ResetResult::from_u8(self.reset_result)
    }
}

/// An operator's request to release a latched EmergencyStop ([`ResetKind::Reset`]) or to lift
/// the restart interlock ([`ResetKind::Start`]): 64 bytes, alignment 8.
///
/// | offset | size | field        | type  | unit / meaning                                          |
/// |--------|------|--------------|-------|---------------------------------------------------------|
/// | 0      | 8    | `request_id` | `u64` | nonzero, unique per request; echoed in the status       |
/// | 8      | 8    | `run_id`     | `u64` | the supervisor run addressed (`SupervisorStatus::run_id`) |
/// | 16     | 8    | `stop_id`    | `u64` | the stop acknowledged (`SupervisorStatus::stop_id`)     |
/// | 24     | 8    | `stamp_ns`   | `u64` | the host's CLOCK_MONOTONIC when sent, ns                |
/// | 32     | 4    | `source_id`  | `u32` | black channel: the sender's role id (0: no keys yet)    |
/// | 36     | 4    | `key_epoch`  | `u32` | black channel: the key's epoch (0: no keys yet)         |
/// | 40     | 1    | `version`    | `u8`  | [`WIRE_VERSION`]; another is refused                    |
/// | 41     | 1    | `kind`       | `u8`  | [`ResetKind`]: 1 reset, 2 start; another is refused     |
/// | 42     | 6    | `reserved`   | `u8[6]` | 0                                                     |
/// | 48     | 16   | `mac`        | `u8[16]` | black channel: MAC over bytes 0..48 (0: no keys yet) |
///
/// A reset and a start are two acts: a start is refused unless the restart interlock holds
/// ([`ResetResult::NotInterlocked`]), and a reset is refused while it holds
/// ([`ResetResult::Interlocked`]): the operator first says the restarted supervisor may run,
/// then releases any stop it restored.
///
/// Why each field is there (a reset releases a stop, so every way a request could release the
/// wrong one is closed):
///
/// - `stop_id`: the request acknowledges one stop, the one the operator saw. A request that
///   waited in a queue, or is replayed, while that stop was released and a new one latched is
///   refused ([`ResetResult::StaleStop`]): it can never clear a later stop.
/// - `run_id`: stop ids restart at every supervisor start; a request for a stop of an earlier
///   run is refused ([`ResetResult::OtherRun`]).
/// - `stamp_ns`: a request older than the supervisor's maximum age (default 2 s), or stamped
///   after the supervisor's clock, is refused ([`ResetResult::Expired`]): a recorded request
///   replayed later cannot release even the stop it named. All processes on one host read the
///   same CLOCK_MONOTONIC.
/// - `request_id`: the answer names it (`SupervisorStatus::reset_request_id`), and the
///   supervisor refuses the id it handled last, and one it refused as stamped in the future
///   ([`ResetResult::Duplicate`]); 0 is refused ([`ResetResult::Invalid`]).
/// - `stamp_ns` again: the stamps of admitted requests rise, so a request stamped no later
///   than the last one admitted (an earlier request replayed, whatever its id) is refused
///   ([`ResetResult::Duplicate`]).
/// - `source_id`, `key_epoch`, `mac`: with keys deployed, a request whose MAC fails is refused
///   before anything else is judged ([`ResetResult::Unauthenticated`]; `tipguard_wire::auth`).
///
/// Then the policy decides: only a latched EmergencyStop is released
/// ([`ResetResult::NotLatched`]), and only when no source still requests EmergencyStop
/// ([`ResetResult::CausePersists`], stale input included). An accepted reset releases the stop
/// to SlowDown, from where the level steps down through the usual holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("TipguardResetRequestV3")]
#[repr(C)]
pub struct ResetRequest {
    /// Chosen by the requester, nonzero and unique per request (the CLI mixes its pid and
    /// clock); the supervisor's answer carries it in `SupervisorStatus::reset_request_id`.
    pub request_id: u64,
    /// `SupervisorStatus::run_id` of the supervisor addressed.
    pub run_id: u64,
    /// `SupervisorStatus::stop_id` of the EmergencyStop acknowledged.
    pub stop_id: u64,
    /// The host's CLOCK_MONOTONIC when the request was sent (ns).
    pub stamp_ns: u64,
    /// Black channel: the sender's configured role id; 0 until keys are deployed (issue 34).
    pub source_id: u32,
    /// Black channel: the key's epoch; 0 until keys are deployed.
    pub key_epoch: u32,
    /// [`WIRE_VERSION`].
    pub version: u8,
    /// [`ResetKind`] as `u8`.
    pub kind: u8,
    /// Zero.
    pub reserved: [u8; 6],
    /// Black channel: the MAC over every byte before it; zero until keys are deployed.
    pub mac: [u8; MAC_LEN],
}

impl ResetRequest {
    /// A reset ([`ResetKind::Reset`]) of this wire version.
    pub fn new(request_id: u64, run_id: u64, stop_id: u64, stamp_ns: u64) -> ResetRequest {
        ResetRequest::of_kind(ResetKind::Reset, request_id, run_id, stop_id, stamp_ns)
    }

    /// A request of `kind` of this wire version.
    pub fn of_kind(
        kind: ResetKind,
        request_id: u64,
        run_id: u64,
        stop_id: u64,
        stamp_ns: u64,
    ) -> ResetRequest {
        ResetRequest {
            request_id,
            run_id,
            stop_id,
            stamp_ns,
            source_id: 0,
            key_epoch: 0,
            version: WIRE_VERSION,
            kind: kind as u8,
            reserved: [0; 6],
            mac: [0; MAC_LEN],
        }
    }

    /// The request's kind, `None` for an unknown wire value.
    pub fn kind(&self) -> Option<ResetKind> {
        ResetKind::from_u8(self.kind)
    }
}

/// What a [`ResetRequest`] asks for, in [`ResetRequest::kind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ResetKind {
    /// Release the named latched EmergencyStop.
    Reset = 1,
    /// The deliberate start that lifts the restart interlock (the last run did not end
    /// cleanly).
    Start = 2,
}

impl ResetKind {
    /// The kind of a wire value.
    pub const fn from_u8(value: u8) -> Option<ResetKind> {
        match value {
            1 => Some(ResetKind::Reset),
            2 => Some(ResetKind::Start),
            _ => None,
        }
    }
}

/// The supervisor's answer to a [`ResetRequest`], in `SupervisorStatus::reset_result`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ResetResult {
    /// No request handled yet.
    None = 0,
    /// The stop was released to SlowDown.
    Accepted = 1,
    /// Refused: the level is not a latched EmergencyStop.
    NotLatched = 2,
    /// Refused: a source still requests EmergencyStop (`SupervisorStatus::reset_cause`).
    CausePersists = 3,
    /// Refused: the request names another stop than the current one (a stale or replayed
    /// request, or a stop the operator has not seen).
    StaleStop = 4,
    /// Refused: the request names another supervisor run.
    OtherRun = 5,
    /// Refused: the request is older than the maximum age, or stamped in the future.
    Expired = 6,
    /// Refused: the same request id as the last request handled (a duplicate delivery), an id
    /// refused before as stamped in the future, or a stamp no later than the last request
    /// admitted (an earlier request replayed).
    Duplicate = 7,
    /// Refused: request id 0.
    Invalid = 8,
    /// Refused: no IMU sample yet; the start-up stop lifts by itself when samples flow.
    AwaitingInput = 9,
    /// Refused: the request is of another [`WIRE_VERSION`].
    WrongVersion = 10,
    /// Refused: a reset while the restart interlock holds (start first).
    Interlocked = 11,
    /// Refused: a start without a restart interlock to lift.
    NotInterlocked = 12,
    /// Refused: an unknown request kind.
    UnknownKind = 13,
    /// Accepted: the start lifted the restart interlock.
    Started = 14,
    /// Refused: the request's black channel failed (unsigned, another role or key epoch, or a
    /// MAC that does not match): not the operator's (issue 34). Nothing else was judged.
    Unauthenticated = 15,
}

impl ResetResult {
    /// The result of a wire value.
    pub const fn from_u8(value: u8) -> Option<ResetResult> {
        match value {
            0 => Some(ResetResult::None),
            1 => Some(ResetResult::Accepted),
            2 => Some(ResetResult::NotLatched),
            3 => Some(ResetResult::CausePersists),
            4 => Some(ResetResult::StaleStop),
            5 => Some(ResetResult::OtherRun),
            6 => Some(ResetResult::Expired),
            7 => Some(ResetResult::Duplicate),
            8 => Some(ResetResult::Invalid),
            9 => Some(ResetResult::AwaitingInput),
            10 => Some(ResetResult::WrongVersion),
            11 => Some(ResetResult::Interlocked),
            12 => Some(ResetResult::NotInterlocked),
            13 => Some(ResetResult::UnknownKind),
            14 => Some(ResetResult::Started),
            15 => Some(ResetResult::Unauthenticated),
            _ => None,
        }
    }

    /// A short snake_case name (logs, the CLI).
    pub const fn name(self) -> &'static str {
        match self {
            ResetResult::None => "none",
            ResetResult::Accepted => "accepted",
            ResetResult::NotLatched => "not_latched",
            ResetResult::CausePersists => "cause_persists",
            ResetResult::StaleStop => "stale_stop",
            ResetResult::OtherRun => "other_run",
            ResetResult::Expired => "expired",
            ResetResult::Duplicate => "duplicate",
            ResetResult::Invalid => "invalid",
            ResetResult::AwaitingInput => "awaiting_input",
            ResetResult::WrongVersion => "wrong_version",
            ResetResult::Interlocked => "interlocked",
            ResetResult::NotInterlocked => "not_interlocked",
            ResetResult::UnknownKind => "unknown_kind",
            ResetResult::Started => "started",
            ResetResult::Unauthenticated => "unauthenticated",
        }
    }

    /// What it means, for a person.
    pub const fn describe(self) -> &'static str {
        match self {
            ResetResult::None => "no reset request handled yet",
            ResetResult::Accepted => "accepted: the emergency stop is released to slow_down",
            ResetResult::NotLatched => "refused: there is no latched emergency stop",
            ResetResult::CausePersists => "refused: the emergency stop's cause persists",
            ResetResult::StaleStop => {
                "refused: the request names another stop than the current one"
            }
            ResetResult::OtherRun => "refused: the request names another supervisor run",
            ResetResult::Expired => "refused: the request is too old (or stamped in the future)",
            ResetResult::Duplicate => {
                "refused: the request was already handled, or replays an earlier one"
            }
            ResetResult::Invalid => "refused: request id 0",
            ResetResult::AwaitingInput => {
                "refused: no IMU sample yet (that stop lifts by itself when samples flow)"
            }
            ResetResult::WrongVersion => "refused: the request is of another wire version",
            ResetResult::Interlocked => {
                "refused: the restart interlock holds; the operator's start comes first"
            }
            ResetResult::NotInterlocked => "refused: there is no restart interlock to lift",
            ResetResult::UnknownKind => "refused: an unknown request kind",
            ResetResult::Started => "accepted: the start lifted the restart interlock",
            ResetResult::Unauthenticated => {
                "refused: the request's MAC failed (no key, another key, or forged)"
            }
        }
    }
}
