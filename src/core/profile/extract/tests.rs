//! Tests of `core/profile/extract.rs`.

use super::*;
use crate::core::pose::Pose6;

fn jig() -> Jig {
    Jig::ideal(60.0, 80.0).unwrap()
}

/// The test pose of the jig tests, and the five true crossings there.
fn true_points() -> FivePoints {
    let t_sensor_jig = crate::core::testkit::standard_view().to_isometry();
    jig().crossings(&t_sensor_jig).unwrap().map(|c| c.yz_sensor)
}

/// A hand-made profile: `per_string` points 0.1 mm apart around each centre, exactly on
/// the depth of the centre minus the bias.
fn profile_of(centres: &[Vector2<f64>], per_string: usize, bias: f64) -> Profile {
    let mut points_sensor = Vec::new();
    for c in centres {
        for k in 0..per_string {
            let dy = (k as f64 - (per_string as f64 - 1.0) / 2.0) * 0.1;
            points_sensor.push(Some(Vector2::new(c.x + dy, c.y - bias)));
        }
        points_sensor.push(None);
    }
    Profile {
        points_sensor,
        ..Profile::default()
    }
}

#[test]
fn label_and_mirror_are_inverse_and_orientation_is_read_back() {
    let truth = true_points();
    let along_y = LineOrientation::BAtNegativeY.label(&[0, 1, 2, 3, 4].map(|i| {
        let id = StringId::ALONG_LINE[i];
        truth[id.index()]
    }));
    assert_eq!(along_y, truth);
    assert_eq!(
        LineOrientation::of_points(&truth),
        LineOrientation::BAtNegativeY
    );
    let mut ys: [Vector2<f64>; 5] = truth;
    ys.sort_by(|p, q| p.x.total_cmp(&q.x));
    let mirrored = LineOrientation::BAtPositiveY.label(&ys);
    assert_eq!(mirrored[StringId::B.index()], truth[StringId::C.index()]);
    assert_eq!(mirrored[StringId::Bp.index()], truth[StringId::Cp.index()]);
    assert_eq!(mirrored[StringId::A.index()], truth[StringId::A.index()]);
    assert_eq!(
        LineOrientation::of_points(&mirrored),
        LineOrientation::BAtPositiveY
    );
}

/// The claim in [`LineOrientation`]'s doc: the mirrored labelling is exactly the crossings
/// of the jig turned half a turn about the axis through the middle of A along z_J.
#[test]
fn mirrored_labelling_is_the_half_turned_jig() {
    let jig = jig();
    let t_sensor_jig = crate::core::testkit::standard_view().to_isometry();
    let half_turn = Pose6 {
        x: jig.height_mm,
        y: 0.0,
        z: 0.0,
        rx: 0.0,
        ry: 0.0,
        rz: 180.0,
    }
    .to_isometry();
    let direct = jig.crossings(&t_sensor_jig).unwrap().map(|c| c.yz_sensor);
    let turned = jig
        .crossings(&(t_sensor_jig * half_turn))
        .unwrap()
        .map(|c| c.yz_sensor);
    let mut along_y = direct;
    along_y.sort_by(|p, q| p.x.total_cmp(&q.x));
    let mirrored = LineOrientation::BAtPositiveY.label(&along_y);
    for id in StringId::ALL {
        assert!(
            (mirrored[id.index()] - turned[id.index()]).norm() < 1e-9,
            "{id}"
        );
    }
}

#[test]
fn exact_clusters_give_exact_points() {
    let truth = true_points();
    let s = ExtractionSettings::default();
    let profile = profile_of(&truth, 5, s.depth_bias_mm);
    let e = extract_five_points(&profile, &jig(), &s).unwrap();
    for id in StringId::ALL {
        assert!(
            (e.points[id.index()] - truth[id.index()]).norm() < 1e-9,
            "{id}"
        );
    }
    assert_eq!(e.quality.fewest_points_per_string, 5);
    assert!(e.quality.collinearity_offsets_mm.iter().all(|o| *o < 1e-9));
    assert_eq!(e.clusters.len(), 5);
}

