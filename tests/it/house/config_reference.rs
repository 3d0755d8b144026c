//! `config/reference.toml` (printed by `scpcal config --defaults`) against the configuration
//! types: it loads as a valid configuration; every key the types know appears in it, active or
//! as a commented `# key = value` line; every value a type can take from a closed list is named;
//! and every key that has a default shows that default.
//!
//! The set of keys is derived from serde: the reference is parsed into `RawConfig` (which fills
//! in every default) and serialised to JSON, where absent options appear as `null`, so a field
//! added to any configuration type shows up here without anyone listing it.

use scpcal::cli::config::REFERENCE;
use scpcal::core::plan::{Criterion, Objective};
use scpcal::core::profile::LineOrientation;
use scpcal::core::robot::DhConvention;
use scpcal::daemon::config::{self, KinematicsMode, Method, RawConfig};
use scpcal::daemon::plc::opcua::settings::{AnonymousAccess, SecurityPolicyName};
use scpcal::devices::robot::config::{FlowControl, Parity};
use scpcal::devices::robot::LinkConfig;
use scpcal::devices::sensor::SensorMode;
use serde::de::DeserializeOwned;
use serde_json::Value;
use std::collections::BTreeSet;

const FILE: &str = "config/reference.toml";

/// Maps whose keys are names the user chooses (normalised to `*`).
fn is_user_map(path: &str) -> bool {
    path == "campaigns"
}

fn join(prefix: &str, key: &str) -> String {
    if is_user_map(prefix) {
        format!("{prefix}.*")
    } else if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// Every key path in a JSON tree: `a.b`, arrays of tables as `a[].b`, user maps as `a.*`.
fn json_paths(prefix: &str, v: &Value, out: &mut BTreeSet<String>) {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                let path = join(prefix, k);
                out.insert(path.clone());
                json_paths(&path, child, out);
            }
        }
        Value::Array(items) if items.iter().any(Value::is_object) => {
            let path = format!("{prefix}[]");
            for item in items {
                json_paths(&path, item, out);
            }
        }
        _ => {}
    }
}

/// The same for a TOML tree.
fn toml_paths(prefix: &str, v: &toml::Value, out: &mut BTreeSet<String>) {
    let as_json = serde_json::to_value(v).expect("TOML converts to JSON");
    json_paths(prefix, &as_json, out);
}

/// A commented setting: its line, the table it sits in and the parsed `key = value`.
struct Commented {
    line: usize,
    table: String,
    key: String,
    kv: toml::Table,
}

/// The table each line of the reference belongs to, and its commented settings. Prose
/// comments do not parse as a key-value pair; commented settings do.
fn scan() -> (Vec<String>, Vec<Commented>) {
    let mut tables = Vec::new();
    let mut commented = Vec::new();
    let mut table = String::new();
    for (i, line) in REFERENCE.lines().enumerate() {
        if let Some(header) = line.strip_prefix("[[").and_then(|l| l.strip_suffix("]]")) {
            table = normalise_header(header) + "[]";
        } else if let Some(header) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            table = normalise_header(header);
        } else if let Some(text) = line.strip_prefix('#') {
            if let Ok(kv) = toml::from_str::<toml::Table>(text.trim()) {
                if let Some(key) = kv.keys().next().cloned() {
                    commented.push(Commented {
                        line: i,
                        table: table.clone(),
                        key,
                        kv,
                    });
                }
            }
        }
        tables.push(table.clone());
    }
    (tables, commented)
}

/// Every key the reference documents: its active keys, and the keys of its commented
/// `# key = value` lines under the table they appear in.
fn documented_paths() -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let active: toml::Value = toml::from_str(REFERENCE).expect("the reference is TOML");
    toml_paths("", &active, &mut out);
    for c in scan().1 {
        toml_paths(&c.table, &toml::Value::Table(c.kv), &mut out);
    }
    out
}

/// The reference with one commented setting switched on (replacing an active key of the same
/// name in its table, as an alternative form does).
fn with_setting_on(tables: &[String], c: &Commented) -> String {
    let mut text = String::new();
    for (i, line) in REFERENCE.lines().enumerate() {
        if i == c.line {
            text.push_str(line.trim_start_matches('#').trim());
        } else if tables[i] == c.table
            && line
                .split_once('=')
                .is_some_and(|(k, _)| k.trim() == c.key && !line.starts_with('#'))
        {
            continue;
        } else {
            text.push_str(line);
        }
        text.push('\n');
    }
    text
}

/// `campaigns.planned.placements.generate` -> `campaigns.*.placements[].generate`.
fn normalise_header(header: &str) -> String {
    let parts: Vec<&str> = header.split('.').collect();
    let mut path = String::new();
    for (i, part) in parts.iter().enumerate() {
        path = join(&path, part);
        // A table below an array of tables (`[[a.b]]` then `[a.b.c]`) sits in its last element.
        if path.ends_with("placements") && i + 1 < parts.len() {
            path.push_str("[]");
        }
    }
    path
}

#[test]
fn the_reference_loads_as_a_valid_configuration() {
    let settings = config::parse(REFERENCE, FILE).unwrap_or_else(|e| panic!("{e}"));
    assert!(settings.campaigns.contains_key("default"));
    assert!(settings.campaigns.contains_key("planned"));
}

