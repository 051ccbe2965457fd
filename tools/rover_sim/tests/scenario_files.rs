//! Issue 31 item 4: scenarios are files. The catalogue is `scenarios/`, one file per name;
//! a user's file reads the same way, and a bad one is refused with the file and the key.

use std::path::{Path, PathBuf};

use tipguard_profile::RoverProfile;

use tipguard_rover_sim::{
    Drive, Hazard, SCENARIOS, Scenario, ScenarioFileError, Variant, dynamic_variant,
    is_normal_driving, scenario,
};

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

#[test]
fn the_catalogue_is_the_scenarios_folder_one_file_per_name() {
    let mut on_disk: Vec<String> = std::fs::read_dir(scenarios_dir())
        .unwrap()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_suffix(".toml").map(str::to_owned)
        })
        .collect();
    on_disk.sort();
    let mut names: Vec<String> = SCENARIOS.iter().map(|s| s.to_string()).collect();
    names.sort();
    assert_eq!(
        on_disk, names,
        "every file in scenarios/ is in the catalogue, and back"
    );
    for name in SCENARIOS {
        let path = scenarios_dir().join(format!("{name}.toml"));
        let from_file = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(from_file.name, *name, "{}", path.display());
        assert_eq!(
            Some(from_file),
            scenario(name),
            "{name}: the built-in copy is the file"
        );
    }
}

/// A dynamic scenario's file says its family, and its hazard matches its variant: the twin is
/// normal driving, the near miss and the tip-over are risk runs. Every other file is in no
/// family.
#[test]
fn each_file_says_its_family_and_hazard_as_its_name_does() {
    for name in SCENARIOS {
        let s = scenario(name).unwrap();
        match dynamic_variant(name) {
            Some((family, variant)) => {
                assert_eq!(s.family.as_deref(), Some(family), "{name}");
                let hazard = match variant {
                    Variant::Twin => Hazard::Normal,
                    Variant::NearMiss | Variant::TipOver => Hazard::Risk,
                };
                assert_eq!(s.hazard, hazard, "{name}");
            }
            None => assert_eq!(s.family, None, "{name}"),
        }
        assert_eq!(
            is_normal_driving(name),
            s.hazard == Hazard::Normal,
            "{name}"
        );
    }
    assert_eq!(scenario("slip_loose_slope").unwrap().hazard, Hazard::Slip);
    assert_eq!(scenario("ascent_35").unwrap().hazard, Hazard::Risk);
    assert!(!is_normal_driving("no_such_scenario"));
}

const MINIMAL: &str = r#"
name = "my_slope"
description = "a 20 degree slope driven across"
hazard = "normal"
rover = "asguard"
duration_s = 10.0

[start]
at_m = [6.0, -9.0]
heading_deg = 90.0

[terrain]
size_m = 32.0

[[terrain.ramps]]
angle_deg = 20.0
azimuth_rad = 0.0
start_m = 0.0
length_m = 12.0

[drive]
script = [{ duration_s = 10.0, speed_mps = 0.3, yaw_rate_radps = 0.0 }]
"#;

