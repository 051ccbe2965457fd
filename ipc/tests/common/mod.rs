//! What this crate's integration tests share: a rogue process's view of iceoryx2, below
//! tipguard's `Endpoint` (which would refuse what the rogue makes).

use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use tipguard_ipc::{COMMAND_SETTINGS, ServiceNames};
use tipguard_wire::SafetyCommand;

/// An iceoryx2 node as any process can make one, with tipguard's config.
pub fn raw_node() -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(tipguard_ipc::iceoryx2_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

/// The rogue of issues 12 and 30: `names.command` created first, with tipguard's settings
/// but 8 publisher slots (a second command source beside the supervisor).
pub fn rogue_command_service(
    node: &Node<ipc::Service>,
    names: &ServiceNames,
) -> PortFactory<ipc::Service, SafetyCommand, ()> {
    let name: ServiceName = names.command.as_str().try_into().unwrap();
    node.service_builder(&name)
        .publish_subscribe::<SafetyCommand>()
        .max_publishers(8)
        .max_subscribers(COMMAND_SETTINGS.max_subscribers)
        .subscriber_max_buffer_size(COMMAND_SETTINGS.buffer_size)
        .history_size(COMMAND_SETTINGS.history_size)
        .enable_safe_overflow(true)
        .create()
        .unwrap()
}
