//! Typed publishers and subscribers over iceoryx2, each paired with the wake-up event of its
//! service, and the [`Waiter`] that sleeps until a sample arrives.

use core::fmt::Debug;
use core::time::Duration;
use std::time::Instant;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher as IoxPublisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::waitset::WaitSetRunResult;

use crate::error::{
    NodeError, OpenServiceError, PublishError, PublisherError, ReceiveError, SubscriberError,
    WaitError, WaiterError,
};
use crate::services::{
    COMMAND_SETTINGS, IMU_SETTINGS, RESET_SETTINGS, STATUS_SETTINGS, ServiceNames, ServiceSettings,
};
use tipguard_wire::{ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

/// A message type with its service: which name of [`ServiceNames`] it travels on and the
/// settings every process opens that service with.
pub trait Topic: Debug + Copy + ZeroCopySend + 'static {
    /// Resources of the service (the same in every process).
    const SETTINGS: ServiceSettings;
    /// The service name for this message.
    fn service_name(names: &ServiceNames) -> &str;
}

impl Topic for ImuSample {
    const SETTINGS: ServiceSettings = IMU_SETTINGS;
    fn service_name(names: &ServiceNames) -> &str {
        &names.imu
    }
}

impl Topic for SafetyCommand {
    const SETTINGS: ServiceSettings = COMMAND_SETTINGS;
    fn service_name(names: &ServiceNames) -> &str {
        &names.command
    }
}

impl Topic for SupervisorStatus {
    const SETTINGS: ServiceSettings = STATUS_SETTINGS;
    fn service_name(names: &ServiceNames) -> &str {
        &names.status
    }
}

impl Topic for ResetRequest {
    const SETTINGS: ServiceSettings = RESET_SETTINGS;
    fn service_name(names: &ServiceNames) -> &str {
        &names.reset
    }
}

/// A received sample: a zero-copy view into shared memory (`*sample` is the message); the
/// chunk returns to its publisher when the sample is dropped.
pub type Received<T> = Sample<ipc::Service, T, ()>;

/// A topic's service name and its publish-subscribe and event port factories.
type Services<T> = (
    String,
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
);

/// One process's attachment to the tipguard services: an iceoryx2 node and the service names.
///
/// Signal handling is left to the application (iceoryx2's own handlers are disabled), so a
/// tool keeps the default SIGINT behaviour and the supervisor installs its own.
#[derive(Debug)]
pub struct Endpoint {
    node: Node<ipc::Service>,
    names: ServiceNames,
}

impl Endpoint {
    /// A node named `node_name` (shown by iceoryx2's tools; an invalid name is left out).
    ///
    /// # Errors
    /// [`NodeError`] when iceoryx2 cannot create the node (no shared memory, say).
    pub fn new(node_name: &str, names: ServiceNames) -> Result<Endpoint, NodeError> {
        let mut builder = NodeBuilder::new()
            .config(crate::iceoryx2_config())
            .signal_handling_mode(SignalHandlingMode::Disabled);
        if let Ok(name) = NodeName::new(node_name) {
            builder = builder.name(&name);
        }
        let node = builder
            .create::<ipc::Service>()
            .map_err(|source| NodeError {
                name: node_name.to_owned(),
                source,
            })?;
        Ok(Endpoint { node, names })
    }

