//! Issue 33: every repository path the Markdown files name exists. A path is a token in
//! backticks or a link target, of two components or more joined by `/`, with no space, glob,
//! variable or placeholder, whose first component is an entry of the repository's top level or
//! of the Markdown file's own folder (so `DATASET/train`, `/tmp/out` and a crate's API path are
//! not paths of this repository). It resolves against the Markdown file's folder, then the
//! root. `path/file.rs::item` is checked for the file. `./x` names a place relative to where a
//! program runs (iceoryx2's config search path), not this repository, and is left out.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Folders that hold build output, VCS data or caches: never repository paths, even where they
/// exist (CI builds in the clone, so `target/` is there; a developer's may be elsewhere).
const NOT_OURS: [&str; 4] = ["target", ".git", "node_modules", "__pycache__"];

/// Whether a path whose first component is `first` names something of this repository: an
/// entry of the top level or of the Markdown file's folder `dir`, and not build output.
fn names_repository_entry(first: &str, top: &[String], dir: &Path) -> bool {
    !NOT_OURS.contains(&first) && (top.iter().any(|t| t == first) || dir.join(first).exists())
}

/// Every `.md` file under `dir`, outside build output, VCS data and caches.
fn markdown_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().into_owned();
        if path.is_dir() {
            if !NOT_OURS.contains(&name.as_str()) && !name.starts_with('.') {
                markdown_files(&path, out);
            }
        } else if name.ends_with(".md") {
            out.push(path);
        }
    }
}

/// The candidate tokens of a Markdown text: backticked spans and link targets.
fn tokens(text: &str) -> Vec<&str> {
    let mut out: Vec<&str> = text.split('`').skip(1).step_by(2).collect();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        if let Some(end) = rest.find(')') {
            out.push(&rest[..end]);
        }
    }
    out
}

/// The path a token names, if it looks like a repository path at all.
fn as_path(token: &str) -> Option<&str> {
    let t = token
        .split("::")
        .next()?
        .trim_end_matches(['.', ',', ';', ':']);
    let plain = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-' | '/');
    let parts: Vec<&str> = t.trim_end_matches('/').split('/').collect();
    let ok = t.chars().all(plain)
        && parts.len() >= 2
        && parts.iter().all(|p| !p.is_empty())
        && !t.starts_with("./")
        && !t.starts_with('/');
    ok.then_some(t)
}

#[test]
fn every_repository_path_named_in_the_markdown_files_exists() {
    let root = root();
    let top: Vec<String> = std::fs::read_dir(&root)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    let mut files = Vec::new();
    markdown_files(&root, &mut files);
    assert!(files.len() > 10, "found only {files:?}");
    let mut missing = Vec::new();
    let mut checked = 0;
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let dir = file.parent().unwrap();
        for path in tokens(&text).into_iter().filter_map(as_path) {
            let first = path.split('/').next().unwrap_or_default();
            if !names_repository_entry(first, &top, dir) {
                continue;
            }
            checked += 1;
            if !dir.join(path).exists() && !root.join(path).exists() {
                let shown = file.strip_prefix(&root).unwrap_or(file);
                missing.push(format!("{}: {path}", shown.display()));
            }
        }
    }
    assert!(
        checked > 100,
        "only {checked} paths checked: the scan is broken"
    );
    assert!(
        missing.is_empty(),
        "paths named in Markdown that do not exist:\n{}",
        missing.join("\n")
    );
}

#[test]
fn the_scan_takes_repository_paths_and_leaves_the_rest() {
    assert_eq!(as_path("core/src/tick.rs"), Some("core/src/tick.rs"));
    assert_eq!(
        as_path("tests/faults.rs::stuck_axis"),
        Some("tests/faults.rs")
    );
    assert_eq!(as_path("tools/"), None);
    assert_eq!(as_path("tipguard reset --start"), None);
    assert_eq!(as_path("../shared/data/borealtc/*/*.csv"), None);
    assert_eq!(as_path("./config/iceoryx2.toml"), None);
    assert_eq!(as_path("/tmp/out"), None);
    // Build output is not the repository's, even where a build put it at the top level (CI
    // builds in its clone: stop 38 failed on `target/latency/report.md`).
    let top = ["target".to_string(), "core".to_string()];
    let dir = root();
    assert!(!names_repository_entry("target", &top, &dir));
    assert!(names_repository_entry("core", &top, &dir));
    assert_eq!(
        tokens("see `a/b.rs` and [x](c/d.md)"),
        vec!["a/b.rs", "c/d.md"]
    );
}
