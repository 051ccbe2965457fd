//! The offline check: a recorded run's commands and statuses reproduced bit for bit by the
//! supervisor's own loop ([`tipguard_core::Engine`] and its [`Tick`]), fed what the black box
//! says it was fed: every sample at its host receive time (so staleness, holds and dropped
//! backlogs replay), every silent wake-up and reset at its time, and every tick's recorded
//! compute time (so budget overruns, a fault the policy sees, replay too).
//!
//! # How a recording maps onto the loop's calls
//! The tick thread hands its records to the recorder in the order it makes them, so a run is a
//! sequence of steps, each one of the loop's calls and what it published:
//!
//! | records | call |
//! |---|---|
//! | IMU, then a `Sample` command and a status | [`Engine::on_sample`] (or `on_foreign_sample`) |
//! | IMU alone | the same call, which dropped the sample unjudged (older than the deadline) |
//! | `Heartbeat`, `Deadline` or `AwaitingInput` command, then a status | [`Engine::on_silence`] at the status's stamp |
//! | reset request, a `Reset` command if accepted, then a status | [`Engine::on_reset`] at the receive time |
//! | `Shutdown` command | [`Engine::finish`] |
//!
//! A sample's wake-up began at its receive time less the status's receive stage, and its tick
//! ended at the status's stamp: the replay's clock reads that end time, so the replayed tick
//! time is the recorded one exactly and a recorded overrun is an overrun again.
//!
//! # What is compared
//! Every field of every command and status, except what only the live host can know: a
//! command's publish stamp, the per-stage times and the allocation counters. Floats compare
//! by their recorded form, so a value non-finite on both sides is equal (JSON kept no NaN).

use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

use serde::Serialize;
use serde_json::Value;
use thiserror::Error;
use tipguard_core::{Engine, Host, LogEvent, Outbox, ResetGate, Stage, Tick};
use tipguard_wire::{CommandKind, ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

use crate::reader::RawMessage;
use crate::recorder::Record;

/// Command fields only the live host knows.
/// The black channel (`source_id`, `key_epoch`, `mac`) is the transport's: the replay has no
/// keys, and the MAC covers the live stamp.
const COMMAND_HOST_FIELDS: [&str; 4] = ["stamp_ns", "source_id", "key_epoch", "mac"];
/// Status fields only the live host knows.
const STATUS_HOST_FIELDS: [&str; 7] = [
    "stage_ns",
    "stage_max_ns",
    "heap_allocs",
    "pool_allocs",
    "source_id",
    "key_epoch",
    "mac",
];

/// What [`reproduce`] replayed, every output equal to the recorded one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Reproduction {
    /// Samples fed (judged or dropped).
    pub samples: u64,
    /// Of them, dropped unjudged as older than the stale deadline.
    pub dropped_stale: u64,
    /// Silent wake-ups (heartbeat, deadline, awaiting input).
    pub silences: u64,
    /// Reset requests.
    pub resets: u64,
    /// Of them, accepted.
    pub resets_accepted: u64,
    /// Commands compared.
    pub commands: u64,
    /// Statuses compared.
    pub statuses: u64,
    /// Ticks over their budget, replayed.
    pub overruns: u64,
    /// EmergencyStop commands among those compared (the shutdown's excluded).
    pub stops: u64,
    /// The run ended with its shutdown command (a killed supervisor's has none).
    pub shut_down: bool,
}

impl std::fmt::Display for Reproduction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "reproduced bit for bit: {} commands ({} EmergencyStop) and {} statuses from {} \
             samples ({} dropped stale), {} silent wake-ups, {} resets ({} accepted), {} overruns; {}",
            self.commands,
            self.stops,
            self.statuses,
            self.samples,
            self.dropped_stale,
            self.silences,
            self.resets,
            self.resets_accepted,
            self.overruns,
            if self.shut_down {
                "the run shut down cleanly"
            } else {
                "the recording ends without the shutdown (killed, or cut)"
            }
        )
    }
}

