//! Real shared memory in one process: round trips, the single command publisher, wake-ups.

use std::time::Duration;

use tipguard_ipc::*;
use tipguard_ipc::{Cause, Level};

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
