//! Every rejection of the pose from five points, from a constructed measurement.

use super::*;

fn estimate(points: &FivePoints) -> Result<JigPoseEstimate, FivePointError> {
    jig_pose_from_five_points(
        &ideal_jig(),
        points,
        Labelling::Known,
        &FivePointTolerances::default(),
    )
}

#[test]
fn rejects_points_that_are_not_finite_or_out_of_range() {
    let mut p = placement_a_points();
    p[StringId::Cp.index()].x = f64::NAN;
    assert!(matches!(
        estimate(&p),
        Err(FivePointError::NotFinite {
            string: StringId::Cp,
            ..
        })
    ));
    let mut p = placement_a_points();
    p[StringId::B.index()].y = f64::NEG_INFINITY;
    assert!(matches!(
        estimate(&p),
        Err(FivePointError::NotFinite {
            string: StringId::B,
            ..
        })
    ));
    let mut p = placement_a_points();
    p[StringId::A.index()].y = 3e7;
    assert!(matches!(
        estimate(&p),
        Err(FivePointError::OutOfRange {
            string: StringId::A,
            ..
        })
    ));
}

#[test]
fn rejects_coincident_and_collinear_points() {
    let mut p = placement_a_points();
    p[StringId::Bp.index()] = p[StringId::A.index()];
    assert_eq!(
        estimate(&p),
        Err(FivePointError::Degenerate {
            first: StringId::A,
            second: StringId::Bp
        })
    );
    let line = |y: f64| Vector2::new(y, 200.0);
    let p: FivePoints = [line(0.0), line(-30.0), line(-70.0), line(30.0), line(70.0)];
    assert_eq!(estimate(&p), Err(FivePointError::Collinear));
}

#[test]
fn rejects_a_face_shorter_than_the_side() {
    // Shrink the profile about A: A-B and A-C become shorter than a.
    let p = placement_a_points();
    let a = p[StringId::A.index()];
    let shrunk = p.map(|q| a + (q - a) * 0.8);
    match estimate(&shrunk) {
        Err(FivePointError::TooShort { string, l, a }) => {
            assert_eq!(string, StringId::B);
            assert!(l < a && a == SIDE);
        }
        other => panic!("{other:?}"),
    }
    // Within the tolerance the face is taken as level instead.
    let tol = FivePointTolerances {
        max_length_shortfall_mm: 100.0,
        ..Default::default()
    };
    let r = jig_pose_from_five_points(&ideal_jig(), &shrunk, Labelling::Known, &tol);
    assert!(!matches!(r, Err(FivePointError::TooShort { .. })), "{r:?}");
}

#[test]
fn clamps_a_face_short_by_rounding_only() {
    // A level view (sheet perpendicular to the strings): |AB| = a up to rounding.
    let jig = ideal_jig();
    let truth = Pose6 {
        x: -40.0,
        y: 3.0,
        z: 210.0,
        rx: 4.0,
        ry: 0.0,
        rz: 0.0,
    }
    .to_isometry();
    let mut p = points_of(&jig, &truth);
    let a = p[StringId::A.index()];
    for id in [StringId::B, StringId::C, StringId::Bp, StringId::Cp] {
        let q = &mut p[id.index()];
        *q = a + (*q - a) * (1.0 - 1e-12);
    }
    let est = estimate(&p).unwrap();
    assert_eq!(est.sign_hypothesis, (0, 0));
    assert!(pose_distance(&jig, &est.t_sensor_jig, &truth) < 1e-8);
}

