//! Records the git commit the binary is built from, for `scpcal --version`. Without git, or
//! outside a checkout (a source tarball), the commit is "unknown" and the build goes on.

use std::path::PathBuf;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (!text.is_empty()).then_some(text)
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=SCPCAL_GIT_COMMIT");
    let commit = std::env::var("SCPCAL_GIT_COMMIT")
        .ok()
        .filter(|c| !c.is_empty())
        .or_else(|| git(&["rev-parse", "--short=12", "HEAD"]))
        .unwrap_or_else(|| "unknown".into());
    // Rebuild when HEAD moves: the checkout's HEAD and the branch it points at.
    if let Some(dir) = git(&["rev-parse", "--git-dir"]).map(PathBuf::from) {
        let head = dir.join("HEAD");
        if head.is_file() {
            println!("cargo:rerun-if-changed={}", head.display());
        }
        if let (Some(common), Some(branch)) = (
            git(&["rev-parse", "--git-common-dir"]).map(PathBuf::from),
            git(&["symbolic-ref", "-q", "HEAD"]),
        ) {
            for path in [common.join(&branch), common.join("packed-refs")] {
                if path.is_file() {
                    println!("cargo:rerun-if-changed={}", path.display());
                }
            }
        }
    }
    println!("cargo:rustc-env=SCPCAL_GIT_COMMIT={commit}");
}
