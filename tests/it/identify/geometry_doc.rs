//! `protocol/geometry.md` against the code: the default jig's string end points, the crossings
//! of the worked example, and the configuration examples' jig size.

use nalgebra::Vector3;
use scpcal::core::jig::{Jig, StringId};
use scpcal::core::pose::Pose6;
use scpcal::core::sim::SimConfig;
use scpcal::daemon::config;

const DOC: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/geometry.md"));

/// The rows of the fenced block tagged `example=<name>`, header dropped, split on whitespace.
fn example_rows(name: &str) -> Vec<Vec<String>> {
    let fence = format!("```text example={name}\n");
    let start = DOC
        .find(&fence)
        .unwrap_or_else(|| panic!("geometry.md has no example `{name}`"))
        + fence.len();
    let end = start + DOC[start..].find("```").expect("the block ends");
    DOC[start..end]
        .lines()
        .skip(1)
        .map(|l| l.split_whitespace().map(str::to_string).collect())
        .collect()
}

fn number(s: &str) -> f64 {
    s.parse()
        .unwrap_or_else(|_| panic!("`{s}` is not a number"))
}

fn documented_jig() -> (f64, f64) {
    let sim = SimConfig::default();
    let example = config::parse(
        include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/config/scpcal.toml")),
        "config/scpcal.toml",
    )
    .expect("the example loads");
    assert_eq!((example.jig.side_mm, example.jig.height_mm), (60.0, 80.0));
    assert_eq!((sim.jig_side_mm, sim.jig_height_mm), (60.0, 80.0));
    assert!(DOC.contains("`side = 60`") && DOC.contains("`height = 80`"));
    (sim.jig_side_mm, sim.jig_height_mm)
}

#[test]
fn the_default_jig_table_is_the_ideal_jig() {
    let (side, height) = documented_jig();
    let jig = Jig::ideal(side, height).unwrap();
    let rows = example_rows("default-jig");
    assert_eq!(rows.len(), 5);
    for row in rows {
        let id = StringId::from_key(&row[0]).unwrap_or_else(|| panic!("string {}", row[0]));
        let v: Vec<f64> = row[1..7].iter().map(|s| number(s)).collect();
        let s = jig.string(id);
        let from = Vector3::new(v[0], v[1], v[2]);
        let to = Vector3::new(v[3], v[4], v[5]);
        assert!(
            (from - s.from_jig.coords).norm() < 1e-3,
            "{id} from: {from}"
        );
        assert!((to - s.to_jig.coords).norm() < 1e-3, "{id} to: {to}");
    }
}

#[test]
fn the_worked_example_crossings_are_computed_ones() {
    let (side, height) = documented_jig();
    let jig = Jig::ideal(side, height).unwrap();
    assert!(DOC.contains("`t_sensor_jig = { x = -40, y = 0, z = 200, rx = 0, ry = 0,\nrz = 0 }`"));
    let t_sensor_jig = Pose6 {
        x: -40.0,
        y: 0.0,
        z: 200.0,
        rx: 0.0,
        ry: 0.0,
        rz: 0.0,
    }
    .to_isometry();
    let crossings = jig.crossings(&t_sensor_jig).unwrap();
    let rows = example_rows("crossings-square");
    assert_eq!(rows.len(), 5);
    for row in rows {
        let id = StringId::from_key(&row[0]).unwrap();
        let c = crossings[id.index()];
        assert!((number(&row[1]) - c.yz_sensor.x).abs() < 1e-3, "{id} y");
        assert!((number(&row[2]) - c.yz_sensor.y).abs() < 1e-3, "{id} z");
        assert!((number(&row[3]) - c.fraction).abs() < 1e-3, "{id} fraction");
    }
    // The order along the line the document states, with increasing y.
    let ys: Vec<f64> = StringId::ALONG_LINE
        .iter()
        .map(|id| crossings[id.index()].yz_sensor.x)
        .collect();
    assert!(ys.windows(2).all(|w| w[0] < w[1]), "{ys:?}");
    assert!(DOC.contains("**B, B', A, C', C**"));
}
