//! Every bad-input case of the loader gives its own error, naming file, line and column.

mod common;

use std::path::{Path, PathBuf};

use tipguard_fileio::testing::{mkfifo, within_20_s};
use tipguard_trials::{Cell, Layout, LoadError, Trial, TrialMeta};

const HEADER: &str = "t,ax,ay,az,gx,gy,gz";

fn parse(text: &str) -> Result<Trial, LoadError> {
    Trial::read_csv(
        text.as_bytes(),
        Path::new("bad.csv"),
        Some(Layout::Tipguard),
        TrialMeta::named("bad"),
    )
}

fn cell(line: u64, column: usize, name: &str) -> Cell {
    Cell {
        path: PathBuf::from("bad.csv"),
        line,
        column,
        name: name.to_owned(),
    }
}

#[test]
fn malformed_number_names_line_and_column() {
    let e = parse(&format!(
        "{HEADER}\n0.0,0,0,9.8,0,0,0\n0.01,0,0,9,8,0,x0,0\n"
    ))
    .unwrap_err();
    // Wrong field count is caught before the cells: this row has 8 fields.
    assert!(
        matches!(
            e,
            LoadError::FieldCount {
                line: 3,
                expected: 7,
                found: 8,
                ..
            }
        ),
        "{e}"
    );

    let e = parse(&format!(
        "{HEADER}\n0.0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,1.2.3,0\n"
    ))
    .unwrap_err();
    match e {
        LoadError::MalformedNumber { at, text } => {
            assert_eq!(at, cell(3, 6, "gy"));
            assert_eq!(text, "1.2.3");
        }
        e => panic!("wrong error {e}"),
    }
}

#[test]
fn malformed_time_names_the_time_column() {
    let e = parse(&format!("{HEADER}\n0.0,0,0,9.8,0,0,0\nabc,0,0,9.8,0,0,0\n")).unwrap_err();
    assert!(
        matches!(&e, LoadError::MalformedNumber { at, text } if *at == cell(3, 1, "t") && text == "abc"),
        "{e}"
    );
}

#[test]
fn empty_cell_is_a_malformed_number() {
    let e = parse(&format!("{HEADER}\n0.0,0,0,9.8,0,0,0\n0.01,0,,9.8,0,0,0\n")).unwrap_err();
    assert!(
        matches!(&e, LoadError::MalformedNumber { at, text } if *at == cell(3, 3, "ay") && text.is_empty()),
        "{e}"
    );
}

#[test]
fn nan_and_infinity_are_rejected() {
    for bad in ["NaN", "nan", "inf", "-inf", "infinity"] {
        let e = parse(&format!(
            "{HEADER}\n0.0,0,0,9.8,0,0,0\n0.01,0,0,{bad},0,0,0\n"
        ))
        .unwrap_err();
        assert!(
            matches!(&e, LoadError::NonFinite { at, text } if *at == cell(3, 4, "az") && text == bad),
            "{bad}: {e}"
        );
    }
    let e = parse(&format!(
        "{HEADER}\nNaN,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n"
    ))
    .unwrap_err();
    assert!(
        matches!(&e, LoadError::NonFinite { at, .. } if *at == cell(2, 1, "t")),
        "{e}"
    );
}

#[test]
fn nan_in_ground_truth_is_rejected() {
    let h = "t,ax,ay,az,gx,gy,gz,roll,pitch,stability_margin,slip_ratio";
    let e = parse(&format!(
        "{h}\n0.0,0,0,9.8,0,0,0,0,0,0.5,0\n0.01,0,0,9.8,0,0,0,0,0,NaN,0\n"
    ))
    .unwrap_err();
    assert!(
        matches!(&e, LoadError::NonFinite { at, .. } if *at == cell(3, 10, "stability_margin")),
        "{e}"
    );
}

#[test]
fn missing_column_is_named() {
    let e = parse("t,ax,ay,az,gx,gz\n0.0,0,0,9.8,0,0\n0.01,0,0,9.8,0,0\n").unwrap_err();
    assert!(
        matches!(&e, LoadError::MissingColumn { column, .. } if column == "gy"),
        "{e}"
    );
    assert!(e.to_string().contains("bad.csv:1"), "{e}");
}

#[test]
fn partial_ground_truth_is_a_missing_column() {
    let e = parse("t,ax,ay,az,gx,gy,gz,roll,pitch\n0,0,0,9.8,0,0,0,0,0\n0.01,0,0,9.8,0,0,0,0,0\n")
        .unwrap_err();
    assert!(
        matches!(&e, LoadError::MissingColumn { column, .. } if column == "stability_margin"),
        "{e}"
    );
}

