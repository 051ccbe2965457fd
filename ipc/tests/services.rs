//! Real shared memory in one process: round trips, the single command publisher, wake-ups.

use std::time::Duration;

use tipguard_ipc::*;
use tipguard_wire::{Cause, CommandKind, ImuSample, Level, ResetRequest, SafetyCommand};

mod common;

fn names(test: &str) -> ServiceNames {
    ServiceNames::with_prefix(&format!("tipguard-test-{}-{test}", std::process::id()))
}

#[test]
fn imu_samples_round_trip_in_order() {
    let endpoint = Endpoint::new("ipc-test", names("roundtrip")).unwrap();
    let publisher = endpoint.publisher::<ImuSample>().unwrap();
    let subscriber = endpoint.subscriber::<ImuSample>().unwrap();
    for seq in 0..10u64 {
        let sample = ImuSample::new(seq, seq * 10_000_000, [0.1, 0.2, 9.81], [0.01, 0.02, 0.03]);
        publisher.publish(&sample).unwrap();
    }
    for seq in 0..10u64 {
        let sample = subscriber.receive().unwrap().expect("queued");
        assert_eq!(sample.seq, seq);
        assert_eq!(sample.stamp_ns, seq * 10_000_000);
        assert_eq!(sample.values, [0.1, 0.2, 9.81, 0.01, 0.02, 0.03]);
    }
    assert!(subscriber.receive().unwrap().is_none());
}

#[test]
fn a_second_command_publisher_is_refused() {
    let endpoint = Endpoint::new("ipc-test", names("single")).unwrap();
    let _first = endpoint.publisher::<SafetyCommand>().unwrap();
    match endpoint.publisher::<SafetyCommand>() {
        Err(PublisherError::AlreadyPublished { service, max }) => {
            assert_eq!(max, 1);
            assert!(service.ends_with("/command"));
        }
        other => panic!("expected AlreadyPublished, got {other:?}"),
    }
    // A second endpoint (as another process would) is refused the same way.
    let other = Endpoint::new("ipc-test-2", names("single")).unwrap();
    assert!(matches!(
        other.publisher::<SafetyCommand>(),
        Err(PublisherError::AlreadyPublished { .. })
    ));
}

#[test]
fn the_publisher_slot_frees_when_the_publisher_drops() {
    let endpoint = Endpoint::new("ipc-test", names("free")).unwrap();
    let first = endpoint.publisher::<SafetyCommand>().unwrap();
    drop(first);
    endpoint.publisher::<SafetyCommand>().unwrap();
}

#[test]
fn a_late_controller_gets_the_last_command() {
    let endpoint = Endpoint::new("ipc-test", names("history")).unwrap();
    let publisher = endpoint.publisher::<SafetyCommand>().unwrap();
    for seq in 0..3 {
        let command = SafetyCommand::stop(seq, 0, seq, CommandKind::Shutdown, Cause::STALE_INPUT);
        publisher.publish(&command).unwrap();
    }
    let late = endpoint.subscriber::<SafetyCommand>().unwrap();
    // iceoryx2 delivers the history when the publisher next updates its connections, that is on
    // its next send: with a command every tick the late controller waits one tick at most.
    let next = SafetyCommand::stop(3, 0, 3, CommandKind::Shutdown, Cause::STALE_INPUT);
    publisher.publish(&next).unwrap();
    let command = late.receive().unwrap().expect("history of one");
    assert_eq!(command.seq, 2);
    assert_eq!(late.receive_latest().unwrap().map(|c| c.seq), Some(3));
    assert_eq!(command.level(), Level::EmergencyStop);
    assert_eq!(command.kind(), Some(CommandKind::Shutdown));
}