/// Why a recording could not be reproduced; each names the record (its index in the run,
/// counted from 0 over every file) and what was expected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ReproduceError {
    /// The recorder fell behind and dropped records: the recording is not the whole input.
    #[error(
        "the recording lost {count} records (the recorder fell behind; see /tipguard/blackbox): \
         it is not the whole input, so its decisions cannot be reproduced"
    )]
    Dropped {
        /// Records dropped, as the recorder counted them.
        count: u64,
    },
    /// A payload did not parse.
    #[error("record {index}: {problem}")]
    Parse {
        /// The record.
        index: u64,
        /// What is wrong.
        problem: String,
    },
    /// The records do not follow the loop's order (a record missing, or another program's).
    #[error("record {index}: found {found}, expected {expected}")]
    Unexpected {
        /// The record.
        index: u64,
        /// What was found.
        found: String,
        /// What the loop's order calls for there.
        expected: &'static str,
    },
    /// The model or the policy given is not the recorded run's.
    #[error(
        "the model and policy given are not the recorded run's: its {what} is {recorded}, \
         theirs {given} (give the run's --model and --policy)"
    )]
    NotTheRunsConfig {
        /// `policy hash` or `thresholds`.
        what: &'static str,
        /// As recorded.
        recorded: String,
        /// As built from the files given.
        given: String,
    },
    /// The replay published something else than the run did.
    #[error(
        "record {index}: the replayed {message} differs from the recorded one in `{field}`: \
         recorded {recorded}, replayed {replayed}"
    )]
    Differs {
        /// The first record of the step that differs.
        index: u64,
        /// `command` or `status` (with its position in the step).
        message: String,
        /// The first differing field.
        field: String,
        /// Its recorded value.
        recorded: String,
        /// Its replayed value.
        replayed: String,
    },
}

/// One of the loop's calls and what the run published for it.
enum Step {
    Sample {
        sample: ImuSample,
        received_ns: u64,
        foreign: bool,
        published: Option<(SafetyCommand, SupervisorStatus)>,
    },
    Silence(SafetyCommand, SupervisorStatus),
    Reset {
        request: ResetRequest,
        received_ns: u64,
        forged: bool,
        command: Option<SafetyCommand>,
        status: SupervisorStatus,
    },
    Shutdown(SafetyCommand),
}

impl Step {
    fn status(&self) -> Option<&SupervisorStatus> {
        match self {
            Step::Sample { published, .. } => published.as_ref().map(|(_, s)| s),
            Step::Silence(_, s) | Step::Reset { status: s, .. } => Some(s),
            Step::Shutdown(_) => None,
        }
    }
}

/// The records of a run as the loop's steps.
struct Steps<I: Iterator<Item = RawMessage>> {
    messages: I,
    next: Option<(u64, Record)>,
    index: u64,
}

impl<I: Iterator<Item = RawMessage>> Steps<I> {
    /// The next record, skipping the recorder's own notes; a drop is an error.
    fn pull(&mut self) -> Result<Option<(u64, Record)>, ReproduceError> {
        if let Some(next) = self.next.take() {
            return Ok(Some(next));
        }
        for message in self.messages.by_ref() {
            let index = self.index;
            self.index += 1;
            if let Some(count) = message.records_dropped()
                && count > 0
            {
                return Err(ReproduceError::Dropped { count });
            }
            match message.record() {
                Ok(Some(record)) => return Ok(Some((index, record))),
                Ok(None) => {}
                Err(problem) => return Err(ReproduceError::Parse { index, problem }),
            }
        }
        Ok(None)
    }

    fn peek(&mut self) -> Result<Option<&Record>, ReproduceError> {
        if self.next.is_none() {
            self.next = self.pull()?;
        }
        Ok(self.next.as_ref().map(|(_, r)| r))
    }

    /// The next record if it is a command of `kind`.
    fn command_of(&mut self, kind: CommandKind) -> Result<Option<SafetyCommand>, ReproduceError> {
        match self.peek()? {
            Some(Record::Command(c)) if c.kind() == Some(kind) => {
                let c = *c;
                self.next = None;
                Ok(Some(c))
            }
            _ => Ok(None),
        }
    }

