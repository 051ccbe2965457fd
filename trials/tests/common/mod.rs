//! Helpers shared by the integration tests: a scratch folder per test.

use std::path::PathBuf;

/// A fresh, empty folder under the system temp dir, unique to `name` and this process.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tipguard-trials-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
