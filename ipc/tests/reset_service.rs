//! The operator reset service over real shared memory: its name, a round trip, no history
//! (a supervisor that starts late must never act on an old request), its publisher limit.

use tipguard_ipc::*;
use tipguard_wire::{ResetRequest, ResetResult, SupervisorStatus};

fn names(test: &str) -> ServiceNames {
    ServiceNames::with_prefix(&format!("tipguard-test-{}-{test}", std::process::id()))
}

fn request(request_id: u64) -> ResetRequest {
    ResetRequest::new(request_id, 0x1234, 2, 99)
}

#[test]
fn the_reset_service_is_named_beside_the_others() {
    assert_eq!(ServiceNames::default().reset, DEFAULT_RESET_SERVICE);
    assert_eq!(DEFAULT_RESET_SERVICE, "tipguard/reset");
    assert_eq!(ServiceNames::with_prefix("rover2").reset, "rover2/reset");
}

#[test]
fn a_reset_request_round_trips() {
    let endpoint = Endpoint::new("ipc-test", names("reset-roundtrip")).unwrap();
    let subscriber = endpoint.subscriber::<ResetRequest>().unwrap();
    let publisher = endpoint.publisher::<ResetRequest>().unwrap();
    publisher.publish(&request(7)).unwrap();
    assert_eq!(*subscriber.receive().unwrap().expect("queued"), request(7));
    assert!(subscriber.receive().unwrap().is_none());
}

#[test]
fn a_late_subscriber_gets_no_old_request() {
    let endpoint = Endpoint::new("ipc-test", names("reset-history")).unwrap();
    let publisher = endpoint.publisher::<ResetRequest>().unwrap();
    let early = endpoint.subscriber::<ResetRequest>().unwrap();
    publisher.publish(&request(1)).unwrap();
    let late = endpoint.subscriber::<ResetRequest>().unwrap();
    publisher.publish(&request(2)).unwrap();
    assert_eq!(early.receive().unwrap().unwrap().request_id, 1);
    assert_eq!(late.receive().unwrap().unwrap().request_id, 2, "not 1");
    assert!(late.receive().unwrap().is_none());
}

#[test]
fn reset_results_name_themselves_and_unknown_codes_are_none() {
    let status = SupervisorStatus::default();
    assert_eq!(status.reset_result(), Some(ResetResult::None));
    assert_eq!(
        (status.run_id, status.stop_id, status.reset_request_id),
        (0, 0, 0)
    );
    let mut status = status;
    status.reset_result = 200;
    assert_eq!(status.reset_result(), None);
    assert_eq!(ResetResult::CausePersists.name(), "cause_persists");
    assert!(ResetResult::Accepted.describe().starts_with("accepted"));
    for code in 2..=9 {
        let result = ResetResult::from_u8(code).unwrap();
        assert!(result.describe().starts_with("refused"), "{result:?}");
    }
}
