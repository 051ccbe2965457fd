//! Issue 33: every repository path and crate item the Markdown files name exists. A path is a
//! token in backticks or a link target, of two components or more joined by `/`, with no
//! space, glob, variable or placeholder, whose first component is an entry of the repository's
//! top level or of the Markdown file's own folder (so `DATASET/train` and `/tmp/out` are not
//! paths of this repository). It resolves against the Markdown file's folder, then the root.
//! `path/file.rs::item` also needs `item` defined in that file (a test a hazard row names, a
//! function). `./x` names a place relative to where a program runs (iceoryx2's config search
//! path), not this repository, and is left out. A crate item, `tipguard_core::Tick::new`, needs
//! its crate in the workspace and each of its names defined in that crate's sources.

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

/// Whether `text` defines `name`: an item (`fn name`, `struct name`, ...), or an enum variant
/// or a field (a line that starts with `name` and goes on with `,`, `(`, ` {`, ` =` or `:`).
fn defines(text: &str, name: &str) -> bool {
    let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
    let keywords = [
        "fn ",
        "struct ",
        "enum ",
        "trait ",
        "type ",
        "const ",
        "static ",
        "mod ",
        "macro_rules! ",
    ];
    let item = keywords.iter().any(|keyword| {
        let pattern = format!("{keyword}{name}");
        text.match_indices(&pattern).any(|(at, _)| {
            let before = text[..at].chars().next_back();
            let after = text[at + pattern.len()..].chars().next();
            !before.is_some_and(ident) && !after.is_some_and(ident)
        })
    });
    item || text.lines().any(|line| {
        let line = line.trim_start();
        let line = line.strip_prefix("pub ").unwrap_or(line);
        line.strip_prefix(name).is_some_and(|rest| {
            [",", "(", " {", " =", ":"]
                .iter()
                .any(|next| rest.starts_with(next) && !rest.starts_with("::"))
        })
    })
}

/// The crate item a token names (`tipguard_core::Tick::new` of `tipguard_core::Tick::new(m)`):
/// the crate and the names after it.
fn as_crate_item(token: &str) -> Option<(&str, Vec<&str>)> {
    let end = token
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == ':'))
        .unwrap_or(token.len());
    let path = token[..end].trim_end_matches(':');
    let mut parts = path.split("::");
    let krate = parts.next()?;
    let names: Vec<&str> = parts.collect();
    (krate.starts_with("tipguard_") && !names.is_empty() && names.iter().all(|n| !n.is_empty()))
        .then_some((krate, names))
}

/// Every `.rs` file's text under `dir`, joined.
fn rust_sources(dir: &Path) -> String {
    let mut text = String::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return text;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            text.push_str(&rust_sources(&path));
        } else if path.extension().is_some_and(|e| e == "rs") {
            text.push_str(&std::fs::read_to_string(&path).unwrap_or_default());
            text.push('\n');
        }
    }
    text
}

/// The workspace's crates by their Rust name (`tipguard_core`), each with its folder.
fn workspace_crates() -> Vec<(String, PathBuf)> {
    let root = root();
    let mut dirs: Vec<PathBuf> = Vec::new();
    for parent in [root.clone(), root.join("tools")] {
        for entry in std::fs::read_dir(parent).unwrap().flatten() {
            if entry.path().join("Cargo.toml").is_file() && entry.path() != root {
                dirs.push(entry.path());
            }
        }
    }
    dirs.into_iter()
        .filter_map(|dir| {
            let manifest = std::fs::read_to_string(dir.join("Cargo.toml")).ok()?;
            let name = manifest
                .lines()
                .find_map(|l| l.trim().strip_prefix("name = \""))?
                .trim_end_matches('"')
                .replace('-', "_");
            Some((name, dir))
        })
        .collect()
}

/// The item a `path/file.rs::item` token names after its path `path`.
fn file_item<'a>(token: &'a str, path: &str) -> Option<&'a str> {
    let rest = token.strip_prefix(path)?.strip_prefix("::")?;
    let end = rest
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(rest.len());
    (end > 0).then(|| &rest[..end])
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
        for token in tokens(&text) {
            let Some(path) = as_path(token) else {
                continue;
            };
            let first = path.split('/').next().unwrap_or_default();
            if !names_repository_entry(first, &top, dir) {
                continue;
            }
            checked += 1;
            let shown = file.strip_prefix(&root).unwrap_or(file).display();
            let Some(found) = [dir.join(path), root.join(path)]
                .into_iter()
                .find(|p| p.exists())
            else {
                missing.push(format!("{shown}: {path}"));
                continue;
            };
            // `file.rs::item`: the item is the token's next name.
            if let Some(item) = file_item(token, path)
                && found.is_file()
                && !defines(&std::fs::read_to_string(&found).unwrap_or_default(), item)
            {
                missing.push(format!(
                    "{shown}: {path}::{item} (no such item in the file)"
                ));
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
fn every_crate_item_named_in_the_markdown_files_exists() {
    let root = root();
    let crates = workspace_crates();
    assert!(crates.len() > 15, "found only {crates:?}");
    let mut sources = std::collections::HashMap::new();
    let mut files = Vec::new();
    markdown_files(&root, &mut files);
    let (mut missing, mut checked) = (Vec::new(), 0);
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        let shown = file.strip_prefix(&root).unwrap_or(file).display();
        for (krate, names) in tokens(&text).into_iter().filter_map(as_crate_item) {
            checked += 1;
            let Some((_, dir)) = crates.iter().find(|(name, _)| name == krate) else {
                missing.push(format!("{shown}: {krate} (no such crate in the workspace)"));
                continue;
            };
            let source = sources
                .entry(krate.to_string())
                .or_insert_with(|| rust_sources(&dir.join("src")));
            for name in names.iter().filter(|name| !defines(source, name)) {
                missing.push(format!(
                    "{shown}: {krate}::{} (no `{name}` in the crate)",
                    names.join("::")
                ));
            }
        }
    }
    assert!(
        checked > 15,
        "only {checked} items checked: the scan is broken"
    );
    assert!(
        missing.is_empty(),
        "crate items named in Markdown that do not exist:\n{}",
        missing.join("\n")
    );
}

#[test]
fn the_item_scan_finds_definitions_and_refuses_the_rest() {
    assert_eq!(
        as_crate_item("tipguard_core::Tick::new(&model)"),
        Some(("tipguard_core", vec!["Tick", "new"]))
    );
    assert_eq!(as_crate_item("tipguard_core"), None);
    assert_eq!(as_crate_item("iceoryx2::Node"), None);
    assert_eq!(
        file_item(
            "core/tests/tick.rs::overruns_fed_in()",
            "core/tests/tick.rs"
        ),
        Some("overruns_fed_in")
    );
    let text = "pub struct Tick {\n    pub now_ns: u64,\n}\nenum Level {\n    Warning,\n    Stop = 3,\n}\nfn run_offline() {}\n";
    for name in ["Tick", "now_ns", "Warning", "Stop", "run_offline"] {
        assert!(defines(text, name), "{name}");
    }
    for name in ["Tic", "run", "Level::Warning", "offline"] {
        assert!(!defines(text, name), "{name}");
    }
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