    /// The next record, which must be a status; `None` at the end of the recording (a killed
    /// run's last step, whose status was never synced).
    fn status(&mut self, after: &'static str) -> Result<Option<SupervisorStatus>, ReproduceError> {
        match self.pull()? {
            Some((_, Record::Status(s))) => Ok(Some(s)),
            Some((index, other)) => Err(ReproduceError::Unexpected {
                index,
                found: describe(&other),
                expected: after,
            }),
            None => Ok(None),
        }
    }

    /// The next step and the index of its first record, or `None` at the end. A step cut by
    /// the end of the recording (a killed run's: a sample with nothing after it, a command
    /// without its status) ends the run there.
    fn step(&mut self) -> Result<Option<(u64, Step)>, ReproduceError> {
        let Some((index, record)) = self.pull()? else {
            return Ok(None);
        };
        let step = match record {
            Record::Imu {
                sample,
                received_ns,
                foreign,
            } => {
                if self.peek()?.is_none() {
                    // The last record: whether it was judged is not recorded.
                    return Ok(None);
                }
                let published = match self.command_of(CommandKind::Sample)? {
                    Some(command) => {
                        let after = "the status of a sample's tick after its command";
                        let Some(status) = self.status(after)? else {
                            return Ok(None);
                        };
                        Some((command, status))
                    }
                    None => None,
                };
                Step::Sample {
                    sample,
                    received_ns,
                    foreign,
                    published,
                }
            }
            Record::Command(command) => match command.kind() {
                Some(
                    CommandKind::Heartbeat | CommandKind::Deadline | CommandKind::AwaitingInput,
                ) => {
                    let after = "the status of a silent wake-up after its command";
                    let Some(status) = self.status(after)? else {
                        return Ok(None);
                    };
                    Step::Silence(command, status)
                }
                Some(CommandKind::Shutdown) => Step::Shutdown(command),
                _ => {
                    return Err(ReproduceError::Unexpected {
                        index,
                        found: describe(&record),
                        expected: EXPECTED_STEP,
                    });
                }
            },
            Record::Reset {
                request,
                received_ns,
                forged,
            } => {
                let command = self.command_of(CommandKind::Reset)?;
                let Some(status) = self.status("the status answering a reset request")? else {
                    return Ok(None);
                };
                Step::Reset {
                    request,
                    received_ns,
                    forged,
                    command,
                    status,
                }
            }
            Record::Status(_) => {
                return Err(ReproduceError::Unexpected {
                    index,
                    found: describe(&record),
                    expected: EXPECTED_STEP,
                });
            }
        };
        Ok(Some((index, step)))
    }
}

/// What may begin a step.
const EXPECTED_STEP: &str = "a sample, a silent wake-up's command, a reset or the shutdown";

fn describe(record: &Record) -> String {
    match record {
        Record::Imu { sample, .. } => format!("IMU sample {}", sample.seq),
        Record::Command(c) => match c.kind() {
            Some(kind) => format!("a {kind:?} command (seq {})", c.seq),
            None => format!("a command of unknown kind {} (seq {})", c.kind, c.seq),
        },
        Record::Status(s) => format!("a status (seq {})", s.seq),
        Record::Reset { request, .. } => format!("reset request {}", request.request_id),
    }
}

/// The replay's host: a clock the replay sets before each call.
struct ReplayClock(Rc<Cell<u64>>);

impl Host for ReplayClock {
    /// # Real-time
    /// Not on a real-time path (offline); reads a cell.
    fn now_ns(&mut self) -> u64 {
        self.0.get()
    }
}

/// What the replayed loop published for one step.
#[derive(Default)]
struct Collected {
    commands: Vec<SafetyCommand>,
    statuses: Vec<SupervisorStatus>,
}

impl Outbox for Collected {
    /// # Real-time
    /// Not on a real-time path (offline); pushes to a vector.
    fn send_command(&mut self, command: &SafetyCommand) {
        self.commands.push(*command);
    }

    /// # Real-time
    /// Not on a real-time path (offline); pushes to a vector.
    fn send_status(&mut self, status: &SupervisorStatus) {
        self.statuses.push(*status);
    }