    /// The service names in use.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    fn services<T: Topic>(&self) -> Result<Services<T>, OpenServiceError> {
        let service = T::service_name(&self.names).to_owned();
        let name: ServiceName =
            service
                .as_str()
                .try_into()
                .map_err(|_| OpenServiceError::InvalidName {
                    name: service.clone(),
                })?;
        let s = T::SETTINGS;
        let pubsub = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(s.max_publishers)
            .max_subscribers(s.max_subscribers)
            .subscriber_max_buffer_size(s.buffer_size)
            .history_size(s.history_size)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|source| OpenServiceError::PublishSubscribe {
                service: service.clone(),
                source,
            })?;
        check_settings(&service, pubsub.static_config(), &s)?;
        let event = self
            .node
            .service_builder(&name)
            .event()
            .open_or_create()
            .map_err(|source| OpenServiceError::Event {
                service: service.clone(),
                source,
            })?;
        Ok((service, pubsub, event))
    }

    /// A publisher of `T` on its service.
    ///
    /// # Errors
    /// [`PublisherError::AlreadyPublished`] when the service has its maximum of publishers (for
    /// [`SafetyCommand`]: one, so a second supervisor is refused); others as named.
    pub fn publisher<T: Topic>(&self) -> Result<Publisher<T>, PublisherError> {
        let (service, pubsub, event) = self.services::<T>()?;
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(|source| match source {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    PublisherError::AlreadyPublished {
                        service: service.clone(),
                        max: T::SETTINGS.max_publishers,
                    }
                }
                source => PublisherError::Create {
                    service: service.clone(),
                    source,
                },
            })?;
        let notifier =
            event
                .notifier_builder()
                .create()
                .map_err(|source| PublisherError::Notifier {
                    service: service.clone(),
                    source,
                })?;
        Ok(Publisher {
            publisher,
            notifier,
            service,
        })
    }

    /// A subscriber of `T` on its service, with the listener of its wake-up event; its queue
    /// is the service's largest ([`ServiceSettings::buffer_size`](crate::ServiceSettings)).
    ///
    /// # Errors
    /// [`SubscriberError`] naming the service and iceoryx2's reason.
    pub fn subscriber<T: Topic>(&self) -> Result<Subscriber<T>, SubscriberError> {
        self.subscriber_with_queue(T::SETTINGS.buffer_size)
    }

    /// [`Endpoint::subscriber`] with a queue of `queue_len` samples: when it is full the
    /// oldest is dropped (a sequence gap to the reader). The supervisor sizes its IMU queue
    /// to the stale deadline, so a stall leaves no older backlog.
    ///
    /// # Errors
    /// [`SubscriberError::QueueTooLong`] beyond the service's largest queue (or for 0);
    /// otherwise as [`Endpoint::subscriber`].
    pub fn subscriber_with_queue<T: Topic>(
        &self,
        queue_len: usize,
    ) -> Result<Subscriber<T>, SubscriberError> {
        let (service, pubsub, event) = self.services::<T>()?;
        let max = T::SETTINGS.buffer_size;
        if queue_len == 0 || queue_len > max {
            return Err(SubscriberError::QueueTooLong {
                service,
                queue_len,
                max,
            });
        }
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(queue_len)
            .create()
            .map_err(|source| SubscriberError::Create {
                service: service.clone(),
                source,
            })?;
        let listener =
            event
                .listener_builder()
                .create()
                .map_err(|source| SubscriberError::Listener {
                    service: service.clone(),
                    source,
                })?;
        Ok(Subscriber {
            subscriber,
            listener,
            service,
        })
    }
}

/// Refuses a service whose creator chose other settings than tipguard's: iceoryx2 takes an
/// opener's settings as minimums, so without this check a process that created the command
/// service with 8 publisher slots would make the supervisor command beside it (issue 12 case
/// 2). Each limit must be exactly tipguard's, and overflow must drop the oldest sample.
fn check_settings(
    service: &str,
    found: &iceoryx2::service::static_config::publish_subscribe::StaticConfig,
    expected: &ServiceSettings,
) -> Result<(), OpenServiceError> {
    let pairs = [
        (
            "max_publishers",
            expected.max_publishers,
            found.max_publishers(),
        ),
        (
            "max_subscribers",
            expected.max_subscribers,
            found.max_subscribers(),
        ),
        (
            "buffer_size",
            expected.buffer_size,
            found.subscriber_max_buffer_size(),
        ),
        ("history_size", expected.history_size, found.history_size()),
        ("safe_overflow", 1, usize::from(found.has_safe_overflow())),
    ];
    match pairs.into_iter().find(|(_, want, have)| want != have) {
        Some((setting, expected, found)) => Err(OpenServiceError::Settings {
            service: service.to_owned(),
            setting,
            expected,
            found,
        }),
        None => Ok(()),
    }
}

/// Publishes `T` and wakes its subscribers.
#[derive(Debug)]
pub struct Publisher<T: Topic> {
    publisher: IoxPublisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    service: String,
}

