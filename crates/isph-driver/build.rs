//! Records where the `isph` binary was built from, for the provenance
//! block of every `summary.json` (`build`): the git commit, whether the
//! sources that go into the binary (`crates/`, `Cargo.toml`, `Cargo.lock`)
//! differed from that commit, and the cargo profile. Outside a git checkout
//! (a crates.io tarball) the commit is `unknown`.

use std::path::{Path, PathBuf};
use std::process::Command;

fn git(root: &Path, args: &[&str]) -> Option<String> {
    let o = Command::new("git")
        .current_dir(root)
        .args(args)
        .output()
        .ok()?;
    o.status
        .success()
        .then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let root = manifest
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or(manifest.clone());
    let commit = git(&root, &["rev-parse", "HEAD"]);
    let tree = match &commit {
        None => "unknown",
        Some(_) => match git(
            &root,
            &[
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                "crates",
                "Cargo.toml",
                "Cargo.lock",
            ],
        ) {
            Some(s) if s.is_empty() => "clean",
            Some(_) => "modified",
            None => "unknown",
        },
    };
    println!(
        "cargo:rustc-env=ISPH_BUILD_COMMIT={}",
        commit.as_deref().unwrap_or("unknown")
    );
    println!("cargo:rustc-env=ISPH_BUILD_TREE={tree}");
    println!(
        "cargo:rustc-env=ISPH_BUILD_PROFILE={}",
        std::env::var("PROFILE").unwrap_or_else(|_| "unknown".into())
    );
    // re-run when the commit or the sources change (the tree state follows them)
    for p in ["crates", "Cargo.toml", "Cargo.lock"] {
        println!("cargo:rerun-if-changed={}", root.join(p).display());
    }
    if let Some(dir) = git(&root, &["rev-parse", "--absolute-git-dir"]) {
        let dir = PathBuf::from(dir);
        for f in ["HEAD", "index"] {
            println!("cargo:rerun-if-changed={}", dir.join(f).display());
        }
        if let Some(common) = git(&root, &["rev-parse", "--git-common-dir"]) {
            let common = root.join(common);
            println!(
                "cargo:rerun-if-changed={}",
                common.join("packed-refs").display()
            );
            println!(
                "cargo:rerun-if-changed={}",
                common.join("refs/heads").display()
            );
        }
    }
}
