//! The pose from five points on arbitrary input: an answer or a named error, never a panic.

use super::*;

fn any_coordinate() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        -1e300..1e300f64,
        -300.0..300.0f64,
    ]
}

fn any_labelling() -> impl Strategy<Value = (Labelling, JigTopSide)> {
    (
        prop_oneof![Just(Labelling::Known), Just(Labelling::Unknown)],
        prop_oneof![
            Just(JigTopSide::PositiveX),
            Just(JigTopSide::NegativeX),
            Just(JigTopSide::Either)
        ],
    )
}

fn check_answer(r: &Result<JigPoseEstimate, FivePointError>) {
    if let Ok(est) = r {
        assert!(est
            .t_sensor_jig
            .translation
            .vector
            .iter()
            .all(|v| v.is_finite()));
        assert!(est
            .heights_mm
            .iter()
            .chain(&est.fractions)
            .all(|v| v.is_finite()));
        assert!(est.fit_rms_mm.is_finite() && est.h1_disagreement_mm.is_finite());
    }
    if let Err(e) = r {
        assert!(!e.to_string().is_empty());
    }
}

proptest! {
    #[test]
    fn arbitrary_points_never_panic(
        coords in prop::array::uniform10(any_coordinate()),
        (labelling, side) in any_labelling(),
    ) {
        let points: FivePoints = std::array::from_fn(|i| Vector2::new(coords[2 * i], coords[2 * i + 1]));
        let tol = FivePointTolerances { unknown_labelling_top_side: side, ..Default::default() };
        check_answer(&jig_pose_from_five_points(&ideal_jig(), &points, labelling, &tol));
    }

    #[test]
    fn disturbed_real_points_never_panic(
        shifts in prop::array::uniform10(-30.0..30.0f64),
        (labelling, side) in any_labelling(),
    ) {
        // Near a real profile, so that every stage (hypotheses, refinement, ambiguity) runs.
        let exact = placement_a_points();
        let points: FivePoints = std::array::from_fn(|i| exact[i] + Vector2::new(shifts[2 * i], shifts[2 * i + 1]));
        let tol = FivePointTolerances { unknown_labelling_top_side: side, ..Default::default() };
        check_answer(&jig_pose_from_five_points(&ideal_jig(), &points, labelling, &tol));
    }
}