impl<T: Topic> Publisher<T> {
    /// Writes `message` into a loaned shared-memory chunk, sends it and notifies the event.
    ///
    /// # Errors
    /// [`PublishError`]; on `Notify` the sample was delivered.
    ///
    /// # Real-time
    /// Does not block or lock. iceoryx2 0.10 heap-allocates one small shared state (48 bytes)
    /// per loan and frees it on send; the supervisor serves that from a fixed pool.
    pub fn publish(&self, message: &T) -> Result<(), PublishError> {
        let sample = self.publisher.loan_uninit().map_err(PublishError::Loan)?;
        sample
            .write_payload(*message)
            .send()
            .map_err(PublishError::Send)?;
        self.notifier.notify().map_err(PublishError::Notify)?;
        Ok(())
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// Receives `T` zero-copy; pair it with a [`Waiter`] to sleep until a sample arrives.
#[derive(Debug)]
pub struct Subscriber<T: Topic> {
    subscriber: IoxSubscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    service: String,
}

impl<T: Topic> Subscriber<T> {
    /// The oldest queued sample, if any.
    ///
    /// # Errors
    /// [`ReceiveError`] with iceoryx2's reason.
    ///
    /// # Real-time
    /// Does not allocate, lock or block (counted).
    #[inline]
    pub fn receive(&self) -> Result<Option<Received<T>>, ReceiveError> {
        self.subscriber.receive().map_err(ReceiveError)
    }

    /// The newest queued sample, dropping every older one (a controller wants the latest
    /// command only).
    ///
    /// # Errors
    /// [`ReceiveError`].
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn receive_latest(&self) -> Result<Option<T>, ReceiveError> {
        let mut latest = None;
        while let Some(sample) = self.receive()? {
            latest = Some(*sample);
        }
        Ok(latest)
    }

    /// Whether a sample is queued.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(true)
    }

    /// The listener of the service's wake-up event (to attach to a caller's own WaitSet).
    pub fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }
}

/// How a [`Waiter`] sleeps until a sample arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(u8)]
pub enum WakeMode {
    /// An iceoryx2 WaitSet on the event listener (epoll): the default, and the one that can
    /// multiplex further attachments. iceoryx2 0.10 allocates two small vectors per wake-up.
    #[default]
    WaitSet = 0,
    /// The event listener's own timed wait: one descriptor, no allocation.
    Listener = 1,
    /// Spin on the subscriber's queue: the lowest latency, one core at 100 %. Opt-in.
    BusyPoll = 2,
}

impl WakeMode {
    /// The names accepted by [`WakeMode::parse`].
    pub const NAMES: [&'static str; 3] = ["waitset", "listener", "busy-poll"];

    /// `waitset`, `listener` or `busy-poll`.
    pub fn parse(name: &str) -> Option<WakeMode> {
        match name {
            "waitset" => Some(WakeMode::WaitSet),
            "listener" => Some(WakeMode::Listener),
            "busy-poll" => Some(WakeMode::BusyPoll),
            _ => None,
        }
    }

    /// The name of the mode.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

/// Why [`Waiter::wait`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A sample may be queued: drain [`Subscriber::receive`].
    Notified,
    /// The timeout passed without a wake-up event.
    TimedOut,
    /// A signal interrupted the wait: check the application's shutdown flag.
    Interrupted,
}

/// The iceoryx2 WaitSet of the tipguard services (inter-process).
pub type IpcWaitSet = WaitSet<ipc::Service>;

/// A WaitSet for [`Waiter::new`], with iceoryx2's signal handling disabled.
///
/// # Errors
/// [`WaiterError::Create`].
pub fn new_waitset() -> Result<IpcWaitSet, WaiterError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(WaiterError::Create)
}

enum Mode<'a> {
    WaitSet {
        waitset: &'a WaitSet<ipc::Service>,
        guard: WaitSetGuard<'a, 'a, ipc::Service>,
    },
    Listener,
    BusyPoll,
}

/// Sleeps until a sample for one subscriber arrives, in one of the [`WakeMode`]s.
pub struct Waiter<'a, T: Topic> {
    subscriber: &'a Subscriber<T>,
    mode: Mode<'a>,
}

impl<T: Topic> Debug for Waiter<'_, T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Waiter")
            .field("service", &self.subscriber.service)
            .field("mode", &self.mode())
            .finish()
    }
}