#[test]
fn rejects_a_crossing_beyond_the_end_of_a_string() {
    // A tilted view crossing A high up: the sheet meets the line of B above its top end.
    let jig = ideal_jig();
    let rotation = UnitQuaternion::from_euler_angles(0.0, 0.0, 20f64.to_radians());
    let origin = Vector3::new(0.0, 0.0, 200.0) - rotation * Vector3::new(0.92 * HEIGHT, 0.0, 0.0);
    let truth = Iso3::from_parts(Translation3::from(origin), rotation);
    let c = jig.crossings(&truth).unwrap();
    assert!(c[StringId::C.index()].fraction > 1.05, "{c:?}");
    match estimate(&c.map(|c| c.yz_sensor)) {
        Err(FivePointError::OffString {
            string,
            height,
            range,
        }) => {
            // Both strings rising towards C leave the jig; C' is checked first.
            assert_eq!(string, StringId::Cp);
            assert!(height > HEIGHT + 1.0 && range == (0.0, HEIGHT), "{height}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn rejects_points_whose_faces_disagree() {
    // Put B' beyond B on the line A-B: no sign combination can place it on the diagonal.
    // (Sliding it a few millimetres would not do: another pose fits that nearly as well.)
    let mut p = placement_a_points();
    let (a, b) = (p[StringId::A.index()], p[StringId::B.index()]);
    p[StringId::Bp.index()] = a + (b - a) * 1.5;
    match estimate(&p) {
        Err(FivePointError::Inconsistent { disagreement, max }) => {
            assert!(disagreement > max);
            assert_eq!(max, FivePointTolerances::default().max_h1_disagreement_mm);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn rejects_points_that_fit_no_rigid_pose() {
    // Turn face AC (C and C') 8° about A: every distance Eq. 7 uses is kept, so the faces still
    // agree, but the angle between the faces no longer matches the prism.
    let mut p = placement_a_points();
    let a = p[StringId::A.index()];
    let turn = nalgebra::Rotation2::new(8f64.to_radians());
    for id in [StringId::C, StringId::Cp] {
        p[id.index()] = a + turn * (p[id.index()] - a);
    }
    match estimate(&p) {
        Err(FivePointError::PoorFit { rms, max }) => assert!(rms > max),
        other => panic!("{other:?}"),
    }
}

#[test]
fn rejects_an_unknown_labelling_without_a_side_hint() {
    // The jig's half-turn symmetry: the mirrored labelling fits exactly as well.
    let tol = FivePointTolerances {
        unknown_labelling_top_side: JigTopSide::Either,
        ..Default::default()
    };
    let r = jig_pose_from_five_points(
        &ideal_jig(),
        &placement_a_points(),
        Labelling::Unknown,
        &tol,
    );
    match r {
        Err(FivePointError::Ambiguous { best, second }) => assert!((second - best).abs() < 1e-9),
        other => panic!("{other:?}"),
    }
}

#[test]
fn rejects_a_view_where_two_sign_combinations_fit_exactly() {
    // Tilt about y_P raises B and C by the same Δ; crossing A at h1 = (h - Δ)/2 makes the
    // hypothesis with both signs flipped fit exactly too (t1·Δ = t2·Δ), at another pose.
    let jig = ideal_jig();
    let rotation = UnitQuaternion::from_euler_angles(0.0, 10f64.to_radians(), 0.0);
    let view = |fraction_on_a: f64| {
        let origin = Vector3::new(0.0, 0.0, 200.0)
            - rotation * Vector3::new(fraction_on_a * HEIGHT, 0.0, 0.0);
        Iso3::from_parts(Translation3::from(origin), rotation)
    };
    let heights = true_heights(&jig, &view(0.5));
    let delta = heights[StringId::B.index()] - heights[StringId::A.index()];
    let truth = view((HEIGHT - delta) / (2.0 * HEIGHT));
    let wrong = wrong_sign_disagreements(&true_heights(&jig, &truth));
    assert!(wrong[2] < 1e-9, "{wrong:?}");
    assert!(matches!(
        estimate(&points_of(&jig, &truth)),
        Err(FivePointError::Ambiguous { .. })
    ));
}

#[test]
fn rejects_a_view_where_a_different_pose_fits_within_the_noise() {
    // Near the locus of the test above: the twin's faces disagree by more than the margin, but
    // once refined it fits the exact points to within the noise allowance.
    let jig = ideal_jig();
    let truth = Pose6 {
        x: -35.0,
        y: 0.0,
        z: 200.0,
        rx: 5.0,
        ry: 6.0,
        rz: 0.0,
    }
    .to_isometry();
    let tol = FivePointTolerances::default();
    match estimate(&points_of(&jig, &truth)) {
        Err(FivePointError::AmbiguousFit {
            best_h1,
            best_rms,
            other_h1,
            other_rms,
        }) => {
            assert!(other_h1 - best_h1 >= tol.min_margin_mm);
            assert!(best_rms < 1e-9 && 5f64.sqrt() * other_rms < tol.min_fit_gap_mm);
        }
        other => panic!("{other:?}"),
    }
    // Without the allowance (noise-free data) the exact pose is found.
    let exact = jig_pose_from_five_points(
        &jig,
        &points_of(&jig, &truth),
        Labelling::Known,
        &noise_free_tolerances(),
    )
    .unwrap();
    assert!(pose_distance(&jig, &exact.t_sensor_jig, &truth) < 1e-9);
}

#[test]
fn rejects_bad_tolerances_and_jig() {
    let p = placement_a_points();
    let tol = FivePointTolerances {
        max_fit_rms_mm: f64::NAN,
        ..Default::default()
    };
    assert!(matches!(
        jig_pose_from_five_points(&ideal_jig(), &p, Labelling::Known, &tol),
        Err(FivePointError::BadTolerance {
            name: "max_fit_rms_mm",
            ..
        })
    ));
    let mut jig = ideal_jig();
    jig.side_mm = -1.0;
    assert!(matches!(
        jig_pose_from_five_points(&jig, &p, Labelling::Known, &Default::default()),
        Err(FivePointError::BadJig { .. })
    ));
}

#[test]
fn error_messages_name_the_problem() {
    let e = FivePointError::OffString {
        string: StringId::Cp,
        height: 91.5,
        range: (0.0, 80.0),
    };
    let text = e.to_string();
    assert!(
        text.contains("C'") && text.contains("91.5") && text.contains("80"),
        "{text}"
    );
}