    /// # Real-time
    /// Not on a real-time path (offline); log events are not compared.
    fn log(&mut self, _event: LogEvent) {}
    /// No durable latch store in a reproduction: it starts as the recorded run did.
    fn persist_latch(&mut self, _latch: &tipguard_core::LatchRecord) -> bool {
        true
    }
    fn latch_store_failed(&self) -> bool {
        false
    }
}

/// Replays `messages` (a run's, in file order, from its first file) through a fresh loop
/// built on `tick`, with reset requests checked for `reset_max_age_ns`, and checks that every
/// command and status it publishes is the recorded one.
///
/// # Errors
/// [`ReproduceError`]: the first difference, a record out of the loop's order, records the
/// recorder dropped, or a tick whose policy or thresholds are not the run's.
pub fn reproduce(
    messages: impl IntoIterator<Item = RawMessage>,
    tick: Tick,
    reset_max_age_ns: u64,
) -> Result<Reproduction, ReproduceError> {
    let mut steps = Steps {
        messages: messages.into_iter(),
        next: None,
        index: 0,
    };
    // The loop's fixed status fields are in every status: take them from the first.
    let mut pending = VecDeque::new();
    let fixed = loop {
        match steps.step()? {
            Some(step) => {
                let status = step.1.status().copied();
                pending.push_back(step);
                if let Some(status) = status {
                    break status;
                }
            }
            None => return Ok(Reproduction::default()),
        }
    };
    check_config(&tick, &fixed)?;
    let clock = Rc::new(Cell::new(0));
    let status = SupervisorStatus {
        mse_threshold: fixed.mse_threshold,
        mae_threshold: fixed.mae_threshold,
        budget_ns: fixed.budget_ns,
        wake_mode: fixed.wake_mode,
        policy_hash: fixed.policy_hash,
        model_hash: fixed.model_hash,
        ..SupervisorStatus::default()
    };
    let mut engine = Some(Engine::new(
        tick,
        Collected::default(),
        ReplayClock(Rc::clone(&clock)),
        ResetGate::new(fixed.run_id, reset_max_age_ns),
        u64::from(fixed.budget_ns),
        status,
    ));
    let mut done = Reproduction::default();
    loop {
        let (index, step) = match pending.pop_front() {
            Some(step) => step,
            None => match steps.step()? {
                Some(step) => step,
                None => break,
            },
        };
        let Some(live) = engine.as_mut() else {
            return Err(ReproduceError::Unexpected {
                index,
                found: "a record".to_owned(),
                expected: "nothing after the shutdown command",
            });
        };
        let (commands, statuses): (Vec<SafetyCommand>, Vec<SupervisorStatus>) = match &step {
            Step::Sample {
                sample,
                received_ns,
                foreign,
                published,
            } => {
                done.samples += 1;
                let (start_ns, end_ns) = match published {
                    Some((_, status)) => (
                        received_ns
                            .saturating_sub(u64::from(status.stage_ns[Stage::Receive as usize])),
                        status.stamp_ns,
                    ),
                    None => (*received_ns, *received_ns),
                };
                clock.set(end_ns);
                if *foreign {
                    live.on_foreign_sample(sample, start_ns, *received_ns);
                } else if !live.on_sample(sample, start_ns, *received_ns) {
                    done.dropped_stale += 1;
                }
                published.map_or((vec![], vec![]), |(c, s)| (vec![c], vec![s]))
            }
            Step::Silence(command, status) => {
                done.silences += 1;
                clock.set(status.stamp_ns);
                live.on_silence(status.stamp_ns);
                (vec![*command], vec![*status])
            }
            Step::Reset {
                request,
                received_ns,
                forged,
                command,
                status,
            } => {
                done.resets += 1;
                clock.set(*received_ns);
                if *forged {
                    live.on_forged_reset(request, *received_ns);
                } else {
                    live.on_reset(request, *received_ns);
                }
                (command.iter().copied().collect(), vec![*status])
            }
            Step::Shutdown(command) => {
                let (_, outbox) = engine.take().expect("checked above").finish();
                done.shut_down = true;
                compare_step(index, &[*command], &[], outbox)?;
                done.commands += 1;
                continue;
            }
        };
        let replayed = std::mem::take(live.outbox());
        compare_step(index, &commands, &statuses, replayed)?;
        done.commands += commands.len() as u64;
        done.statuses += statuses.len() as u64;
        done.stops += commands
            .iter()
            .filter(|c| c.level == tipguard_wire::Level::EmergencyStop.as_u8())
            .count() as u64;
        if let Some(last) = statuses.last() {
            done.overruns = last.overruns_total;
            done.resets_accepted = u64::from(last.resets_accepted);
        }
    }
    Ok(done)
}

