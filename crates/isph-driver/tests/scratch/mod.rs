//! A fresh scratch directory per test process, suite and name.
use std::path::PathBuf;

/// `<tmp>/isph-<suite>-<pid>-<name>`, emptied and created.
pub fn dir(suite: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("isph-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
