//! `tipguard reset`: an operator's reset of a latched EmergencyStop, or with `--start` the
//! operator's start that lifts the restart interlock (the supervisor's last run did not end
//! cleanly). It reads the supervisor's status (its run id and current stop), sends one
//! `ResetRequest` of that kind acknowledging that stop (or the stop given with `--stop-id`),
//! waits a bounded time for the status that answers it, and prints the answer. Exit 0 when
//! the stop was released; non-zero when the supervisor refused (the reason printed: the cause
//! persists, no latched stop, another stop, the interlock wants a start, ...) or did not answer
//! in time.
//!
//! The safety checks are the supervisor's (`tipguard_core::reset`); this command only
//! names what the operator saw, so a request can never release a stop it did not see.

use std::time::{Duration, Instant};

use tipguard_ipc::{
    Endpoint, NodeError, PublishError, PublisherError, ServiceNames, Subscriber, SubscriberError,
    Topic, Waiter, WaiterError, WakeMode, new_waitset,
};
use tipguard_supervisor::rt::monotonic_ns;
use tipguard_wire::auth::{
    KeyError, MacKey, RESET_KEY_FILE, STATUS_KEY_FILE, sign, source, verify,
};
use tipguard_wire::{Cause, Level};
use tipguard_wire::{
    Interlock, ResetKind, ResetRequest, ResetResult, SafetyCommand, SupervisorStatus,
};

/// Arguments of `tipguard reset`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Service prefix: PREFIX/status, PREFIX/reset (the supervisor's `--prefix`).
    #[arg(long, default_value = "tipguard")]
    prefix: String,
    /// Acknowledge this stop (the status's `stop_id`); default: the stop the supervisor reports
    /// now. A request for any other stop than the current one is refused.
    #[arg(long)]
    stop_id: Option<u64>,
    /// Seconds to wait for the supervisor's status, and again for its answer.
    #[arg(long, default_value_t = 5.0, value_parser = crate::flags::timeout_s)]
    timeout_s: f64,
    /// Send the operator's start instead of a reset: it lifts the restart interlock (status
    /// `interlock` 1, cause RESTART: the last run did not end cleanly), and is refused
    /// without one; a reset is refused while it holds.
    #[arg(long)]
    start: bool,
    /// The black channel (issue 34): a directory with reset.key (signs the request) and
    /// status.key (a status whose MAC fails is ignored), the supervisor's keys of the same
    /// names. Without it the request goes unsigned, which a supervisor with `--keys` refuses.
    #[arg(long, value_name = "DIR")]
    keys: Option<std::path::PathBuf>,
}

/// Why `tipguard reset` failed.
#[derive(Debug, thiserror::Error)]
pub enum ResetCommandError {
    /// The node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// A subscriber could not be created.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// The reset publisher could not be created.
    #[error(transparent)]
    Publisher(#[from] PublisherError),
    /// The wake-up could not be set up.
    #[error(transparent)]
    Waiter(#[from] WaiterError),
    /// `--keys`: a key is missing, open to every user or not a key.
    #[error("--keys: {0}")]
    Key(#[from] KeyError),
    /// Statuses came, but none passed the black channel.
    #[error(
        "no authenticated supervisor status on {service:?} within {timeout_s} s ({ignored} \
         ignored: their MAC failed under {STATUS_KEY_FILE}): another key, a supervisor without \
         --keys, or a forger"
    )]
    NoAuthenticStatus {
        /// The status service.
        service: String,
        /// How long it waited.
        timeout_s: f64,
        /// Statuses whose MAC failed.
        ignored: u64,
    },
    /// Sending the request failed.
    #[error("cannot send the reset request on {service:?}: {source}")]
    Publish {
        /// The reset service.
        service: String,
        /// Why.
        source: PublishError,
    },
    /// No supervisor status arrived.
    #[error(
        "no supervisor status on {service:?} within {timeout_s} s: is the supervisor running with this prefix?"
    )]
    NoSupervisor {
        /// The status service.
        service: String,
        /// How long it waited.
        timeout_s: f64,
    },
    /// The supervisor did not answer the request.
    #[error("no answer to reset request {request_id:#018x} within {timeout_s} s")]
    NoAnswer {
        /// The request's id.
        request_id: u64,
        /// How long it waited.
        timeout_s: f64,
    },
    /// The supervisor refused the reset.
    #[error("reset of stop #{stop_id} {}{}", result_text(*.result), cause_text(*.cause))]
    Refused {
        /// The stop acknowledged.
        stop_id: u64,
        /// The supervisor's answer (`None`: an unknown wire value).
        result: Option<ResetResult>,
        /// The causes that persist, with [`ResetResult::CausePersists`].
        cause: Cause,
    },
}

fn result_text(result: Option<ResetResult>) -> &'static str {
    result.map_or("refused (an answer this tipguard does not know)", |r| {
        r.describe()
    })
}

fn cause_text(cause: Cause) -> String {
    if cause.is_empty() {
        String::new()
    } else {
        format!(" ({cause})")
    }
}

/// Statuses whose MAC failed, none authentic, after which `tipguard reset --keys` stops waiting.
const STATUSES_BEFORE_GIVING_UP: u64 = 50;

/// A request id no other request shares: this process's id and the host clock, mixed.
fn request_id() -> u64 {
    let mut z = monotonic_ns() ^ (u64::from(std::process::id()) << 32);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)).max(1)
}