#[test]
fn every_wake_mode_wakes_on_a_sample_and_times_out_without() {
    for mode in [WakeMode::WaitSet, WakeMode::Listener, WakeMode::BusyPoll] {
        let endpoint = Endpoint::new("ipc-test", names(mode.name())).unwrap();
        let publisher = endpoint.publisher::<ImuSample>().unwrap();
        let subscriber = endpoint.subscriber::<ImuSample>().unwrap();
        let waitset = new_waitset().unwrap();
        let waiter = Waiter::new(mode, &subscriber, &waitset).unwrap();
        assert_eq!(waiter.mode(), mode);
        assert_eq!(
            waiter.wait(Duration::from_millis(5)).unwrap(),
            Wake::TimedOut,
            "{mode:?}"
        );
        publisher
            .publish(&ImuSample::new(7, 1, [0.0, 0.0, 9.81], [0.0; 3]))
            .unwrap();
        // Generous: this VM stalls; the wake-up itself takes microseconds.
        assert_eq!(
            waiter.wait(Duration::from_secs(5)).unwrap(),
            Wake::Notified,
            "{mode:?}"
        );
        assert_eq!(subscriber.receive().unwrap().unwrap().seq, 7);
        // The event was consumed with the sample: the next wait times out again.
        if mode != WakeMode::BusyPoll {
            assert_eq!(
                waiter.wait(Duration::from_millis(5)).unwrap(),
                Wake::TimedOut
            );
        }
    }
}

/// Found while fixing issue 30 finding 4: in iceoryx2 0.10 a listener's `timed_wait` under
/// 1 us (zero included) sets a socket timeout of zero, which means no timeout: it waits for the
/// next notification, possibly for ever. A supervisor whose heartbeat had just fallen due (a
/// zero wait) would then sleep through a driver's silence, and a controller through its
/// deadline. A wait of zero, or of a nanosecond, returns at once in every mode.
#[test]
fn a_wait_of_zero_or_under_a_microsecond_returns_in_every_mode() {
    for mode in [WakeMode::WaitSet, WakeMode::Listener, WakeMode::BusyPoll] {
        for timeout in [
            Duration::ZERO,
            Duration::from_nanos(1),
            Duration::from_nanos(999),
        ] {
            let (done, finished) = std::sync::mpsc::channel();
            let worker = std::thread::spawn(move || {
                let endpoint =
                    Endpoint::new("ipc-test", names(&format!("zero-{}", mode.name()))).unwrap();
                let subscriber = endpoint.subscriber::<ImuSample>().unwrap();
                let waitset = new_waitset().unwrap();
                let waiter = Waiter::new(mode, &subscriber, &waitset).unwrap();
                let wake = waiter.wait(timeout).unwrap();
                done.send(wake).unwrap();
            });
            // Generous for this VM's stalls; a hang never answers.
            let wake = finished
                .recv_timeout(Duration::from_secs(10))
                .unwrap_or_else(|_| {
                    panic!("{mode:?}: a wait of {timeout:?} did not return within 10 s")
                });
            assert_eq!(wake, Wake::TimedOut, "{mode:?} {timeout:?}");
            worker.join().unwrap();
        }
    }
}

#[test]
fn wake_mode_names_parse_back() {
    for name in WakeMode::NAMES {
        assert_eq!(WakeMode::parse(name).unwrap().name(), name);
    }
    assert_eq!(WakeMode::parse("spin"), None);
    assert_eq!(WakeMode::default(), WakeMode::WaitSet);
}

#[test]
fn unknown_wire_values_fail_safe() {
    let mut command = SafetyCommand::stop(0, 0, 0, CommandKind::Sample, Cause::NONE);
    command.level = 9;
    command.kind = 9;
    assert_eq!(command.level(), Level::EmergencyStop);
    assert_eq!(command.kind(), None);
}

