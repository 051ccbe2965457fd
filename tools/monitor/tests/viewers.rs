//! The live view as Foxglove sees it: WebSocket viewers speaking `foxglove.sdk.v1` connect to
//! a running monitor, find the three channels advertised with their JSON Schemas, subscribe,
//! and receive the supervisor's statuses and commands and the IMU at 1 kHz, each message with
//! exactly its schema's fields and a wall-clock time; a viewer that never reads slows no one;
//! and the monitor holds no publisher on the command or reset services (this test takes both
//! one-publisher slots while it runs).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;
use tipguard_ipc::{Endpoint, ServiceNames};
use tipguard_monitor::viewer::{Channel, Viewer};
use tipguard_monitor::{MonitorOptions, run};
use tipguard_wire::{ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

const MESSAGES: u64 = 1000;

fn connect(port: u16) -> Viewer {
    Viewer::connect("127.0.0.1", port, Duration::from_millis(200)).unwrap()
}

/// Subscribes to every channel (the server advertises no capability); channel id -> channel.
fn subscribe_all(viewer: &mut Viewer) -> BTreeMap<u64, Channel> {
    let (info, channels) = viewer.subscribe_all(3, Duration::from_secs(30)).unwrap();
    assert_eq!(info["name"], "tipguard-monitor");
    let capabilities = info["capabilities"].as_array().cloned().unwrap_or_default();
    assert!(
        capabilities.is_empty(),
        "viewers may publish, call or set nothing: {capabilities:?}"
    );
    for c in channels.values() {
        assert_eq!(c.encoding, "json");
        assert_eq!(c.schema_encoding, "jsonschema");
    }
    channels
}

/// What one viewer received: per topic, the messages' JSON and log times.
fn receive(
    viewer: &mut Viewer,
    channels: &BTreeMap<u64, Channel>,
    until: impl Fn(&BTreeMap<String, Vec<(u64, Value)>>) -> bool,
    within: Duration,
) -> BTreeMap<String, Vec<(u64, Value)>> {
    let mut got: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    let start = Instant::now();
    while !until(&got) && start.elapsed() < within {
        if let Some(data) = viewer.next_data().unwrap() {
            let topic = &channels[&u64::from(data.subscription)].topic;
            let payload: Value = serde_json::from_slice(&data.payload).unwrap();
            got.entry(topic.clone())
                .or_default()
                .push((data.log_time, payload));
        }
    }
    got
}

/// A monitor on its own thread for `options`; its port, its stop flag and the thread.
fn start(
    options: MonitorOptions,
) -> (
    u16,
    Arc<AtomicBool>,
    std::thread::JoinHandle<tipguard_monitor::Forwarded>,
) {
    let shutdown = Arc::new(AtomicBool::new(false));
    let (port_tx, port_rx) = std::sync::mpsc::channel();
    let monitor = {
        let shutdown = Arc::clone(&shutdown);
        std::thread::spawn(move || {
            run(&options, &shutdown, |port| port_tx.send(port).unwrap()).unwrap()
        })
    };
    let port = port_rx.recv_timeout(Duration::from_secs(60)).unwrap();
    (port, shutdown, monitor)
}

/// A command and a status of sample `i` at `now_ns`: a tilt stop at `margin_rad`.
fn tilt_stop(i: u64, now_ns: u64, margin_rad: f32) -> (SafetyCommand, SupervisorStatus) {
    let tilt = tipguard_wire::Cause::TILT;
    let mut command = SafetyCommand::stop(i, now_ns, 1, tipguard_wire::CommandKind::Sample, tilt);
    command.sample_seq = i;
    command.active = tilt.bits();
    let status = SupervisorStatus {
        seq: i,
        stamp_ns: now_ns,
        level: tipguard_wire::Level::EmergencyStop.as_u8(),
        active: tilt.bits(),
        stop_id: 1,
        tilt_margin_rad: margin_rad,
        mse_threshold: [1.0; 6],
        ..SupervisorStatus::default()
    };
    (command, status)
}

#[test]
fn four_viewers_get_status_commands_and_imu_at_1_khz_with_their_schemas_and_no_command_path() {
    let prefix = format!("tipguard-test-monitor-{}", std::process::id());
    let names = ServiceNames::with_prefix(&prefix);
    let options = MonitorOptions {
        port: 0,
        imu: true,
        ..MonitorOptions::new(names.clone())
    };
    let (port, shutdown, monitor) = start(options);

    // The test is the supervisor, the IMU driver and the operator's tool: every one-publisher
    // slot of the command path is free for it while the monitor runs.
    let supervisor = Endpoint::new("test-supervisor", names).unwrap();
    let commands = supervisor.publisher::<SafetyCommand>().unwrap();
    let statuses = supervisor.publisher::<SupervisorStatus>().unwrap();
    let resets = supervisor
        .publisher::<ResetRequest>()
        .expect("the monitor holds no reset publisher");
    let imu = supervisor.publisher::<ImuSample>().unwrap();
    drop(resets);

    let mut viewers: Vec<Viewer> = (0..4).map(|_| connect(port)).collect();
    let channels: Vec<_> = viewers.iter_mut().map(subscribe_all).collect();
    // A fifth viewer subscribes and then never reads again.
    let mut stalled = connect(port);
    subscribe_all(&mut stalled);
    let topics: BTreeSet<String> = channels[0].values().map(|c| c.topic.clone()).collect();
    assert_eq!(
        topics,
        BTreeSet::from(
            ["/tipguard/command", "/tipguard/imu", "/tipguard/status"].map(String::from)
        )
    );
    // Subscriptions travel to the server on its own threads: give them a moment.
    std::thread::sleep(Duration::from_millis(500));

    let start = Instant::now();
    for i in 0..MESSAGES {
        let now = tipguard_ipc::monotonic_ns();
        imu.publish(&ImuSample::new(i, now, [0.1, 0.0, 9.81], [0.0; 3]))
            .unwrap();
        let (command, status) = tilt_stop(i, now, 0.5 - i as f32 * 1e-4);
        commands.publish(&command).unwrap();
        statuses.publish(&status).unwrap();
        // 1 kHz, from the start.
        let next = start + Duration::from_millis(i + 1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }

    let wall_now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    for (viewer, channels) in viewers.iter_mut().zip(&channels) {
        let last = |got: &BTreeMap<String, Vec<(u64, Value)>>| {
            got.get("/tipguard/status")
                .and_then(|s| s.last())
                .is_some_and(|(_, s)| s["seq"] == MESSAGES - 1)
        };
        let got = receive(viewer, channels, last, Duration::from_secs(60));
        for (topic, messages) in &got {
            let channel = channels.values().find(|c| &c.topic == topic).unwrap();
            let declared: BTreeSet<&str> = channel.schema["properties"]
                .as_object()
                .unwrap()
                .keys()
                .map(String::as_str)
                .collect();
            for (log_time, payload) in messages {
                let fields: BTreeSet<&str> = payload
                    .as_object()
                    .unwrap()
                    .keys()
                    .map(String::as_str)
                    .collect();
                assert_eq!(fields, declared, "{topic}: the schema's fields exactly");
                // Wall-clock log times (Foxglove's time axis), from the last minute.
                assert!(
                    log_time.abs_diff(wall_now) < 60_000_000_000,
                    "{topic}: log time {log_time} against now {wall_now}"
                );
            }
            let seqs: Vec<u64> = messages
                .iter()
                .map(|(_, p)| p["seq"].as_u64().unwrap())
                .collect();
            assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{topic}: in order");
        }
        let statuses = &got["/tipguard/status"];
        assert_eq!(
            statuses.last().unwrap().1["seq"],
            MESSAGES - 1,
            "the last status"
        );
        // The monitor's queue from the supervisor is iceoryx2's 64 statuses: with a 1 ms poll
        // it loses none on an idle machine; this VM's vCPU stalls may cost a few.
        for topic in ["/tipguard/status", "/tipguard/command", "/tipguard/imu"] {
            let n = got.get(topic).map_or(0, Vec::len) as u64;
            assert!(n >= MESSAGES * 9 / 10, "{topic}: {n} of {MESSAGES}");
        }
        assert!(
            statuses
                .iter()
                .any(|(_, s)| s["tilt_margin_rad"].as_f64().is_some_and(|m| m < 0.41)),
            "the margins as published"
        );
    }

    shutdown.store(true, Ordering::Relaxed);
    let forwarded = monitor.join().unwrap();
    assert!(forwarded.statuses >= MESSAGES * 9 / 10, "{forwarded:?}");
    assert!(forwarded.imu >= MESSAGES * 9 / 10, "{forwarded:?}");
    drop(stalled);
}

/// The shipped Foxglove layout shows only what the monitor serves (and a recording holds):
/// every panel's topic is a served one, every plotted field is in its topic's schema, and the
/// mosaic names exactly the configured panels.
#[test]
fn the_shipped_foxglove_layout_plots_only_served_fields() {
    let text = include_str!("../foxglove_layout.json");
    let layout: Value = serde_json::from_str(text).unwrap();
    let schemas: BTreeMap<&str, Value> = tipguard_blackbox::topic_schemas()
        .into_iter()
        .map(|(topic, _, schema)| (topic, schema))
        .collect();
    let panels = layout["configById"].as_object().unwrap();
    fn leaves(node: &Value, out: &mut Vec<String>) {
        match node {
            Value::String(s) => out.push(s.clone()),
            _ => {
                leaves(&node["first"], out);
                leaves(&node["second"], out);
            }
        }
    }
    let mut mosaic = Vec::new();
    leaves(&layout["layout"], &mut mosaic);
    let configured: BTreeSet<String> = panels.keys().cloned().collect();
    assert_eq!(mosaic.iter().cloned().collect::<BTreeSet<_>>(), configured);
    assert_eq!(mosaic.len(), configured.len(), "no panel twice");
    let mut checked = 0;
    for (id, config) in panels {
        let mut paths: Vec<String> = config["paths"]
            .as_array()
            .map(|ps| {
                ps.iter()
                    .map(|p| p["value"].as_str().unwrap().to_owned())
                    .collect()
            })
            .unwrap_or_default();
        if let Some(topic) = config["topicPath"].as_str() {
            paths.push(topic.to_owned());
        }
        assert!(!paths.is_empty(), "{id} shows something");
        for path in paths {
            let (topic, field) = path.split_once('.').unwrap_or((&path, ""));
            let schema = schemas
                .get(topic)
                .unwrap_or_else(|| panic!("{id}: {topic} is not a tipguard topic"));
            if !field.is_empty() {
                let name = field.split('[').next().unwrap();
                assert!(
                    schema["properties"].get(name).is_some(),
                    "{id}: {topic} has no field {name}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 10);
}

/// The minimal page (`tools/monitor/view.html`) names every cause bit as the wire does.
/// Issue 34: with `--keys`, a viewer sees only the supervisor's statuses: a forged one (signed
/// under another key) and an unsigned one are not served, and counted.
#[test]
fn with_keys_only_the_supervisors_signed_statuses_are_served() {
    use std::os::unix::fs::PermissionsExt;
    use tipguard_wire::auth::{KEY_LEN, MacKey, STATUS_KEY_FILE, sign, source, this_boot_id};
    let prefix = format!("tipguard-test-monitor-keys-{}", std::process::id());
    let names = ServiceNames::with_prefix(&prefix);
    let dir = std::env::temp_dir().join(format!("{prefix}-keys"));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(STATUS_KEY_FILE);
    std::fs::write(&path, MacKey::to_text(&[0x21; KEY_LEN], 1)).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    let boot = this_boot_id().unwrap();
    let key = MacKey::new(&[0x21; KEY_LEN], 1).unwrap().for_boot(&boot);
    let rogue = MacKey::new(&[0x22; KEY_LEN], 1).unwrap().for_boot(&boot);
    let options = MonitorOptions {
        port: 0,
        imu: true,
        keys: Some(dir.clone()),
        ..MonitorOptions::new(names.clone())
    };
    let (port, shutdown, monitor) = start(options);
    let mut viewer = connect(port);
    let channels = subscribe_all(&mut viewer);
    let supervisor = Endpoint::new("test-supervisor", names).unwrap();
    let statuses = supervisor.publisher::<SupervisorStatus>().unwrap();
    let now = tipguard_ipc::monotonic_ns();
    // Genuine statuses have stop 1; forged and unsigned ones claim stop 99.
    let mut sent_genuine = 0;
    let start = Instant::now();
    let mut got = BTreeMap::new();
    while got
        .get("/tipguard/status")
        .is_none_or(|v: &Vec<(u64, Value)>| v.len() < 20)
    {
        assert!(start.elapsed() < Duration::from_secs(30), "{got:?}");
        for i in 0..30u64 {
            let (_, mut status) = tilt_stop(i, now + i, 0.1);
            match i % 3 {
                0 => {
                    sign(&mut status, &key, source::SUPERVISOR);
                    sent_genuine += 1;
                }
                1 => {
                    status.stop_id = 99;
                    sign(&mut status, &rogue, source::SUPERVISOR);
                }
                _ => status.stop_id = 99,
            }
            statuses.publish(&status).unwrap();
        }
        let more = receive(
            &mut viewer,
            &channels,
            |g| g.get("/tipguard/status").is_some_and(|v| v.len() >= 10),
            Duration::from_millis(500),
        );
        for (topic, messages) in more {
            got.entry(topic).or_insert_with(Vec::new).extend(messages);
        }
    }
    let served = &got["/tipguard/status"];
    assert!(
        served.iter().all(|(_, s)| s["stop_id"] == 1),
        "a forged or unsigned status was served"
    );
    shutdown.store(true, Ordering::Relaxed);
    let forwarded = monitor.join().unwrap();
    assert!(forwarded.statuses <= sent_genuine);
    assert!(
        forwarded.unauthenticated >= 2 * forwarded.statuses - 2,
        "{forwarded:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_minimal_pages_cause_table_is_the_wires() {
    let page = include_str!("../view.html");
    let named: Vec<(u32, &str)> = tipguard_wire::Cause::NAMED
        .iter()
        .filter(|(c, _)| c.bits().count_ones() == 1)
        .map(|(c, n)| (c.bits().trailing_zeros(), *n))
        .collect();
    for (bit, name) in &named {
        assert!(
            page.contains(&format!("[{bit}, \"{name}\"]")),
            "view.html lacks [{bit}, \"{name}\"]"
        );
    }
    let (_, table) = page.split_once("const CAUSES = [").unwrap();
    let (table, _) = table.split_once("];").unwrap();
    assert_eq!(
        table.matches('"').count(),
        named.len() * 2,
        "no other entry"
    );
}

/// The minimal page in a real browser, headless: Chromium opens `tools/monitor/view.html` on a
/// running monitor and shows the level, the active causes and the margin the supervisor
/// published.
/// Chromium is not part of CI's machine: `apt-get install chromium`, then
/// `cargo test -p tipguard-monitor -- --ignored`.
#[test]
#[ignore = "needs chromium (apt-get install chromium); run with --ignored"]
fn a_headless_browser_shows_the_live_level_causes_and_margin() {
    let prefix = format!("tipguard-test-browser-{}", std::process::id());
    let names = ServiceNames::with_prefix(&prefix);
    let options = MonitorOptions {
        port: 0,
        ..MonitorOptions::new(names.clone())
    };
    let (port, shutdown, monitor) = start(options);
    let publishing = Arc::new(AtomicBool::new(true));
    let feeder = {
        let publishing = Arc::clone(&publishing);
        std::thread::spawn(move || {
            // iceoryx2 ports stay on the thread that made them.
            let supervisor = Endpoint::new("test-supervisor", names).unwrap();
            let commands = supervisor.publisher::<SafetyCommand>().unwrap();
            let statuses = supervisor.publisher::<SupervisorStatus>().unwrap();
            let mut i = 0u64;
            while publishing.load(Ordering::Relaxed) {
                let (command, status) =
                    tilt_stop(i, tipguard_ipc::monotonic_ns(), 4.0_f32.to_radians());
                commands.publish(&command).unwrap();
                statuses.publish(&status).unwrap();
                i += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
        })
    };
    let page = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("view.html");
    let out = std::process::Command::new("chromium")
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=5000",
            "--dump-dom",
        ])
        .arg(format!(
            "file://{}?ws=ws://127.0.0.1:{port}",
            page.display()
        ))
        .output()
        .expect("chromium runs (apt-get install chromium)");
    publishing.store(false, Ordering::Relaxed);
    feeder.join().unwrap();
    shutdown.store(true, Ordering::Relaxed);
    monitor.join().unwrap();
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(
        dom.contains(r#"<div id="level" class="emergency_stop">emergency_stop</div>"#),
        "{dom}"
    );
    assert!(dom.contains(r#"<td id="active">TILT</td>"#), "{dom}");
    assert!(dom.contains(r#"<td id="margin">4.0 deg</td>"#), "{dom}");
}