#[test]
fn duplicate_column_is_rejected() {
    let e = parse("t,ax,ay,az,gx,gy,gz,ax\n0,0,0,9.8,0,0,0,1\n0.01,0,0,9.8,0,0,0,1\n").unwrap_err();
    assert!(
        matches!(&e, LoadError::DuplicateColumn { column, first: 2, second: 8, .. } if column == "ax"),
        "{e}"
    );
}

#[test]
fn duplicated_time_names_its_row() {
    let e = parse(&format!(
        "{HEADER}\n0.0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n"
    ))
    .unwrap_err();
    assert!(
        matches!(&e, LoadError::DuplicatedTime { at, stamp_ns: 10_000_000 } if *at == cell(4, 1, "t")),
        "{e}"
    );
}

#[test]
fn time_going_backwards_names_its_row() {
    let e = parse(&format!(
        "{HEADER}\n0.0,0,0,9.8,0,0,0\n0.02,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n"
    ))
    .unwrap_err();
    assert!(
        matches!(
            &e,
            LoadError::TimeWentBackwards { at, previous_ns: 20_000_000, found_ns: 10_000_000 }
                if *at == cell(4, 1, "t")
        ),
        "{e}"
    );
}

#[test]
fn negative_time_is_out_of_range() {
    let e = parse(&format!(
        "{HEADER}\n-0.01,0,0,9.8,0,0,0\n0.0,0,0,9.8,0,0,0\n"
    ))
    .unwrap_err();
    assert!(
        matches!(&e, LoadError::TimeOutOfRange { at, .. } if *at == cell(2, 1, "t")),
        "{e}"
    );
}

#[test]
fn unknown_label_is_rejected() {
    let e =
        parse("t,ax,ay,az,gx,gy,gz,label\n0,0,0,9.8,0,0,0,normal\n0.01,0,0,9.8,0,0,0,tipping\n")
            .unwrap_err();
    assert!(
        matches!(&e, LoadError::UnknownLabel { at, text } if *at == cell(3, 8, "label") && text == "tipping"),
        "{e}"
    );
}

#[test]
fn empty_file_and_header_only_are_rejected() {
    assert!(matches!(parse("").unwrap_err(), LoadError::Empty { .. }));
    assert!(matches!(
        parse(&format!("{HEADER}\n")).unwrap_err(),
        LoadError::TooFewSamples { found: 0, .. }
    ));
    assert!(matches!(
        parse(&format!("{HEADER}\n0,0,0,9.8,0,0,0\n")).unwrap_err(),
        LoadError::TooFewSamples { found: 1, .. }
    ));
}

#[test]
fn unknown_layout_is_rejected_when_detecting() {
    let e = Trial::read_csv(
        "a,b\n1,2\n".as_bytes(),
        Path::new("x.csv"),
        None,
        TrialMeta::named("x"),
    )
    .unwrap_err();
    assert!(matches!(e, LoadError::UnknownLayout { .. }), "{e}");
}

#[test]
fn borealtc_layout_without_a_gyro_column_is_a_missing_column() {
    let e = Trial::read_csv(
        "time,wx,wy,ax,ay,az\n0,0,0,0,0,9.8\n0.01,0,0,0,0,9.8\n".as_bytes(),
        Path::new("imu.csv"),
        Some(Layout::BorealTc),
        TrialMeta::named("x"),
    )
    .unwrap_err();
    assert!(
        matches!(&e, LoadError::MissingColumn { column, .. } if column == "wz"),
        "{e}"
    );
}

#[test]
fn missing_file_is_an_open_error() {
    let e = Trial::load("/nonexistent/tipguard/trial.csv").unwrap_err();
    assert!(matches!(e, LoadError::Open { .. }), "{e}");
}

#[test]
fn bad_sidecar_json_names_line_and_column() {
    let dir = common::scratch("bad-sidecar");
    let csv = dir.join("t.csv");
    std::fs::write(
        &csv,
        format!("{HEADER}\n0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n"),
    )
    .unwrap();
    std::fs::write(
        dir.join("t.json"),
        "{\n  \"format\": \"tipguard-trial/1\",\n  \"name\": 5\n}\n",
    )
    .unwrap();
    let e = Trial::load(&csv).unwrap_err();
    assert!(matches!(e, LoadError::SidecarParse { line: 3, .. }), "{e}");

    std::fs::write(
        dir.join("t.json"),
        "{\"format\": \"other/2\", \"name\": \"t\"}",
    )
    .unwrap();
    let e = Trial::load(&csv).unwrap_err();
    assert!(
        matches!(&e, LoadError::SidecarFormat { found, .. } if found == "other/2"),
        "{e}"
    );
}