/// The tick given must be the run's: its model's seal (when both know it), policy hash and
/// thresholds are in every status.
fn check_config(tick: &Tick, recorded: &SupervisorStatus) -> Result<(), ReproduceError> {
    if recorded.model_hash != 0
        && tick.model_hash() != 0
        && tick.model_hash() != recorded.model_hash
    {
        return Err(ReproduceError::NotTheRunsConfig {
            what: "model seal",
            recorded: format!("{:#018x}", recorded.model_hash),
            given: format!("{:#018x}", tick.model_hash()),
        });
    }
    if tick.policy_hash() != recorded.policy_hash {
        return Err(ReproduceError::NotTheRunsConfig {
            what: "policy hash",
            recorded: format!("{:#018x}", recorded.policy_hash),
            given: format!("{:#018x}", tick.policy_hash()),
        });
    }
    let (mse, mae) = tick.thresholds();
    let bits = |a: &[f32]| a.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    if bits(&mse) != bits(&recorded.mse_threshold) || bits(&mae) != bits(&recorded.mae_threshold) {
        return Err(ReproduceError::NotTheRunsConfig {
            what: "thresholds",
            recorded: format!(
                "mse {:?}, mae {:?}",
                recorded.mse_threshold, recorded.mae_threshold
            ),
            given: format!("mse {mse:?}, mae {mae:?}"),
        });
    }
    Ok(())
}

/// The replayed step's outputs against the recorded ones.
fn compare_step(
    index: u64,
    commands: &[SafetyCommand],
    statuses: &[SupervisorStatus],
    replayed: Collected,
) -> Result<(), ReproduceError> {
    let count = |message: &str, recorded: usize, replayed: usize| ReproduceError::Differs {
        index,
        message: format!("step's {message}s"),
        field: "count".to_owned(),
        recorded: recorded.to_string(),
        replayed: replayed.to_string(),
    };
    if commands.len() != replayed.commands.len() {
        return Err(count("command", commands.len(), replayed.commands.len()));
    }
    if statuses.len() != replayed.statuses.len() {
        return Err(count("status", statuses.len(), replayed.statuses.len()));
    }
    for (recorded, replayed) in commands.iter().zip(&replayed.commands) {
        first_difference(index, "command", recorded, replayed, &COMMAND_HOST_FIELDS)?;
    }
    for (recorded, replayed) in statuses.iter().zip(&replayed.statuses) {
        first_difference(index, "status", recorded, replayed, &STATUS_HOST_FIELDS)?;
    }
    Ok(())
}

/// The first field, in the wire's order, in which two messages differ, host-only fields aside.
fn first_difference<T: Serialize>(
    index: u64,
    message: &str,
    recorded: &T,
    replayed: &T,
    host_fields: &[&str],
) -> Result<(), ReproduceError> {
    let (Ok(Value::Object(a)), Ok(Value::Object(b))) = (
        serde_json::to_value(recorded),
        serde_json::to_value(replayed),
    ) else {
        return Err(ReproduceError::Parse {
            index,
            problem: format!("a {message} does not encode as a JSON object"),
        });
    };
    for (field, value) in &a {
        if host_fields.contains(&field.as_str()) {
            continue;
        }
        let theirs = b.get(field).unwrap_or(&Value::Null);
        if value != theirs {
            return Err(ReproduceError::Differs {
                index,
                message: message.to_owned(),
                field: field.clone(),
                recorded: value.to_string(),
                replayed: theirs.to_string(),
            });
        }
    }
    Ok(())
}
