//! The profile-to-five-points extraction on simulated profiles.

use crate::harness::sensor::*;
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use scpcal::core::jig::{Crossing, Jig, StringId};
use scpcal::core::pose::Pose6;
use scpcal::core::profile::{
    extract_five_points, render_profile, render_strings, ExtractionError, ExtractionSettings,
    LineEnd, ProfileStyle,
};

/// A random pose near the test pose in which the sheet meets all five strings well inside
/// their ends and inside the field of view.
fn random_crossings(rng: &mut StdRng) -> [Crossing; 5] {
    loop {
        let pose = Pose6 {
            x: rng.random_range(-60.0..-20.0),
            y: rng.random_range(-10.0..10.0),
            z: rng.random_range(170.0..260.0),
            rx: rng.random_range(-10.0..10.0),
            ry: rng.random_range(-15.0..15.0),
            rz: rng.random_range(-15.0..15.0),
        };
        let Ok(c) = jig().crossings(&pose.to_isometry()) else {
            continue;
        };
        let inside = c
            .iter()
            .all(|c| (0.05..0.95).contains(&c.fraction) && c.yz_sensor.x.abs() < 70.0);
        if inside {
            return c;
        }
    }
}

/// Extraction error over many simulated profiles with noise, dropouts, spurious points
/// and the wall behind (the default style): per-coordinate RMS and the largest distance.
#[test]
fn simulated_profiles_give_the_true_crossings() {
    let mut rng = StdRng::seed_from_u64(2024);
    let style = ProfileStyle::default();
    let settings = ExtractionSettings::default();
    let (mut sum_y2, mut sum_z2, mut sum_z, mut worst, mut n) = (0.0, 0.0, 0.0, 0.0f64, 0);
    let profiles = 200;
    for _ in 0..profiles {
        let truth = random_crossings(&mut rng);
        let profile = render_profile(&truth, &style, &mut rng).unwrap();
        let e = extract_five_points(&profile, &jig(), &settings).unwrap();
        assert!(e.quality.background_clusters >= 1);
        for id in StringId::ALL {
            let d = e.points[id.index()] - truth[id.index()].yz_sensor;
            sum_y2 += d.x * d.x;
            sum_z2 += d.y * d.y;
            sum_z += d.y;
            worst = worst.max(d.norm());
            n += 1;
        }
    }
    let rms_y = (sum_y2 / n as f64).sqrt();
    let rms_z = (sum_z2 / n as f64).sqrt();
    // Mean depth error: what is left of the round string's near-surface bias (0.23 mm
    // before the correction).
    let mean_z = sum_z / n as f64;
    eprintln!(
        "extraction over {profiles} profiles: rms y {rms_y:.4} mm, rms z {rms_z:.4} mm, \
         mean z {mean_z:+.4} mm, worst {worst:.4} mm"
    );
    assert!(rms_y < 0.03 && rms_z < 0.03, "{rms_y} {rms_z}");
    assert!(mean_z.abs() < 0.01, "{mean_z}");
    assert!(worst < 0.1, "{worst}");
}

#[test]
fn the_mirror_labelling_is_available() {
    let mut rng = StdRng::seed_from_u64(4);
    let truth = true_crossings();
    let profile = render_profile(&truth, &ProfileStyle::default(), &mut rng).unwrap();
    let settings = ExtractionSettings {
        orientation: scpcal::core::profile::LineOrientation::BAtPositiveY,
        ..ExtractionSettings::default()
    };
    let e = extract_five_points(&profile, &jig(), &settings).unwrap();
    let b = StringId::B.index();
    let c = StringId::C.index();
    assert!((e.points[b] - truth[c].yz_sensor).norm() < 0.1);
    let direct = e.labelled(settings.orientation.mirrored());
    assert!((direct[b] - truth[b].yz_sensor).norm() < 0.1);
}

fn clean_style() -> ProfileStyle {
    ProfileStyle {
        spurious_points: 0,
        dropout_probability: 0.0,
        ..ProfileStyle::default()
    }
}

