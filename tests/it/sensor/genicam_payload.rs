//! The GenICam payload decoders in the default build (no libaravis): the fuzz target's checks
//! on arbitrary and mutated input, and a round trip through the emulator's encoder for every
//! supported pixel format, axis mapping and distance unit.

use crate::decoders::checks;
use nalgebra::Vector2;
use proptest::prelude::*;
use scpcal::devices::sensor::genicam::payload::{decode, PixelFormat};
use scpcal::devices::sensor::genicam::profile::AxisMapping;
use scpcal::mock::genicam::encode::{calibration, encode_rows};

const Y_FIRST_MM: f64 = -75.0;
const PITCH_MM: f64 = 0.075;

/// The emulator's seed corpus: one small valid buffer of each format.
fn seeds() -> Vec<Vec<u8>> {
    PixelFormat::ALL
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let mut d = vec![i as u8, 3, 1, 0];
            d.extend(std::iter::repeat_n(0x11, 3 * f.bytes_per_point()));
            d
        })
        .collect()
}

fn cases(n: u32) -> ProptestConfig {
    ProptestConfig {
        cases: n,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

fn format() -> impl Strategy<Value = PixelFormat> {
    (0..PixelFormat::ALL.len()).prop_map(|i| PixelFormat::ALL[i])
}

/// A profile on the emulator's column grid: depth 100..450 mm or no return.
fn rows(width: usize) -> impl Strategy<Value = Vec<Vec<Option<Vector2<f64>>>>> {
    let point = prop::option::weighted(0.8, 100.0f64..450.0);
    prop::collection::vec(prop::collection::vec(point, width), 1..3).prop_map(|rows| {
        rows.into_iter()
            .map(|row| {
                row.into_iter()
                    .enumerate()
                    .map(|(k, z)| z.map(|z| Vector2::new(Y_FIRST_MM + k as f64 * PITCH_MM, z)))
                    .collect()
            })
            .collect()
    })
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn genicam_payload_arbitrary_bytes(data in prop::collection::vec(any::<u8>(), 0..2048)) {
        checks::genicam_payload(&data);
    }

    #[test]
    fn genicam_payload_mutated_seeds(
        pick in 0usize..5, at in any::<prop::sample::Index>(), value in any::<u8>(),
        extra in prop::collection::vec(any::<u8>(), 0..16),
    ) {
        let mut data = seeds()[pick].clone();
        let i = at.index(data.len());
        data[i] = value;
        data.extend_from_slice(&extra);
        checks::genicam_payload(&data);
    }

    /// What the emulator encodes, the link decodes back to the same sheet points: within the
    /// 16-bit formats' quantisation (5 µm A, 10 µm C), to f32 precision for the float ones.
    #[test]
    fn encode_then_decode_gives_the_profile_back(
        format in format(), rows in rows(40), flip in any::<bool>(),
        y_offset in -5.0f64..5.0, z_offset in -50.0f64..0.0, inch in any::<bool>(),
    ) {
        let mut axes = AxisMapping::default();
        axes.y.sign = if flip { -1 } else { 1 };
        axes.y.offset_mm = y_offset;
        axes.z.offset_mm = z_offset;
        let unit_mm = if inch { 25.4 } else { 1.0 };
        let params = calibration(format, &axes, Y_FIRST_MM, PITCH_MM, unit_mm).unwrap();
        let bytes = encode_rows(format, &rows, &params, &axes);
        let width = rows[0].len() as u64;
        let decoded = decode(format, width, rows.len() as u64, &bytes, &params).unwrap();
        let tol = match format {
            PixelFormat::Coord3dC32f | PixelFormat::Coord3dAbc32f => 1e-4,
            _ => 0.006 + 1e-9,
        };
        for (r, row) in rows.iter().enumerate() {
            let got = axes.profile(decoded.row(r));
            prop_assert_eq!(got.len(), row.len());
            for (g, want) in got.iter().zip(row) {
                match (g, want) {
                    (Some(g), Some(w)) => prop_assert!((g - w).norm() < tol, "{g} vs {w}"),
                    (None, None) => {}
                    _ => prop_assert!(false, "validity differs: {g:?} vs {want:?}"),
                }
            }
        }
    }
}

#[test]
fn the_seeds_pass_the_checks_and_decode() {
    for s in seeds() {
        checks::genicam_payload(&s);
    }
    let files = std::fs::read_dir(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/fuzz/seeds/genicam_payload"
    ))
    .unwrap();
    let mut n = 0;
    for f in files {
        checks::genicam_payload(&std::fs::read(f.unwrap().path()).unwrap());
        n += 1;
    }
    assert!(n >= 5);
}

fn doc() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/genicam.md")).unwrap()
}

/// The fenced blocks of `protocol/genicam.md` that open with "```tag".
fn fenced(tag: &str) -> Vec<String> {
    let text = doc();
    let mut out = Vec::new();
    // Inside a fence: `Some(capture)`, where capture is `Some(text)` for a block of `tag`.
    let mut inside: Option<Option<String>> = None;
    for line in text.lines() {
        let line = line.trim_end();
        match inside.take() {
            None if line.starts_with("```") => {
                inside = Some((line == format!("```{tag}")).then(String::new));
            }
            None => {}
            Some(capture) if line == "```" => out.extend(capture),
            Some(Some(mut block)) => {
                block.push_str(line);
                block.push('\n');
                inside = Some(Some(block));
            }
            Some(None) => inside = Some(None),
        }
    }
    out
}

#[test]
fn the_documented_configuration_parses_and_validates() {
    use scpcal::devices::sensor::{SensorKind, SensorLinkConfig};
    let blocks = fenced("toml");
    assert_eq!(blocks.len(), 1);
    let value: toml::Value = toml::from_str(&blocks[0]).unwrap();
    let sensor: SensorLinkConfig = value["links"]["sensor"].clone().try_into().unwrap();
    assert_eq!(sensor.kind, SensorKind::Genicam);
    sensor.validate().unwrap();
    let g = sensor.genicam.unwrap();
    assert_eq!(g.format().unwrap(), PixelFormat::Coord3dC16);
    assert_eq!(g.profiles_per_buffer, 1);
    // Without the feature the link is refused with the build instructions.
    #[cfg(not(feature = "genicam"))]
    {
        let e =
            scpcal::devices::sensor::open(&value["links"]["sensor"].clone().try_into().unwrap())
                .err()
                .unwrap()
                .to_string();
        assert!(e.contains("--features genicam"), "{e}");
    }
}

#[test]
fn the_documented_payload_decodes_as_documented() {
    use scpcal::devices::sensor::genicam::payload::{Coordinate, Scan3dParams};
    let block = fenced("").into_iter().find(|b| b.contains("->")).unwrap();
    let hex = block.split("->").next().unwrap();
    let bytes: Vec<u8> = hex
        .split_whitespace()
        .map(|h| u8::from_str_radix(h, 16).unwrap())
        .collect();
    let params = Scan3dParams {
        a: Coordinate {
            scale: 0.5,
            offset: -1.0,
            invalid_raw: None,
        },
        b: Coordinate::IDENTITY,
        c: Coordinate {
            scale: 0.01,
            offset: 100.0,
            invalid_raw: Some(0.0),
        },
        unit_mm: 1.0,
    };
    let d = decode(PixelFormat::Coord3dC16, 3, 1, &bytes, &params).unwrap();
    assert_eq!(
        d.points,
        vec![Some([-1.0, 0.0, 200.0]), None, Some([0.0, 0.0, 300.0])]
    );
}