impl<'a, T: Topic> Waiter<'a, T> {
    /// A waiter for `subscriber`; `waitset` (from [`new_waitset`]) is used in
    /// [`WakeMode::WaitSet`] only.
    ///
    /// # Errors
    /// [`WaiterError::Attach`] when the listener cannot be attached.
    pub fn new(
        mode: WakeMode,
        subscriber: &'a Subscriber<T>,
        waitset: &'a WaitSet<ipc::Service>,
    ) -> Result<Waiter<'a, T>, WaiterError> {
        let mode = match mode {
            WakeMode::WaitSet => Mode::WaitSet {
                waitset,
                guard: waitset
                    .attach_notification(&subscriber.listener)
                    .map_err(WaiterError::Attach)?,
            },
            WakeMode::Listener => Mode::Listener,
            WakeMode::BusyPoll => Mode::BusyPoll,
        };
        Ok(Waiter { subscriber, mode })
    }

    /// The mode in use.
    pub fn mode(&self) -> WakeMode {
        match self.mode {
            Mode::WaitSet { .. } => WakeMode::WaitSet,
            Mode::Listener => WakeMode::Listener,
            Mode::BusyPoll => WakeMode::BusyPoll,
        }
    }

    /// Waits until a sample is announced, `timeout` passes or a signal arrives (a timeout of
    /// zero polls, in every mode). Pending
    /// wake-up events are consumed on every return, a timeout included, so the caller must
    /// drain [`Subscriber::receive`] until it yields `None` after every wake-up (spurious
    /// wake-ups are possible too); a sample that is already announced returns at once.
    ///
    /// # Errors
    /// [`WaitError`] with iceoryx2's reason.
    ///
    /// # Real-time
    /// Blocks up to `timeout` (spins in [`WakeMode::BusyPoll`]). Does not lock. Allocation:
    /// none in `Listener` and `BusyPoll`; iceoryx2 0.10's WaitSet allocates two small
    /// vectors per wake-up (served from the supervisor's pool).
    pub fn wait(&self, timeout: Duration) -> Result<Wake, WaitError> {
        match &self.mode {
            Mode::WaitSet { waitset, guard } => {
                let mut notified = false;
                let result = waitset
                    .wait_and_process_once_with_timeout(
                        |id| {
                            if id.has_event_from(guard) {
                                notified = true;
                            }
                            CallbackProgression::Continue
                        },
                        timeout,
                    )
                    .map_err(WaitError::WaitSet)?;
                // Consume pending events after every wait, a timed-out one too: in iceoryx2
                // 0.10 a notification that lands while the WaitSet is returning can leave the
                // listener's event pending but unreported, and the WaitSet then wakes only on
                // its timeout, for good (found by the latency benchmark, tools/latency/README.md).
                // The caller drains the subscriber after every wake-up, so nothing consumed
                // here is missed.
                self.consume_events()?;
                Ok(match result {
                    WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest => {
                        Wake::Interrupted
                    }
                    _ if notified => Wake::Notified,
                    _ => Wake::TimedOut,
                })
            }
            // iceoryx2 0.10 turns a timeout under 1 us into a socket timeout of zero, which
            // means none: `timed_wait` would wait for the next notification, for ever if
            // none comes. A wait that short is a poll.
            Mode::Listener if timeout < Duration::from_micros(1) => {
                match self.subscriber.listener.try_wait(|_| {}) {
                    Ok(0) => Ok(Wake::TimedOut),
                    Ok(_) => Ok(Wake::Notified),
                    Err(ListenerWaitError::InterruptSignal) => Ok(Wake::Interrupted),
                    Err(e) => Err(WaitError::Listener(e)),
                }
            }
            Mode::Listener => match self.subscriber.listener.timed_wait(|_| {}, timeout) {
                Ok(0) => Ok(Wake::TimedOut),
                Ok(_) => Ok(Wake::Notified),
                Err(ListenerWaitError::InterruptSignal) => Ok(Wake::Interrupted),
                Err(e) => Err(WaitError::Listener(e)),
            },
            Mode::BusyPoll => {
                let start = Instant::now();
                loop {
                    match self.subscriber.subscriber.has_samples() {
                        Ok(true) => return Ok(Wake::Notified),
                        Ok(false) => {}
                        Err(_) => return Err(WaitError::Poll),
                    }
                    if start.elapsed() >= timeout {
                        return Ok(Wake::TimedOut);
                    }
                    core::hint::spin_loop();
                }
            }
        }
    }

    fn consume_events(&self) -> Result<(), WaitError> {
        match self.subscriber.listener.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(WaitError::Listener(e)),
        }
    }
}

