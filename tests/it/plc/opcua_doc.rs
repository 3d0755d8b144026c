//! `protocol/opcua.md` against the address space as data (`plc::opcua::address_space`), in
//! every build: the variables' table lists every node with its type, the methods' table
//! every method, and the example's lines parse. (`opcua.rs`, feature `opcua`, reads the
//! same table and example on the live server.) Also: a build without the feature refuses an
//! enabled `[opcua]` in `check-config`, naming the feature.

use scpcal::daemon::api::Status;
use scpcal::daemon::job::Job;
use scpcal::daemon::plc::opcua::address_space::{self as spec, NodeValue};

pub fn doc() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/opcua.md"))
        .expect("protocol/opcua.md")
}

/// The table rows whose first cell is a node id: (node id, the other cells).
fn rows(doc: &str) -> Vec<(String, Vec<String>)> {
    doc.lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            (cells.len() > 3 && cells[1].starts_with("`Scpcal.")).then(|| {
                (
                    cells[1].trim_matches('`').to_string(),
                    cells[2..].iter().map(|c| c.to_string()).collect(),
                )
            })
        })
        .collect()
}

/// The example's `id = value` lines, values as the document writes them.
pub fn example() -> Vec<(String, String)> {
    let doc = doc();
    let after = doc.split("## Example").nth(1).expect("an Example section");
    let block = after.split("```text").nth(1).expect("a text block");
    let block = block.split("```").next().unwrap();
    block
        .lines()
        .filter_map(|l| l.split_once(" = "))
        .map(|(id, v)| (id.trim().to_string(), v.trim().to_string()))
        .collect()
}

/// A value as the example writes it.
pub fn shown_spec(v: &NodeValue) -> String {
    match v {
        NodeValue::String(s) => format!("{s:?}"),
        NodeValue::Boolean(b) => b.to_string(),
        NodeValue::UInt16(n) => n.to_string(),
        NodeValue::UInt32(n) => n.to_string(),
        NodeValue::Int32(n) => n.to_string(),
        NodeValue::Int64(n) => n.to_string(),
        NodeValue::Double(x) if x.is_nan() => "NaN".into(),
        NodeValue::Double(x) => x.to_string(),
    }
}

/// A live value as the example writes it.
#[cfg(feature = "opcua")]
pub fn shown(v: &scpcal::daemon::plc::opcua::client::UaVariant) -> String {
    use scpcal::daemon::plc::opcua::client::UaVariant as V;
    match v {
        V::String(s) => format!("{:?}", s.as_ref()),
        V::Boolean(b) => b.to_string(),
        V::UInt16(n) => n.to_string(),
        V::UInt32(n) => n.to_string(),
        V::Int32(n) => n.to_string(),
        V::Int64(n) => n.to_string(),
        V::Double(x) if x.is_nan() => "NaN".into(),
        V::Double(x) => x.to_string(),
        other => format!("{other:?}"),
    }
}

#[test]
fn the_variables_table_is_the_address_space() {
    let served = spec::variables(&Job::of(&Status::default()), 0);
    let documented: Vec<(String, Vec<String>)> = rows(&doc())
        .into_iter()
        .filter(|(_, cells)| cells.get(1).map(String::as_str) == Some("read"))
        .collect();
    let ids: Vec<&str> = documented.iter().map(|(id, _)| id.as_str()).collect();
    let served_ids: Vec<&str> = served.iter().map(|(id, _)| *id).collect();
    assert_eq!(ids, served_ids, "the table lists every variable, in order");
    for ((id, cells), (_, value)) in documented.iter().zip(&served) {
        assert_eq!(cells[0], value.type_name(), "{id}");
    }
}

#[test]
fn the_methods_table_is_the_methods() {
    let doc = doc();
    let methods: Vec<(String, Vec<String>)> = rows(&doc)
        .into_iter()
        .filter(|(id, _)| spec::method(id).is_some())
        .collect();
    assert_eq!(methods.len(), spec::METHODS.len());
    for m in spec::METHODS {
        let (_, cells) = methods
            .iter()
            .find(|(id, _)| id == m.node_id)
            .unwrap_or_else(|| panic!("{} not documented", m.node_id));
        for (name, ty) in m.inputs {
            assert!(
                cells[0].contains(&format!("`{name}` {ty}")),
                "{}: {cells:?}",
                m.node_id
            );
        }
        for (name, ty) in m.outputs {
            assert!(
                cells[1].contains(&format!("`{name}` {ty}")),
                "{}: {cells:?}",
                m.node_id
            );
        }
        if m.inputs.is_empty() {
            assert_eq!(cells[0], "—", "{}", m.node_id);
        }
    }
    for (field, ty) in spec::EVENT_FIELDS {
        assert!(
            doc.contains(&format!("| `{field}` | {ty} |")),
            "event field {field}"
        );
    }
}

#[test]
fn the_example_is_an_idle_servers() {
    let served = spec::variables(&Job::of(&Status::default()), 0);
    let example = example();
    assert!(example.len() >= 8);
    for (id, want) in example {
        let (_, value) = served
            .iter()
            .find(|(i, _)| *i == id)
            .unwrap_or_else(|| panic!("{id} is not a variable"));
        assert_eq!(shown_spec(value), want, "{id}");
    }
}

#[cfg(not(feature = "opcua"))]
#[test]
fn check_config_refuses_an_enabled_opcua_section_without_the_feature() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{}\n[opcua]\nenabled = true\n", crate::harness::EXAMPLE);
    let path = dir.path().join("scpcal.toml");
    std::fs::write(&path, text).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
        .arg("check-config")
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(78),
        "a configuration error: {stderr}"
    );
    assert!(
        stderr.contains("opcua") && stderr.contains("`opcua` feature"),
        "{stderr}"
    );
}