/// Issue 12 case 2: `open_or_create` takes `max_publishers` as a minimum when it opens, so a
/// process that created the command service first with 8 publisher slots made the supervisor
/// run beside it (the controllers then flipped between two sources). The endpoint must refuse a
/// service whose creator chose other settings than tipguard's, naming the setting.
#[test]
fn a_command_service_created_with_other_settings_is_refused() {
    let names = names("takeover");
    let node = common::raw_node();
    let _rogue = common::rogue_command_service(&node, &names);
    let endpoint = Endpoint::new("ipc-test", names).unwrap();
    match endpoint.publisher::<SafetyCommand>() {
        Err(PublisherError::Open(OpenServiceError::Settings {
            service,
            setting,
            expected,
            found,
        })) => {
            assert!(service.ends_with("/command"), "{service}");
            assert_eq!((setting, expected, found), ("max_publishers", 1, 8));
        }
        other => panic!("expected a settings mismatch, got {other:?}"),
    }
    // A controller must not follow such a service either.
    assert!(matches!(
        endpoint.subscriber::<SafetyCommand>(),
        Err(SubscriberError::Open(OpenServiceError::Settings { .. }))
    ));
}

/// Issue 12 case 3: each IMU service admits exactly one publisher (a redundant IMU is a
/// second service); a second publisher, the way a forged reset was set up, is refused.
#[test]
fn a_second_imu_publisher_is_refused() {
    let endpoint = Endpoint::new("ipc-test", names("imu-single")).unwrap();
    let _driver = endpoint.publisher::<ImuSample>().unwrap();
    let other = Endpoint::new("ipc-test-2", names("imu-single")).unwrap();
    match other.publisher::<ImuSample>() {
        Err(PublisherError::AlreadyPublished { service, max }) => {
            assert_eq!(max, 1);
            assert!(service.ends_with("/imu"));
        }
        other => panic!("expected AlreadyPublished, got {other:?}"),
    }
}

/// Issue 12 case 3: one reset publisher at a time; the operator tool of a second user
/// process is refused while another holds the slot.
#[test]
fn a_second_reset_publisher_is_refused() {
    let endpoint = Endpoint::new("ipc-test", names("reset-single")).unwrap();
    let _operator = endpoint.publisher::<ResetRequest>().unwrap();
    assert!(matches!(
        endpoint.publisher::<ResetRequest>(),
        Err(PublisherError::AlreadyPublished { max: 1, .. })
    ));
}

#[test]
fn a_sized_imu_queue_keeps_the_newest_samples_and_the_overflow_is_a_sequence_gap() {
    let endpoint = Endpoint::new("ipc-test", names("queue")).unwrap();
    let publisher = endpoint.publisher::<ImuSample>().unwrap();
    let subscriber = endpoint.subscriber_with_queue::<ImuSample>(6).unwrap();
    // A stalled reader: 20 samples published, none taken.
    for seq in 0..20u64 {
        let sample = ImuSample::new(seq, seq * 10_000_000, [0.0, 0.0, 9.81], [0.0; 3]);
        publisher.publish(&sample).unwrap();
    }
    let mut taken = Vec::new();
    while let Some(sample) = subscriber.receive().unwrap() {
        taken.push(sample.seq);
    }
    assert_eq!(taken, [14, 15, 16, 17, 18, 19], "the newest 6, in order");
}

#[test]
fn a_queue_longer_than_the_service_allows_is_refused_naming_both() {
    let endpoint = Endpoint::new("ipc-test", names("queue-max")).unwrap();
    let max = IMU_SETTINGS.buffer_size;
    for queue_len in [0, max + 1] {
        match endpoint.subscriber_with_queue::<ImuSample>(queue_len) {
            Err(e @ SubscriberError::QueueTooLong { .. }) => {
                let text = e.to_string();
                assert!(text.contains(&queue_len.to_string()) && text.contains(&max.to_string()));
                assert!(text.contains("/imu"), "{text}");
            }
            Err(other) => panic!("expected QueueTooLong, got {other}"),
            Ok(_) => panic!("a queue of {queue_len} accepted"),
        }
    }
}