fn extract(
    centres: &[Vector2<f64>],
    style: &ProfileStyle,
    jig: &Jig,
) -> Result<(), ExtractionError> {
    let mut rng = StdRng::seed_from_u64(9);
    let profile = render_strings(centres, style, &mut rng).unwrap();
    extract_five_points(&profile, jig, &ExtractionSettings::default()).map(|_| ())
}

fn centres() -> Vec<Vector2<f64>> {
    true_crossings().iter().map(|c| c.yz_sensor).collect()
}

#[test]
fn each_failure_reason_is_named() {
    let style = clean_style();
    let jig = jig();

    let empty = ProfileStyle {
        background: None,
        ..clean_style()
    };
    assert!(matches!(
        extract(&[], &empty, &jig),
        Err(ExtractionError::NoValidPoints { .. })
    ));

    let mut four = centres();
    four.remove(StringId::A.index());
    assert_eq!(
        extract(&four, &style, &jig),
        Err(ExtractionError::TooFewStrings { found: 4 })
    );

    let mut six = centres();
    six.push(Vector2::new(50.0, 240.0));
    assert_eq!(
        extract(&six, &style, &jig),
        Err(ExtractionError::TooManyStrings { found: 6 })
    );

    // Two strings 0.6 mm apart read as one cluster about 1 mm wide; with a narrow width
    // limit that is too wide.
    let mut merged = centres();
    merged[StringId::Bp.index()] = merged[StringId::B.index()] + Vector2::new(0.6, -0.2);
    let mut rng = StdRng::seed_from_u64(9);
    let profile = render_strings(&merged, &style, &mut rng).unwrap();
    let narrow = ExtractionSettings {
        max_string_width_mm: 0.8,
        ..ExtractionSettings::default()
    };
    let got = extract_five_points(&profile, &jig, &narrow);
    assert!(
        matches!(
            got,
            Err(ExtractionError::ClusterTooWide { width_mm, .. }) if width_mm > 0.8 && width_mm < 1.2
        ),
        "{got:?}"
    );

    // A jig 90 mm wide cannot have the end strings 60-odd mm from A.
    let wide_jig = Jig::ideal(90.0, 80.0).unwrap();
    assert!(matches!(
        extract(&centres(), &style, &wide_jig),
        Err(ExtractionError::SpacingImplausible { end: LineEnd::LowY, min_mm, .. }) if min_mm == 88.5
    ));

    let mut bent = centres();
    bent[StringId::Cp.index()].y += 2.0;
    // C' pushed 2 mm deeper leaves the line A-C by 2 mm times the line's slope cosine.
    let along_ac = (bent[StringId::C.index()] - bent[StringId::A.index()]).normalize();
    let expected = 2.0 * along_ac.x.abs();
    let got = extract(&bent, &style, &jig);
    assert!(
        matches!(
            got,
            Err(ExtractionError::NotCollinear { end: LineEnd::HighY, offset_mm, .. })
                if (offset_mm - expected).abs() < 0.05
        ),
        "{got:?}, expected an offset of {expected}"
    );

    // Seen from behind: depth mirrored, A the farthest.
    let behind: Vec<Vector2<f64>> = centres()
        .iter()
        .map(|c| Vector2::new(c.x, 450.0 - c.y))
        .collect();
    let no_wall = ProfileStyle {
        background: None,
        ..clean_style()
    };
    assert!(matches!(
        extract(&behind, &no_wall, &jig),
        Err(ExtractionError::DepthOrderImplausible { .. })
    ));
}

#[test]
fn a_plate_in_front_of_the_strings_is_too_wide() {
    let mut rng = StdRng::seed_from_u64(10);
    let mut profile = render_profile(&true_crossings(), &clean_style(), &mut rng).unwrap();
    // A 5 mm plate edge at string depth near y = 60 mm, where there is only the wall.
    for p in profile.points_sensor.iter_mut().flatten() {
        if (58.0..63.0).contains(&p.x) {
            p.y = 220.0;
        }
    }
    assert!(matches!(
        extract_five_points(&profile, &jig(), &ExtractionSettings::default()),
        Err(ExtractionError::ClusterTooWide { y_mm, .. }) if (y_mm - 60.5).abs() < 0.1
    ));
}
