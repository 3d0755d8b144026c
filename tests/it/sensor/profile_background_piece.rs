//! The extractor and a piece of background cut off behind a string: a string whose visible
//! columns leave a gap just over `split_gap_mm` splits the wall behind it, and the piece
//! between the string and the end of the field of view is narrower than a string. Counted
//! as a string it was the "deepest string", which made the whole wall "an obstacle in front
//! of the strings" and refused the profile: `scpcal demo --bump-sensor 0,0.3,0,0,0,0.05`
//! aborted its verify on it (and 8 of 24 untouched seeds did).

use nalgebra::Vector2;
use rand::{rngs::StdRng, SeedableRng};
use scpcal::core::profile::{
    extract_five_points, render_strings, ExtractionSettings, ProfileStyle,
};
use scpcal::core::testkit::{standard_jig, standard_view};

#[test]
fn a_narrow_piece_of_wall_at_the_edge_of_the_view_is_background() {
    let jig = standard_jig();
    let crossings = jig
        .crossings(&standard_view().to_isometry())
        .expect("the standard view sees the jig");
    let mut centres: Vec<Vector2<f64>> = crossings.iter().map(|c| c.yz_sensor).collect();
    // Shifted along y (a sensor translation: the shape stays the jig's) so that the last
    // string sits half-way between two columns 1.4 mm from the view's edge: six visible
    // columns, a 0.525 mm gap in the wall behind it, and 16 columns of wall beyond.
    let last = centres
        .iter()
        .map(|c| c.x)
        .fold(f64::NEG_INFINITY, f64::max);
    for c in &mut centres {
        c.x += 73.6125 - last;
    }
    let style = ProfileStyle {
        depth_noise_mm: 0.0,
        dropout_probability: 0.0,
        spurious_points: 0,
        ..ProfileStyle::default()
    };
    assert!(style.background.is_some(), "a wall behind the jig");
    let profile = render_strings(&centres, &style, &mut StdRng::seed_from_u64(1)).unwrap();
    let e = extract_five_points(&profile, &jig, &ExtractionSettings::default())
        .unwrap_or_else(|err| panic!("refused: {err}"));
    let mut found = e.along_y.to_vec();
    found.sort_by(|p, q| p.x.total_cmp(&q.x));
    centres.sort_by(|p, q| p.x.total_cmp(&q.x));
    for (f, t) in found.iter().zip(&centres) {
        assert!((f - t).norm() < 0.1, "found {f:?}, the string is at {t:?}");
    }
    // The piece is counted as background, and the wall is not an obstacle.
    assert!(e.quality.background_clusters >= 2, "{:?}", e.quality);
}