/// Removes the shared-memory resources of dead tipguard peers (a killed process cannot clean
/// up after itself); returns how many dead nodes were cleaned. Allocates: call it at init or
/// off the tick thread.
pub fn cleanup_dead_nodes() -> usize {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(crate::iceoryx2_config(), |state| {
        if let NodeState::Dead(view) = state
            && view.try_remove_stale_resources().is_ok()
        {
            cleaned += 1;
        }
        CallbackProgression::Continue
    });
    cleaned
}

#[cfg(test)]
mod tests {
    use iceoryx2::prelude::FileDescriptorBased;

    use super::*;

    /// Takes every datagram out of the listener's socket behind its back: the state iceoryx2
    /// 0.10's lost-wake-up race leaves (see [`Waiter::wait`]): the event's notification state
    /// still "notified", its datagram consumed.
    #[allow(unsafe_code)]
    fn steal_wake_ups<T: Topic>(subscriber: &Subscriber<T>) -> usize {
        // SAFETY: the listener outlives this call; the fd is only read from, never closed.
        let fd = unsafe { subscriber.listener.file_descriptor().native_handle() };
        let mut stolen = 0;
        let mut buffer = [0u8; 64];
        // SAFETY: recv into a live buffer of its length, non-blocking, on an open socket.
        while unsafe {
            libc::recv(
                fd,
                buffer.as_mut_ptr().cast(),
                buffer.len(),
                libc::MSG_DONTWAIT,
            )
        } >= 0
        {
            stolen += 1;
        }
        stolen
    }

    /// The regression test of the lost-wake-up fix (tools/latency/README.md, "A lost-wake-up race in
    /// iceoryx2 0.10 events"). The race is made by hand: a notification's datagram is taken out
    /// of the socket while its state stays "notified", so every later notify sends nothing.
    /// The first wait then times out; because [`Waiter::wait`] consumes pending events after a
    /// timeout too, the next notification wakes it again. Without that (the fix), every wait
    /// after the race times out, for good.
    #[test]
    fn a_waitset_waiter_wakes_again_after_the_lost_wake_up_race_of_iceoryx2_0_10() {
        let names =
            ServiceNames::with_prefix(&format!("tipguard-lost-wake-up-{}", std::process::id()));
        let endpoint = Endpoint::new("test-lost-wake-up", names).unwrap();
        let subscriber = endpoint.subscriber::<ImuSample>().unwrap();
        let publisher = endpoint.publisher::<ImuSample>().unwrap();
        let waitset = new_waitset().unwrap();
        let waiter = Waiter::new(WakeMode::WaitSet, &subscriber, &waitset).unwrap();
        let sample = |seq| ImuSample::new(seq, seq, [0.0, 0.0, 9.81], [0.0; 3]);
        let drain = || while subscriber.receive().unwrap().is_some() {};

        publisher.publish(&sample(0)).unwrap();
        assert_eq!(waiter.wait(Duration::from_secs(5)).unwrap(), Wake::Notified);
        drain();

        // The race's outcome: notified, datagram gone.
        publisher.publish(&sample(1)).unwrap();
        assert_eq!(
            steal_wake_ups(&subscriber),
            1,
            "one datagram for the notification"
        );
        publisher.publish(&sample(2)).unwrap();
        assert_eq!(
            steal_wake_ups(&subscriber),
            0,
            "the state is still notified: this notify sent no datagram"
        );
        assert_eq!(
            waiter.wait(Duration::from_millis(50)).unwrap(),
            Wake::TimedOut,
            "the wake-up is lost (samples 1 and 2 are queued unannounced)"
        );
        drain();

        // After that one timeout the waiter wakes on the next sample again.
        for seq in 3..6 {
            publisher.publish(&sample(seq)).unwrap();
            assert_eq!(
                waiter.wait(Duration::from_secs(5)).unwrap(),
                Wake::Notified,
                "sample {seq} wakes the waiter"
            );
            assert_eq!(subscriber.receive().unwrap().map(|s| s.seq), Some(seq));
        }
    }
}