#[test]
fn every_configuration_key_is_in_the_reference() {
    let raw: RawConfig = toml::from_str(REFERENCE).expect("the reference parses");
    let mut existing = BTreeSet::new();
    json_paths("", &serde_json::to_value(&raw).unwrap(), &mut existing);
    // Options and alternative forms: each commented setting switched on must load, and adds
    // the keys of its serialised form (a measured jig's strings, the serial link's defaults).
    let (tables, commented) = scan();
    for c in &commented {
        let text = with_setting_on(&tables, c);
        let raw: RawConfig = toml::from_str(&text).unwrap_or_else(|e| {
            panic!(
                "{FILE}:{}: the commented setting does not load: {e}",
                c.line + 1
            )
        });
        json_paths("", &serde_json::to_value(&raw).unwrap(), &mut existing);
    }
    let documented = documented_paths();
    let missing: Vec<&String> = existing.difference(&documented).collect();
    assert!(
        missing.is_empty(),
        "keys the configuration types know but {FILE} does not document: {missing:?}"
    );
    // And the reference documents nothing that does not exist.
    let unknown: Vec<&String> = documented.difference(&existing).collect();
    assert!(
        unknown.is_empty(),
        "{FILE} documents keys that do not exist: {unknown:?}"
    );
}

/// The variant names serde knows for `T`, read from its "unknown variant" error.
fn variants<T: DeserializeOwned>(probe: Value) -> Vec<String> {
    let message = match serde_json::from_value::<T>(probe) {
        Ok(_) => panic!("the probe value must not be a variant"),
        Err(e) => e.to_string(),
    };
    let expected = message
        .split_once("expected")
        .unwrap_or_else(|| panic!("no variant list in `{message}`"))
        .1;
    expected
        .split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

#[test]
fn every_value_of_every_closed_list_is_named() {
    let bogus = || Value::String("no-such-value".into());
    let lists: Vec<(&str, Vec<String>)> = vec![
        ("robot.convention", variants::<DhConvention>(bogus())),
        ("links.sensor.mode", variants::<SensorMode>(bogus())),
        (
            "sensor.extraction.orientation",
            variants::<LineOrientation>(bogus()),
        ),
        ("estimator.method", variants::<Method>(bogus())),
        ("estimator.kinematics", variants::<KinematicsMode>(bogus())),
        ("plan.criterion", variants::<Criterion>(bogus())),
        ("plan.objective", variants::<Objective>(bogus())),
        ("link.parity", variants::<Parity>(bogus())),
        ("link.flow_control", variants::<FlowControl>(bogus())),
        (
            "opcua.security_policies",
            variants::<SecurityPolicyName>(bogus()),
        ),
        ("opcua.anonymous", variants::<AnonymousAccess>(bogus())),
        (
            "links.robot.link.kind",
            variants::<LinkConfig>(serde_json::json!({ "kind": "no-such-kind" })),
        ),
    ];
    for (key, names) in lists {
        assert!(names.len() >= 2, "{key}: {names:?}");
        for name in names {
            assert!(
                REFERENCE.contains(&format!("\"{name}\"")),
                "{FILE} does not name the value \"{name}\" of {key}"
            );
        }
    }
}

/// Every table key of `v`, as a list of steps from the root (array elements by index).
fn removable_paths(v: &toml::Value, here: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    match v {
        toml::Value::Table(t) => {
            for (k, child) in t {
                here.push(Step::Key(k.clone()));
                out.push(here.clone());
                removable_paths(child, here, out);
                here.pop();
            }
        }
        toml::Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                here.push(Step::Index(i));
                removable_paths(child, here, out);
                here.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn remove(v: &mut toml::Value, path: &[Step]) {
    let (last, parents) = path.split_last().expect("a non-empty path");
    let mut node = v;
    for step in parents {
        node = match step {
            Step::Key(k) => node.get_mut(k.as_str()).expect("path exists"),
            Step::Index(i) => node.get_mut(*i).expect("path exists"),
        };
    }
    if let (Step::Key(k), Some(t)) = (last, node.as_table_mut()) {
        t.remove(k);
    }
}

/// `sim` absent means the built-in cell: compare the two as the daemon uses them.
fn normalised(mut raw: RawConfig) -> RawConfig {
    raw.sim.get_or_insert_with(Default::default);
    raw
}

#[test]
fn every_key_with_a_default_shows_its_default() {
    let full: toml::Value = toml::from_str(REFERENCE).unwrap();
    let expected = normalised(full.clone().try_into().expect("the reference parses"));
    let mut paths = Vec::new();
    removable_paths(&full, &mut Vec::new(), &mut paths);
    let mut defaulted = 0;
    for path in paths {
        // A campaign is a user's entry, not a key with a default.
        if matches!(path.as_slice(), [Step::Key(c), Step::Key(_)] if c == "campaigns") {
            continue;
        }
        let mut without = full.clone();
        remove(&mut without, &path);
        // Only a file the daemon accepts without the key shows a default (an absent `poses`
        // parses, but a placement then needs `generate`).
        let text = toml::to_string(&without).expect("TOML writes");
        if config::parse(&text, FILE).is_err() {
            continue; // a required key
        }
        let raw: RawConfig = toml::from_str(&text).expect("it parsed");
        defaulted += 1;
        assert!(
            normalised(raw) == expected,
            "{FILE}: the value at {path:?} is not its default (the file without it loads \
             differently)"
        );
    }
    assert!(defaulted > 50, "only {defaulted} keys have defaults?");
}

#[test]
fn config_defaults_prints_the_reference() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .args(["config", "--defaults"])
        .output()
        .expect("scpcal runs");
    assert!(out.status.success(), "{out:?}");
    assert_eq!(String::from_utf8(out.stdout).unwrap(), REFERENCE);
}
