//! The Rust version the README states is the one that really builds the tests: `rust-version`
//! in Cargo.toml is at least every locked dependency's own `rust-version` (dev-dependencies
//! included: the locked proptest needs 1.88), and the README names it. Offline: the manifests
//! come from cargo's unpacked registry sources (`$CARGO_HOME/registry/src`). Our own code's use
//! of newer standard-library items is what clippy's `incompatible_msrv` lint (CI: `-D warnings`)
//! checks against the same `rust-version`.

use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn version(text: &str) -> Vec<u64> {
    text.split('.')
        .map(|p| {
            p.parse()
                .unwrap_or_else(|_| panic!("`{text}` is not a version"))
        })
        .collect()
}

fn cargo_home() -> PathBuf {
    std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| Path::new(&h).join(".cargo")))
        .expect("CARGO_HOME or HOME")
}

fn rust_version_of(manifest: &Path) -> Option<Vec<u64>> {
    let text = std::fs::read_to_string(manifest).ok()?;
    let value: toml::Value = toml::from_str(&text).ok()?;
    value
        .get("package")?
        .get("rust-version")?
        .as_str()
        .map(version)
}

#[test]
fn rust_version_covers_every_locked_dependency_and_the_readme_states_it() {
    let ours = rust_version_of(&Path::new(ROOT).join("Cargo.toml")).expect("our rust-version");
    let lock: toml::Value =
        toml::from_str(&std::fs::read_to_string(Path::new(ROOT).join("Cargo.lock")).unwrap())
            .unwrap();
    let registries: Vec<PathBuf> = std::fs::read_dir(cargo_home().join("registry/src"))
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    let mut checked = 0;
    let mut registry_packages = 0;
    let mut highest: (Vec<u64>, String) = (vec![0], String::new());
    for p in lock["package"].as_array().unwrap() {
        let Some(source) = p.get("source").and_then(|s| s.as_str()) else {
            continue; // our own crate
        };
        if !source.starts_with("registry+") {
            continue;
        }
        registry_packages += 1;
        let name = p["name"].as_str().unwrap();
        let v = p["version"].as_str().unwrap();
        let Some(needed) = registries
            .iter()
            .find_map(|r| rust_version_of(&r.join(format!("{name}-{v}")).join("Cargo.toml")))
            .or_else(|| {
                // Unpacked but declaring none: nothing to check.
                registries
                    .iter()
                    .any(|r| r.join(format!("{name}-{v}")).is_dir())
                    .then(|| vec![0])
            })
        else {
            continue; // not unpacked here (a platform this machine does not build for)
        };
        checked += 1;
        assert!(
            needed <= ours,
            "{name} {v} needs Rust {needed:?}, Cargo.toml says rust-version {ours:?}"
        );
        if needed > highest.0 {
            highest = (needed, format!("{name} {v}"));
        }
    }
    assert!(
        checked * 2 >= registry_packages,
        "only {checked} of {registry_packages} locked packages are unpacked under {}: build first",
        cargo_home().display()
    );
    // Not higher than needed either: the README's figure is the real minimum of the dependencies.
    assert_eq!(
        ours, highest.0,
        "rust-version {ours:?} is above what any dependency needs (highest: {})",
        highest.1
    );
    let stated: Vec<String> = ours.iter().map(u64::to_string).collect();
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let needle = format!("Rust {} or later", stated.join("."));
    assert!(
        readme.contains(&needle),
        "README.md does not say `{needle}`"
    );
}