/// Receives from `subscriber` until `done` takes a message, or `timeout` passes or `give_up`
/// says so; the message.
fn wait_for<T: Topic>(
    subscriber: &Subscriber<T>,
    timeout: Duration,
    mut done: impl FnMut(&T) -> bool,
    give_up: impl Fn() -> bool,
) -> Result<Option<T>, ResetCommandError> {
    let waitset = new_waitset()?;
    let waiter = Waiter::new(WakeMode::Listener, subscriber, &waitset)?;
    let start = Instant::now();
    loop {
        // A failed receive is like no message: the deadline still ends the wait.
        while let Ok(Some(message)) = subscriber.receive() {
            // A copy out of shared memory first: it is checked (its MAC too) and used as one.
            let message = *message;
            if done(&message) {
                return Ok(Some(message));
            }
        }
        let Some(left) = timeout.checked_sub(start.elapsed()).filter(|_| !give_up()) else {
            return Ok(None);
        };
        let _ = waiter.wait(left.min(Duration::from_millis(50)));
    }
}

/// Runs `tipguard reset`.
pub fn run(args: Args) -> Result<(), ResetCommandError> {
    let timeout = Duration::from_secs_f64(args.timeout_s);
    let endpoint = Endpoint::new("tipguard-reset", ServiceNames::with_prefix(&args.prefix))?;
    let statuses = endpoint.subscriber::<SupervisorStatus>()?;
    let commands = endpoint.subscriber::<SafetyCommand>()?;
    let requests = endpoint.publisher::<ResetRequest>()?;
    let keys = match &args.keys {
        Some(dir) => Some((
            MacKey::load(&dir.join(RESET_KEY_FILE))?,
            MacKey::load(&dir.join(STATUS_KEY_FILE))?,
        )),
        None => None,
    };
    // With keys, only a status the supervisor signed names the run and stop to acknowledge.
    let ignored = std::cell::Cell::new(0u64);
    let authentic = |s: &SupervisorStatus| {
        let ok = keys
            .as_ref()
            .is_none_or(|(_, status_key)| verify(s, status_key, source::SUPERVISOR).is_ok());
        if !ok {
            ignored.set(ignored.get() + 1);
        }
        ok
    };

    // Statuses that keep failing their MAC say enough: another key, or no keys at the
    // supervisor (it publishes one at least every heartbeat; 50 is half a second at 100 Hz).
    let status = wait_for(&statuses, timeout, authentic, || {
        ignored.get() >= STATUSES_BEFORE_GIVING_UP
    })?
    .ok_or_else(|| {
        if ignored.get() > 0 {
            ResetCommandError::NoAuthenticStatus {
                service: statuses.service().to_owned(),
                timeout_s: args.timeout_s,
                ignored: ignored.get(),
            }
        } else {
            ResetCommandError::NoSupervisor {
                service: statuses.service().to_owned(),
                timeout_s: args.timeout_s,
            }
        }
    })?;
    // The last command, for the stop's cause: the supervisor commands before every status,
    // so it comes within the same bound (a late subscriber gets it on the next publish).
    let command = wait_for(&commands, timeout, |_| true, || false)?;
    let command = commands.receive_latest().ok().flatten().or(command);
    // The freshest status: what the request acknowledges.
    let status = statuses
        .receive_latest()
        .ok()
        .flatten()
        .filter(|s| authentic(s))
        .unwrap_or(status);
    let level = Level::from_u8(status.level).map_or("unknown", Level::name);
    let stop_id = args.stop_id.unwrap_or(status.stop_id);
    match command {
        Some(c) if c.level() == Level::EmergencyStop => println!(
            "supervisor run {:#018x}: {level}, stop #{}, cause {} since sample {}",
            status.run_id,
            status.stop_id,
            Cause::from_bits(c.cause).unwrap_or(Cause::ALL),
            c.cause_seq
        ),
        _ => println!(
            "supervisor run {:#018x}: {level}, stop #{}",
            status.run_id, status.stop_id
        ),
    }

    if status.interlock == Interlock::AwaitingStart as u8 && !args.start {
        println!(
            "the restart interlock holds (the last run did not end cleanly): a reset is \
             refused; once the rover is safe to drive, send the start: tipguard reset --start"
        );
    }
    let (kind, what) = if args.start {
        (ResetKind::Start, "start")
    } else {
        (ResetKind::Reset, "reset")
    };
    let mut request =
        ResetRequest::of_kind(kind, request_id(), status.run_id, stop_id, monotonic_ns());
    if let Some((reset_key, _)) = &keys {
        sign(&mut request, reset_key, source::OPERATOR);
    }
    requests
        .publish(&request)
        .map_err(|source| ResetCommandError::Publish {
            service: requests.service().to_owned(),
            source,
        })?;
    println!(
        "sent {what} request {:#018x} acknowledging stop #{stop_id}",
        request.request_id
    );

    let answer = wait_for(
        &statuses,
        timeout,
        |s| s.run_id == request.run_id && s.reset_request_id == request.request_id && authentic(s),
        || false,
    )?
    .ok_or(ResetCommandError::NoAnswer {
        request_id: request.request_id,
        timeout_s: args.timeout_s,
    })?;
    let result = answer.reset_result();
    if let Some(done @ (ResetResult::Accepted | ResetResult::Started)) = result {
        println!(
            "{what} of stop #{stop_id} {}; level now {}",
            done.describe(),
            Level::from_u8(answer.level).map_or("unknown", Level::name)
        );
        return Ok(());
    }
    Err(ResetCommandError::Refused {
        stop_id,
        result,
        cause: Cause::from_bits(answer.reset_cause).unwrap_or(Cause::ALL),
    })
}
