//! `scpcal --version` names the commit; `scpcal completions` and `scpcal man` produce what the
//! README's service steps install; the unit's `Documentation=` points at installed files.

use clap::Parser;
use scpcal::cli::{self, Cli};
use std::path::Path;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn run(args: &[&str]) -> String {
    let cli = Cli::try_parse_from(args).unwrap();
    let mut out = Vec::new();
    cli::run(&cli, &mut out).unwrap();
    String::from_utf8(out).unwrap()
}

#[test]
fn version_names_the_package_version_and_the_commit() {
    let e = Cli::try_parse_from(["scpcal", "--version"]).unwrap_err();
    assert_eq!(e.kind(), clap::error::ErrorKind::DisplayVersion);
    let text = e.to_string();
    assert!(
        text.starts_with(&format!("scpcal {} (commit ", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
    let commit = text
        .trim()
        .rsplit_once("(commit ")
        .and_then(|(_, c)| c.strip_suffix(')'))
        .unwrap();
    assert!(
        commit == "unknown" || (commit.len() >= 7 && commit.chars().all(|c| c.is_ascii_hexdigit())),
        "{commit}"
    );
}

#[test]
fn completions_and_the_man_page_cover_the_commands() {
    let bash = run(&["scpcal", "completions", "bash"]);
    assert!(
        bash.contains("_scpcal()"),
        "{}",
        &bash[..200.min(bash.len())]
    );
    for sub in ["export", "ctl", "serve", "plan"] {
        assert!(bash.contains(sub), "bash completion lacks {sub}");
    }
    let zsh = run(&["scpcal", "completions", "zsh"]);
    assert!(zsh.starts_with("#compdef scpcal"));
    assert!(
        zsh.contains("rapid") && zsh.contains("ros2"),
        "export formats complete"
    );
    let man = run(&["scpcal", "man"]);
    assert!(
        man.contains(".TH scpcal 1"),
        "{}",
        &man[..200.min(man.len())]
    );
    assert!(man.contains("export"));
}

#[test]
fn the_readme_installs_what_the_units_documentation_names() {
    let unit = std::fs::read_to_string(Path::new(ROOT).join("deploy/scpcal.service")).unwrap();
    let readme = std::fs::read_to_string(Path::new(ROOT).join("README.md")).unwrap();
    let docs: Vec<&str> = unit
        .lines()
        .filter_map(|l| l.strip_prefix("Documentation="))
        .flat_map(|l| l.split_whitespace())
        .collect();
    assert!(!docs.is_empty());
    for d in docs {
        let installed = if let Some(page) = d.strip_prefix("man:") {
            // man:scpcal(1) is installed as .../man1/scpcal.1
            let (name, section) = page.trim_end_matches(')').split_once('(').unwrap();
            format!("man{section}/{name}.{section}")
        } else {
            d.strip_prefix("file://")
                .expect("man: or file://")
                .to_string()
        };
        assert!(
            readme.contains(&installed),
            "Documentation={d}: the README's service steps do not install {installed}"
        );
    }
    assert!(readme.contains("scpcal completions bash"));
    assert!(readme.contains("scpcal man"));
}