#[test]
fn error_messages_name_file_line_and_column() {
    let e = parse(&format!(
        "{HEADER}\n0.0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,zz,0\n"
    ))
    .unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("bad.csv:3:6"), "{msg}");
    assert!(msg.contains("`gy`"), "{msg}");
    assert!(msg.contains("\"zz\""), "{msg}");
}

/// Regression guard for "no panics on bad input": thousands of corrupted files (bytes
/// flipped, cut short, fields added or removed) all load or fail with an error.
#[test]
fn corrupted_files_never_panic() {
    let good = "t,ax,ay,az,gx,gy,gz,roll,pitch,stability_margin,slip_ratio,label\n\
                0.0,0.1,-0.2,9.8,0.01,0.02,0.03,0.0,0.1,0.6,0.0,normal\n\
                0.01,0.1,-0.2,9.8,0.01,0.02,0.03,0.0,0.1,0.6,0.0,slip\n\
                0.02,0.1,-0.2,9.8,0.01,0.02,0.03,0.0,0.1,0.6,0.0,tip_over_risk\n";
    let alphabet = b"0123456789.,-+eEnaN\n\r \"x\xff";
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut ok, mut err) = (0, 0);
    for _ in 0..5000 {
        let mut bytes = good.as_bytes().to_vec();
        for _ in 0..1 + next() % 4 {
            let at = (next() as usize) % bytes.len();
            match next() % 3 {
                0 => bytes[at] = alphabet[(next() as usize) % alphabet.len()],
                1 => bytes.truncate(at.max(1)),
                _ => bytes.insert(at, alphabet[(next() as usize) % alphabet.len()]),
            }
        }
        match Trial::read_csv(
            &bytes[..],
            Path::new("fuzz.csv"),
            None,
            TrialMeta::named("f"),
        ) {
            Ok(t) => {
                assert!(t.len() >= 2);
                ok += 1;
            }
            Err(e) => {
                assert!(!e.to_string().is_empty());
                err += 1;
            }
        }
    }
    assert!(ok > 0 && err > 0, "ok {ok}, err {err}");
}

/// Red team, issue 12 item 8: a FIFO as the trial hung for ever, and /dev/zero grew until the
/// process aborted (exit 134). Anything but a regular file is refused, naming the path.
#[test]
fn regression_a_fifo_or_device_as_a_trial_is_refused_without_hanging() {
    let dir = std::env::temp_dir().join(format!("tipguard-trials-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("fifo.csv");
    mkfifo(&fifo);
    type Loader = fn(&Path) -> Result<Trial, LoadError>;
    let loaders: [(&str, Loader); 3] = [
        ("load", |p| Trial::load(p)),
        ("load_any", |p| Trial::load_any(p)),
        ("load_borealtc", |p| Trial::load_borealtc(p)),
    ];
    for (name, load) in loaders {
        let path = fifo.clone();
        let error = within_20_s(name, move || load(&path)).unwrap_err();
        assert_eq!(
            error.to_string(),
            format!(
                "cannot read trial file: {} is a FIFO, not a regular file",
                fifo.display()
            ),
            "{name}"
        );
    }
    // A FIFO as the sidecar of a real CSV.
    let csv = dir.join("with_fifo_sidecar.csv");
    std::fs::write(
        &csv,
        "t,ax,ay,az,gx,gy,gz\n0,0,0,9.81,0,0,0\n0.01,0,0,9.81,0,0,0\n",
    )
    .unwrap();
    mkfifo(&dir.join("with_fifo_sidecar.json"));
    let error = within_20_s("sidecar", move || Trial::load(&csv)).unwrap_err();
    assert!(
        error.to_string().contains("is a FIFO, not a regular file"),
        "{error}"
    );
    for device in ["/dev/zero", "/dev/null"] {
        let error = within_20_s(device, move || Trial::load_any(device)).unwrap_err();
        assert!(
            error
                .to_string()
                .contains("is a character device, not a regular file"),
            "{error}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The CSV cap is 1 GiB: a larger file (sparse here, so the test writes nothing) is refused
/// before a byte is parsed.
#[test]
fn a_trial_over_the_size_cap_is_refused() {
    let dir = std::env::temp_dir().join(format!("tipguard-trials-cap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("huge.csv");
    let file = std::fs::File::create(&path).unwrap();
    file.set_len((1 << 30) + 1).unwrap();
    let error = within_20_s("huge", {
        let path = path.clone();
        move || Trial::load_any(&path)
    })
    .unwrap_err();
    assert!(
        error
            .to_string()
            .contains("is larger than the 1073741824-byte cap"),
        "{error}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
