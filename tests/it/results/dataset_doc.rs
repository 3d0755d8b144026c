//! The example in `protocol/dataset.md` is a dataset the reader accepts, with every optional
//! field present, and it survives a write-read round trip.

use scpcal::core::jig::{Jig, StringId};
use scpcal::format::dataset::Dataset;

/// The contents of every fenced block of `lang` in a markdown text.
pub fn fenced_blocks(markdown: &str, lang: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in markdown.lines() {
        let fence = line.trim_start().strip_prefix("```");
        match (&mut current, fence) {
            (None, Some(tag)) if tag.trim() == lang => current = Some(String::new()),
            (Some(block), Some(_)) => {
                blocks.push(std::mem::take(block));
                current = None;
            }
            (Some(block), None) => {
                block.push_str(line);
                block.push('\n');
            }
            (None, _) => {}
        }
    }
    blocks
}

#[test]
fn protocol_example_parses() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/dataset.md"))
        .expect("protocol/dataset.md");
    let blocks = fenced_blocks(&doc, "json");
    assert_eq!(
        blocks.len(),
        1,
        "protocol/dataset.md should hold one json example"
    );
    let d = Dataset::from_json_str(&blocks[0]).unwrap_or_else(|e| panic!("example refused: {e}"));
    let data = &d.data;
    assert_eq!(data.samples.len(), 3);
    assert_eq!(data.placements, ["A", "B"]);
    assert_eq!(data.robot_nominal.joint_count(), 6);
    assert_ne!(
        data.jig,
        Jig::ideal(60.0, 80.0).unwrap(),
        "the example has measured strings"
    );
    assert!((data.jig.string(StringId::A).to_jig.x - 80.02).abs() < 1e-12);
    assert!(d.extras.noise.is_some());
    let priors = d.extras.priors.as_ref().expect("the example states priors");
    assert_eq!(priors.angle_std_deg, 0.03);
    assert_eq!(priors.jig_hole_std_mm, Some(0.05));
    assert_eq!(priors.per_param.get("theta2"), Some(&0.01));
    let first = &d.extras.samples[0];
    assert!(first.timestamp.is_some() && first.sensor_frame.is_some());
    assert!(first.flange_pose_reported.is_some());
    let temperatures = first
        .sensor_temperatures
        .expect("the example states temperatures");
    assert_eq!(temperatures.internal_c, Some(41.87));
    assert_eq!(temperatures.laser_c, Some(39.5));
    assert_eq!(d.extras.samples[1].sensor_temperatures, None);
    assert_eq!(first.raw_profile.as_ref().map(|p| p[1]), Some(None));
    let again = Dataset::from_json_str(&d.to_json_string().unwrap()).unwrap();
    assert_eq!(again.extras, d.extras);
    assert_eq!(again.data.jig, d.data.jig);
}
