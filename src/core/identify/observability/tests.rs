//! Tests of `core/identify/observability.rs`.

use super::*;

fn info(name: &str, nuisance: bool) -> ColumnInfo {
    ColumnInfo {
        name: name.to_string(),
        is_angle: false,
        nuisance,
    }
}

#[test]
fn exact_combination_is_held_and_named() {
    // Column 2 = column 0 + 2 * column 1; column 3 independent.
    let j = DMatrix::from_row_slice(
        5,
        4,
        &[
            1.0, 0.0, 1.0, 0.3, //
            0.0, 1.0, 2.0, -0.2, //
            1.0, 1.0, 3.0, 0.9, //
            2.0, -1.0, 0.0, 0.1, //
            0.5, 0.5, 1.5, -1.0,
        ],
    );
    let cols = [
        info("jig", true),
        info("p", false),
        info("q", false),
        info("s", false),
    ];
    let sel = select_identifiable(&j, &cols, &IdentifiabilityOptions::default()).unwrap();
    assert_eq!(sel.estimated, vec![0, 1, 3]);
    assert_eq!(sel.held.len(), 1);
    assert_eq!(sel.held[0].0, 2);
    match &sel.held[0].1 {
        HeldReason::Dependent { on, with_jig } => {
            assert_eq!(on, &vec!["p".to_string()]);
            assert!(with_jig);
        }
        other => panic!("{other:?}"),
    }
    let c = conditioning(&j);
    assert_eq!(c.singular_values.len(), 4);
    assert!(c.singular_values[3] < 1e-12);
    assert!(c.condition_number > 1e12);
}

#[test]
fn weak_parameter_is_held_by_its_std() {
    // Two nearly parallel columns, small noise: q's std is huge, and only q is held.
    let mut j = DMatrix::zeros(6, 2);
    for r in 0..6 {
        j[(r, 0)] = 1.0 + r as f64;
        j[(r, 1)] = (1.0 + r as f64) * (1.0 + 1e-3 * ((r % 2) as f64));
    }
    let cols = [info("p", false), info("q", false)];
    let sel = select_identifiable(&j, &cols, &IdentifiabilityOptions::default()).unwrap();
    assert_eq!(sel.estimated, vec![0]);
    assert!(matches!(sel.held[0].1, HeldReason::Weak { .. }), "{sel:?}");
    // With both kept, the covariance reproduces the textbook inverse.
    let cov = covariance(&j, 1.0).unwrap();
    let direct = (j.transpose() * &j).try_inverse().unwrap();
    assert!((cov - &direct).norm() < 1e-6 * direct.norm());
}

#[test]
fn undetermined_nuisance_is_an_error() {
    let j = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 1.0, 0.0, 1.0, 0.0]);
    let cols = [info("p", false), info("jig", true)];
    assert!(matches!(
        select_identifiable(&j, &cols, &IdentifiabilityOptions::default()),
        Err(ObservabilityError::NuisanceNotDetermined(_))
    ));
}

#[test]
fn correlations_above_the_limit_are_listed() {
    let cov = DMatrix::from_row_slice(3, 3, &[1.0, 0.95, 0.1, 0.95, 1.0, 0.0, 0.1, 0.0, 4.0]);
    let names: Vec<String> = ["a", "b", "c"].iter().map(|s| s.to_string()).collect();
    let c = correlations(&cov, &names, &[true, true, true], 0.9);
    assert_eq!(c.len(), 1);
    assert_eq!((c[0].a.as_str(), c[0].b.as_str()), ("a", "b"));
    assert!(correlations(&cov, &names, &[true, false, true], 0.9).is_empty());
}
