//! `scpcal demo` as a user runs it: a whole campaign with its error, `--json` printing only JSON.

use crate::harness::*;

#[test]
fn the_demo_runs_a_whole_campaign_and_prints_its_error() {
    let out = std::process::Command::new(scpcal_bin())
        .arg("demo")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("error against the simulated truth: position "))
        .unwrap_or_else(|| panic!("no error line: {stdout}"));
    let mm: f64 = line["error against the simulated truth: position ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(mm < 1.0, "{line}");
    assert!(
        stdout.contains("accepted calibration cal-000001"),
        "{stdout}"
    );
    // A successful run prints nothing that reads as a failure, and names phases in words.
    assert!(
        !stdout.lines().any(|l| l.starts_with("error:")),
        "a line starts with `error:` on success: {stdout}"
    );
    assert!(stdout.contains("phase: waiting for jig"), "{stdout}");
    // The error line is the last one, and the verdict comes just before it.
    assert_eq!(stdout.lines().last(), Some(line), "{stdout}");
    let lines: Vec<&str> = stdout.lines().collect();
    let verdict = lines
        .iter()
        .rposition(|l| l.starts_with("verdict: "))
        .unwrap_or_else(|| panic!("no verdict line: {stdout}"));
    assert!(
        lines[verdict + 1..lines.len() - 1]
            .iter()
            .all(|l| l.starts_with("  - ")),
        "only the verdict's reasons between it and the last line: {stdout}"
    );
}

#[test]
fn demo_json_prints_only_json_on_stdout() {
    let out = std::process::Command::new(scpcal_bin())
        .args(["demo", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{out:?}");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let summary: serde_json::Value = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("stdout is not one JSON document ({e}): {stdout}"));
    let mm = summary["error"]["position_mm"]
        .as_f64()
        .expect("an error figure");
    assert!(mm < 1.0, "{summary}");
    assert_eq!(
        summary["accepted"]["calibration"], "cal-000001",
        "{summary}"
    );
    // The progress went to stderr.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("started campaign"), "{stderr}");
}
