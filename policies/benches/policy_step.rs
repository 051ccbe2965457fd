//! Placeholder so the workspace manifest parses; the policies engineer replaces it.
fn main() {}
