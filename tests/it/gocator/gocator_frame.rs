//! The mapping of the Gocator's `X`/`Z` onto `{P}` (`protocol/gocator.md`, "The Gocator's
//! frame and `{P}`"), on a rendered profile of the simulated jig: the mock Gocator renders what
//! the standard view sees and quantises it in the Gocator's own coordinates; the link's decoder
//! and mapping bring it back; the five strings are found where the simulated cell put them.

use rand::rngs::StdRng;
use rand::SeedableRng;
use scpcal::core::jig::StringId;
use scpcal::core::profile::{
    extract_five_points, render_strings, ExtractionSettings, Profile, ProfileStyle,
};
use scpcal::core::testkit::{five_points_of, standard_jig, standard_view};
use scpcal::devices::sensor::gocator::data::ProfileKind;
use scpcal::devices::sensor::gocator::stream::{decode_body, DataMessage};
use scpcal::devices::sensor::gocator::GocatorFrame;
use scpcal::mock::gocator::{profile_message, Quantisation};

/// What the link makes of the mock's message for `rendered` (the sensor's truth in `{P}`).
fn through_the_wire(
    rendered: &Profile,
    sensor: GocatorFrame,
    link: GocatorFrame,
    kind: ProfileKind,
) -> Profile {
    let style = ProfileStyle::default();
    let q = Quantisation {
        kind,
        attr_size: 40,
        x_scale_nm: 5000,
        z_scale_nm: 6000,
        exposure_ns: 1,
    };
    let message = profile_message(rendered, &sensor, &q, style.y_range_mm[0], style.pitch_mm);
    let bytes = message.encode(true);
    let DataMessage::Profile(decoded) = decode_body(kind.id(), &bytes[6..]) else {
        panic!("the mock's profile does not decode")
    };
    Profile {
        frame_counter: 1,
        timestamp_us: 0,
        points_sensor: link.profile(&decoded.points_mm()),
    }
}

#[test]
fn the_jig_is_found_where_the_cell_put_it() {
    let jig = standard_jig();
    let truth = five_points_of(&jig, &standard_view());
    let style = ProfileStyle {
        depth_noise_mm: 0.0,
        dropout_probability: 0.0,
        spurious_points: 0,
        ..ProfileStyle::default()
    };
    let rendered = render_strings(&truth, &style, &mut StdRng::seed_from_u64(3)).unwrap();
    for x_sign in [1, -1] {
        for kind in [ProfileKind::Uniform, ProfileKind::PointCloud] {
            let frame = GocatorFrame {
                standoff_mm: 275.0,
                x_sign,
            };
            let profile = through_the_wire(&rendered, frame, frame, kind);
            // Every valid point survives, within the 16-bit quantisation (3 µm in z, 2.5 µm
            // in x of a point cloud).
            assert_eq!(
                profile.valid_points(),
                rendered.valid_points(),
                "{x_sign} {kind:?}"
            );
            let e = extract_five_points(&profile, &jig, &ExtractionSettings::default())
                .unwrap_or_else(|e| panic!("x_sign {x_sign}, {kind:?}: {e}"));
            let clean =
                extract_five_points(&rendered, &jig, &ExtractionSettings::default()).unwrap();
            for id in StringId::ALL {
                let (got, want) = (e.points[id.index()], clean.points[id.index()]);
                assert!(
                    (got - want).norm() < 0.01,
                    "{id:?}: {got:?} vs {want:?} ({x_sign}, {kind:?})"
                );
                // And near the string's true crossing (the near surface: within the radius).
                assert!(
                    (got - truth[id.index()]).norm() < 0.3,
                    "{id:?}: {got:?} vs {:?}",
                    truth[id.index()]
                );
            }
        }
    }
}

#[test]
fn the_depth_runs_against_the_gocator_z_and_a_wrong_mapping_shows() {
    let jig = standard_jig();
    let truth = five_points_of(&jig, &standard_view());
    let style = ProfileStyle {
        depth_noise_mm: 0.0,
        dropout_probability: 0.0,
        spurious_points: 0,
        background: None,
        ..ProfileStyle::default()
    };
    let rendered = render_strings(&truth, &style, &mut StdRng::seed_from_u64(3)).unwrap();
    let sensor = GocatorFrame {
        standoff_mm: 275.0,
        x_sign: 1,
    };
    let q = Quantisation {
        kind: ProfileKind::PointCloud,
        attr_size: 32,
        x_scale_nm: 5000,
        z_scale_nm: 6000,
        exposure_ns: 1,
    };
    let message = profile_message(&rendered, &sensor, &q, style.y_range_mm[0], style.pitch_mm);
    // On the wire: a string nearer the sensor than the stand-off has a positive Z.
    for (p, raw) in rendered.points_sensor.iter().zip(&message.raw) {
        if let Some(p) = p {
            let z_gocator = f64::from(raw[1]) * 0.006;
            assert!((z_gocator - (275.0 - p.y)).abs() < 0.004, "{p:?} {raw:?}");
            assert_eq!(z_gocator > 0.0, p.y < 275.0);
        }
    }
    // A link configured with the other sign sees the line mirrored: y negated.
    let mirrored = through_the_wire(
        &rendered,
        sensor,
        GocatorFrame {
            x_sign: -1,
            ..sensor
        },
        q.kind,
    );
    for (a, b) in rendered.points_sensor.iter().zip(&mirrored.points_sensor) {
        if let (Some(a), Some(b)) = (a, b) {
            assert!((a.x + b.x).abs() < 0.003 && (a.y - b.y).abs() < 0.004);
        }
    }
    // A link with another stand-off sees every depth shifted by the difference.
    let shifted = through_the_wire(
        &rendered,
        sensor,
        GocatorFrame {
            standoff_mm: 300.0,
            ..sensor
        },
        q.kind,
    );
    for (a, b) in rendered.points_sensor.iter().zip(&shifted.points_sensor) {
        if let (Some(a), Some(b)) = (a, b) {
            assert!((b.y - a.y - 25.0).abs() < 0.004);
        }
    }
}