#[test]
fn a_users_file_needs_only_what_makes_its_run_and_simulates() {
    let s = Scenario::parse(MINIMAL, Path::new("my_slope.toml")).unwrap();
    assert_eq!(s.hazard, Hazard::Normal);
    assert_eq!(s.family, None);
    assert_eq!(s.rover, RoverProfile::asguard().rover);
    assert_eq!(s.imu.rate_hz, 100);
    assert_eq!(s.settle_s, 1.0);
    assert_eq!(s.physics_hz, 400);
    assert_eq!(s.terrain.base_friction, 0.9);
    assert!((s.start.heading_rad - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    let trial = tipguard_rover_sim::simulate(&s, 1).unwrap();
    assert_eq!(trial.len(), 1000);
}

#[test]
fn a_file_names_its_rover_by_profile_and_the_imu_runs_at_its_rate() {
    let husky = MINIMAL.replace(r#"rover = "asguard""#, r#"rover = "husky""#);
    let s = Scenario::parse(&husky, Path::new("h.toml")).unwrap();
    let profile = RoverProfile::husky();
    assert_eq!(s.rover, profile.rover);
    assert_eq!(s.imu.rate_hz, profile.imu_rate_hz);

    // A profile file beside the scenario file.
    let dir = std::env::temp_dir().join(format!("tipguard-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("mine.toml"), tipguard_profile::HUSKY_TOML).unwrap();
    let mine = MINIMAL.replace(r#"rover = "asguard""#, r#"rover = "mine.toml""#);
    std::fs::write(dir.join("s.toml"), &mine).unwrap();
    let s = Scenario::load(dir.join("s.toml")).unwrap();
    assert_eq!(s.rover, profile.rover);
    let missing = MINIMAL.replace(r#"rover = "asguard""#, r#"rover = "nowhere.toml""#);
    let e = Scenario::parse(&missing, &dir.join("s.toml")).unwrap_err();
    assert!(
        matches!(&e, ScenarioFileError::Rover { rover, .. } if rover == "nowhere.toml"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Bad files are refused with the file and the key, never simulated with a value the physics
/// engine would panic or hang on, nor read with a key left out of the scenario.
#[test]
fn a_bad_file_is_refused_naming_the_file_and_the_key() {
    let path = Path::new("bad.toml");
    let range = |text: &str| match Scenario::parse(text, path) {
        Err(ScenarioFileError::Range { key, .. }) => key,
        other => panic!("not a range error: {other:?}"),
    };
    let cases = [
        ("duration_s = 10.0", "duration_s = -1.0", "duration_s"),
        ("duration_s = 10.0", "duration_s = 1e9", "duration_s"),
        (
            "size_m = 32.0",
            "size_m = 32.0\ncell_m = 0.0",
            "terrain.cell_m",
        ),
        ("size_m = 32.0", "size_m = 5000.0", "terrain.size_m"),
        ("at_m = [6.0, -9.0]", "at_m = [60.0, -9.0]", "start.at_m[0]"),
        (
            "angle_deg = 20.0",
            "angle_deg = 85.0",
            "terrain.ramps[0].angle_deg",
        ),
        (
            "length_m = 12.0",
            "length_m = 0.0",
            "terrain.ramps[0].length_m",
        ),
        (
            "angle_deg = 20.0",
            "angle_deg = nan",
            "terrain.ramps[0].angle_deg",
        ),
        ("size_m = 32.0", "size_m = inf", "terrain.size_m"),
        (
            "size_m = 32.0",
            "size_m = 32.0\n[[terrain.rocks]]\nat_m = [0.0, 0.0]\nradius_m = 0.2\nprotrusion_m = 0.5",
            "terrain.rocks[0].protrusion_m",
        ),
    ];
    for (from, to, key) in cases {
        let text = MINIMAL.replacen(from, to, 1);
        assert_ne!(text, MINIMAL, "{from}");
        assert_eq!(range(&text), key, "{to}");
    }
    // Missing, unknown and mistyped keys, and an IMU rate that is not the rover's.
    for (from, to) in [
        ("hazard = \"normal\"\n", ""),
        ("rover = \"asguard\"\n", ""),
        ("hazard = \"normal\"", "hazard = \"dangerous\""),
        ("duration_s = 10.0", "duration_s = 10.0\nspeed = 3.0"),
        ("size_m = 32.0", "size_m = 32.0\nbump = [1.0, 0.1, 1.0]"),
        ("script", "scripted"),
        ("duration_s = 10.0", "duration_s = \"ten\""),
    ] {
        let text = MINIMAL.replacen(from, to, 1);
        assert_ne!(text, MINIMAL, "{from}");
        let e = Scenario::parse(&text, path).unwrap_err();
        assert!(matches!(e, ScenarioFileError::Parse { .. }), "{to}: {e}");
        assert!(e.to_string().starts_with("bad.toml: not a scenario"), "{e}");
    }
    let imu = format!(
        "{MINIMAL}\n[imu]\n{}",
        toml::to_string(&tipguard_rover_sim::ImuConfig {
            rate_hz: 200,
            ..Default::default()
        })
        .unwrap()
    );
    let e = Scenario::parse(&imu, path).unwrap_err();
    assert!(
        matches!(
            e,
            ScenarioFileError::ImuRate {
                file_hz: 200,
                profile_hz: 100,
                ..
            }
        ),
        "{e}"
    );
    let waypoints = MINIMAL.replace(
        "script = [{ duration_s = 10.0, speed_mps = 0.3, yaw_rate_radps = 0.0 }]",
        "waypoints = { points_m = [], speed_mps = 0.3, reach_m = 0.5 }",
    );
    assert_eq!(range(&waypoints), "drive.waypoints.points_m");
    let ok = MINIMAL.replace(
        "script = [{ duration_s = 10.0, speed_mps = 0.3, yaw_rate_radps = 0.0 }]",
        "waypoints = { points_m = [[8.0, 0.0]], speed_mps = 0.3, reach_m = 0.5 }",
    );
    let s = Scenario::parse(&ok, path).unwrap();
    assert!(matches!(s.drive, Drive::Waypoints { .. }));
}
