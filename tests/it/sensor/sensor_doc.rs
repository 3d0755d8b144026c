//! `protocol/sensor.md`'s profile contract against the code: every extraction setting is
//! named, with its default where the document states one.

use scpcal::core::profile::ExtractionSettings;

const DOC: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/sensor.md"));

fn contract() -> &'static str {
    let start = DOC
        .find("## Profile contract")
        .expect("sensor.md has a profile contract");
    let end = start + DOC[start..].find("\n## Receiving").expect("it ends");
    &DOC[start..end]
}

#[test]
fn every_extraction_setting_is_documented_with_its_default() {
    let defaults = ExtractionSettings::default();
    let json = serde_json::to_value(&defaults).unwrap();
    let text = contract();
    let settings = json.as_object().expect("the settings are a table");
    assert!(settings.len() >= 10, "{settings:?}");
    for key in settings.keys() {
        assert!(
            text.contains(&format!("`{key}`")),
            "protocol/sensor.md's profile contract does not document `{key}`"
        );
    }
    // The defaults the contract quotes.
    let stated = [
        (
            "min_points_per_string",
            format!("(default {})", defaults.min_points_per_string),
        ),
        (
            "max_string_width_mm",
            format!("(default {} mm)", defaults.max_string_width_mm),
        ),
        (
            "split_gap_mm",
            format!("`split_gap_mm` ({} mm)", defaults.split_gap_mm),
        ),
        (
            "depth_jump_mm",
            format!("`depth_jump_mm`\n  ({} mm)", defaults.depth_jump_mm),
        ),
        (
            "depth_window_mm",
            format!(
                "(default `[{}, {}]` mm",
                defaults.depth_window_mm[0], defaults.depth_window_mm[1]
            ),
        ),
        (
            "background_margin_mm",
            format!(
                "`background_margin_mm` ({} mm)",
                defaults.background_margin_mm
            ),
        ),
        (
            "depth_bias_mm",
            format!("(default {} mm)", defaults.depth_bias_mm),
        ),
        (
            "spacing_tolerance_mm",
            format!(
                "`spacing_tolerance_mm` ({} mm)",
                defaults.spacing_tolerance_mm
            ),
        ),
        (
            "collinearity_tolerance_mm",
            format!(
                "`collinearity_tolerance_mm` ({} mm)",
                defaults.collinearity_tolerance_mm
            ),
        ),
        ("orientation", "(default `\"b-at-negative-y\"`)".to_string()),
    ];
    for (key, phrase) in stated {
        assert!(
            text.contains(&phrase),
            "{key}: the contract should say `{phrase}`"
        );
    }
}