#[test]
fn stray_point_inside_a_string_does_not_split_it() {
    let truth = true_points();
    let s = ExtractionSettings::default();
    let mut profile = profile_of(&truth, 6, s.depth_bias_mm);
    // Third point of the first string replaced by a reflection 30 mm nearer, and a lone
    // speck elsewhere.
    let p = profile.points_sensor[2].unwrap();
    profile.points_sensor[2] = Some(Vector2::new(p.x, p.y - 30.0));
    profile.points_sensor.push(Some(Vector2::new(50.0, 150.0)));
    let e = extract_five_points(&profile, &jig(), &s).unwrap();
    assert_eq!(e.quality.spurious_clusters, 2);
    assert_eq!(e.quality.fewest_points_per_string, 5);
    let b = StringId::B.index();
    assert!((e.points[b] - truth[b]).norm() < 0.06, "{:?}", e.points[b]);
}

#[test]
fn wide_cluster_behind_is_background_and_in_front_is_rejected() {
    let truth = true_points();
    let s = ExtractionSettings::default();
    let mut profile = profile_of(&truth, 5, s.depth_bias_mm);
    let wall: Vec<Option<Vector2<f64>>> = (0..200)
        .map(|k| Some(Vector2::new(40.0 + k as f64 * 0.1, 400.0)))
        .collect();
    profile.points_sensor.extend(wall);
    let e = extract_five_points(&profile, &jig(), &s).unwrap();
    assert_eq!(e.quality.background_clusters, 1);

    let mut blocked = profile_of(&truth, 5, s.depth_bias_mm);
    blocked
        .points_sensor
        .extend((0..40).map(|k| Some(Vector2::new(40.0 + k as f64 * 0.1, 210.0))));
    match extract_five_points(&blocked, &jig(), &s) {
        Err(ExtractionError::ClusterTooWide { width_mm, .. }) => {
            assert!((width_mm - 3.9).abs() < 1e-9)
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn invalid_and_non_finite_points_are_ignored() {
    let truth = true_points();
    let s = ExtractionSettings::default();
    let mut profile = profile_of(&truth, 5, s.depth_bias_mm);
    profile.points_sensor.extend([
        Some(Vector2::new(f64::NAN, 200.0)),
        Some(Vector2::new(1.0, f64::INFINITY)),
    ]);
    assert!(extract_five_points(&profile, &jig(), &s).is_ok());
    let empty = Profile {
        points_sensor: vec![None, Some(Vector2::new(f64::NAN, 1.0))],
        ..Profile::default()
    };
    assert!(matches!(
        extract_five_points(&empty, &jig(), &s),
        Err(ExtractionError::NoValidPoints { .. })
    ));
}

#[test]
fn bad_settings_are_named() {
    let bad = ExtractionSettings {
        depth_window_mm: [300.0, 100.0],
        ..ExtractionSettings::default()
    };
    let err = extract_five_points(&Profile::default(), &jig(), &bad).unwrap_err();
    assert!(err.to_string().contains("depth_window_mm"), "{err}");
    let bad = ExtractionSettings {
        split_gap_mm: f64::NAN,
        ..ExtractionSettings::default()
    };
    assert!(bad
        .validate()
        .unwrap_err()
        .to_string()
        .contains("split_gap_mm"));
}

#[test]
fn settings_have_serde_defaults_and_refuse_unknown_fields() {
    let s: ExtractionSettings =
        serde_json::from_str(r#"{"orientation": "b-at-positive-y"}"#).unwrap();
    assert_eq!(s.orientation, LineOrientation::BAtPositiveY);
    assert_eq!(s.split_gap_mm, ExtractionSettings::default().split_gap_mm);
    assert!(serde_json::from_str::<ExtractionSettings>(r#"{"split_gap": 1}"#).is_err());
}

#[test]
fn reported_points_are_checked_and_labelled_in_any_order() {
    let truth = true_points();
    let s = ExtractionSettings::default();
    let reported = ReportedPoints {
        points_sensor: vec![truth[3], truth[0], truth[4], truth[1], truth[2]],
        ..ReportedPoints::default()
    };
    let e = label_reported_points(&reported, &jig(), &s).unwrap();
    assert_eq!(e.points, truth);
    let four = ReportedPoints {
        points_sensor: truth[..4].to_vec(),
        ..ReportedPoints::default()
    };
    assert_eq!(
        label_reported_points(&four, &jig(), &s),
        Err(ExtractionError::TooFewStrings { found: 4 })
    );
}
