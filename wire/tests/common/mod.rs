//! What the mirror tests share: running a mirror (a C driver, a Python script) on a script
//! of lines given on its standard input.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

/// `program args` with `input` on its standard input; its standard output (its standard error
/// goes to the test's). Panics naming the program if it cannot run or does not succeed.
pub fn run(program: &Path, args: &[&Path], input: &str) -> String {
    let mut child = Command::new(program)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", program.display()));
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success(), "{} failed", program.display());
    String::from_utf8(output.stdout).unwrap()
}
