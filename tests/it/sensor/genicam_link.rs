//! The GenICam sensor link over real GigE Vision on 127.0.0.1 against aravis's own device
//! emulator (`ArvGvFakeCamera`, through `scpcal::mock::genicam::GenicamPeer`); cargo feature
//! `genicam`. The emulator binds 127.0.0.1's GigE Vision port, so every scenario runs in one
//! test function, one after the other.
#![cfg(feature = "genicam")]

use scpcal::core::five_point::{jig_pose_from_five_points, FivePointTolerances, Labelling};
use scpcal::core::jig::{Crossing, Jig, StringId};
use scpcal::core::pose::Iso3;
use scpcal::core::profile::{extract_five_points, ExtractionSettings, Profile, ProfileStyle};
use scpcal::devices::backoff::Backoff;
use scpcal::devices::sensor::genicam::payload::PixelFormat;
use scpcal::devices::sensor::genicam::profile::{AxisMapping, DeviceAxis};
use scpcal::devices::sensor::genicam::{Acquisition, GenicamConfig};
use scpcal::devices::sensor::{
    open, LineSensor, Measurement, SensorError, SensorKind, SensorLinkConfig,
};
use scpcal::mock::genicam::{GenicamPeer, GenicamPeerConfig, PeerUnit};
use scpcal::mock::sensor::CrossingSource;
use std::sync::Arc;
use std::time::{Duration, Instant};

fn jig() -> Jig {
    Jig::ideal(60.0, 80.0).unwrap()
}

fn t_sensor_jig() -> Iso3 {
    scpcal::core::testkit::standard_view().to_isometry()
}

fn true_crossings() -> [Crossing; 5] {
    jig().crossings(&t_sensor_jig()).unwrap()
}

fn source() -> CrossingSource {
    let c = true_crossings();
    Arc::new(move || Some(c))
}

fn link_config(address: &str, genicam: GenicamConfig) -> SensorLinkConfig {
    SensorLinkConfig {
        kind: SensorKind::Genicam,
        // Generous: the emulator shares two cores with the whole test suite.
        trigger_timeout_ms: 1500,
        trigger_retries: 2,
        connect_timeout_ms: 2000,
        backoff: Backoff::new(
            Duration::from_millis(100),
            Duration::from_millis(400),
            2.0,
            3,
        )
        .unwrap(),
        genicam: Some(genicam),
        ..SensorLinkConfig::new(address)
    }
}

fn peer(config: GenicamPeerConfig) -> GenicamPeer {
    // The previous emulator's socket may linger a moment after it stopped.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        match GenicamPeer::start(source(), &config) {
            Ok(p) => return p,
            Err(e) if Instant::now() > deadline => panic!("{e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    }
}

fn profile_of(m: Measurement) -> Profile {
    match m {
        Measurement::Profile(p) => p,
        other => panic!("expected a profile, got {other:?}"),
    }
}

/// The largest error of the five extracted points against the truth, mm.
fn five_point_error_mm(p: &Profile) -> f64 {
    let e = extract_five_points(p, &jig(), &ExtractionSettings::default()).unwrap();
    let truth = true_crossings();
    StringId::ALL
        .iter()
        .map(|id| (e.points[id.index()] - truth[id.index()].yz_sensor).norm())
        .fold(0.0, f64::max)
}

/// The largest distance a string end of the jig lies from where the profile's pose puts it.
fn jig_pose_error_mm(p: &Profile) -> f64 {
    let e = extract_five_points(p, &jig(), &ExtractionSettings::default()).unwrap();
    let est = jig_pose_from_five_points(
        &jig(),
        &e.points,
        Labelling::Unknown,
        &FivePointTolerances::default(),
    )
    .unwrap();
    let truth = t_sensor_jig();
    jig()
        .strings
        .iter()
        .flat_map(|s| [s.from_jig, s.to_jig])
        .map(|q| (est.t_sensor_jig * q - truth * q).norm())
        .fold(0.0, f64::max)
}

/// A mapping that exercises sign and offsets: the device's A runs against `y`, its range
/// origin sits 50 mm in front of `{P}`.
fn flipped_axes() -> AxisMapping {
    let mut axes = AxisMapping::default();
    axes.y.sign = -1;
    axes.y.offset_mm = 1.5;
    axes.z.offset_mm = -50.0;
    axes
}

async fn discovery(serial: &str) {
    let aravis = aravis::Aravis::initialize().unwrap();
    let devices = aravis.get_device_list();
    assert!(
        devices
            .iter()
            .any(|d| d.id.to_string_lossy().contains(serial)),
        "{devices:?}"
    );
}

async fn each_format_gives_the_five_points_and_the_jig_pose() {
    for format in PixelFormat::ALL {
        let axes = flipped_axes();
        let _peer = peer(GenicamPeerConfig {
            pixel_format: format,
            axes,
            ..GenicamPeerConfig::default()
        });
        let genicam = GenicamConfig {
            pixel_format: format.name().into(),
            axes,
            ..GenicamConfig::default()
        };
        let mut sensor = open(&link_config("ip:127.0.0.1", genicam)).unwrap();
        let mut last = 0;
        for _ in 0..2 {
            let p = profile_of(sensor.trigger().await.unwrap());
            assert!(p.frame_counter > last, "{format:?}");
            last = p.frame_counter;
            assert_eq!(p.points_sensor.len(), 2001, "{format:?}");
            let err = five_point_error_mm(&p);
            assert!(err < 0.15, "{format:?}: five points {err} mm off");
            let pose = jig_pose_error_mm(&p);
            assert!(pose < 1.0, "{format:?}: jig pose {pose} mm off");
        }
        let pong = sensor.ping().await.unwrap();
        assert!(pong.sensor_timestamp_us > 0);
        let s = sensor.stats();
        assert_eq!((s.triggers_sent, s.measurements), (2, 2), "{s:?}");
    }
}

async fn selection_and_refusals() {
    let config = GenicamPeerConfig::default();
    let _peer = peer(config.clone());
    // By serial and by user id (through discovery).
    for address in [
        format!("serial:{}", config.serial),
        format!("user-id:{}", config.user_id),
    ] {
        let mut s = open(&link_config(&address, GenicamConfig::default())).unwrap();
        profile_of(s.trigger().await.unwrap());
    }
    // The IP answers, but with another serial: refused, not retried.
    let mut s = open(&link_config(
        "serial:NOSUCHDEVICE",
        GenicamConfig::default(),
    ))
    .unwrap();
    let e = s.trigger().await.unwrap_err();
    assert!(
        matches!(e, SensorError::Connect { .. } | SensorError::Device { .. }),
        "{e}"
    );
    let mut s = open(&link_config(
        "user-id:someone-else",
        GenicamConfig::default(),
    ))
    .unwrap();
    assert!(s.trigger().await.is_err());
    drop(_peer);
    // Uncalibrated output is refused by name.
    let _peer = peer(GenicamPeerConfig {
        unit: PeerUnit::Pixel,
        ..GenicamPeerConfig::default()
    });
    let mut s = open(&link_config("ip:127.0.0.1", GenicamConfig::default())).unwrap();
    let e = s.trigger().await.unwrap_err().to_string();
    assert!(e.contains("Pixel"), "{e}");
    drop(_peer);
    // Inch output is converted.
    let _peer = peer(GenicamPeerConfig {
        unit: PeerUnit::Inch,
        ..GenicamPeerConfig::default()
    });
    let mut s = open(&link_config("ip:127.0.0.1", GenicamConfig::default())).unwrap();
    let p = profile_of(s.trigger().await.unwrap());
    assert!(five_point_error_mm(&p) < 0.15);
    // Each link below must be the device's only controller: a link left open keeps control
    // (and its heartbeat), and the device refuses the next one a stream ("Controller
    // privilege required"; the emulator hands control over only after its 3 s heartbeat
    // timeout, so a shadowed, still-open link made this test depend on timing).
    drop(s);
    // An output mode the device does not offer reads back as something else: refused.
    let mut bad = GenicamConfig {
        output_mode: Some("CalibratedC".into()),
        ..GenicamConfig::default()
    };
    let mut s = open(&link_config("ip:127.0.0.1", bad.clone())).unwrap();
    let e = s.trigger().await.unwrap_err().to_string();
    assert!(e.contains("Scan3dOutputMode"), "{e}");
    drop(s);
    // A mapping that puts z on the lateral axis gives no string at the right depth.
    bad.output_mode = None;
    bad.axes.y.axis = DeviceAxis::C;
    bad.axes.z.axis = DeviceAxis::A;
    let mut s = open(&link_config("ip:127.0.0.1", bad)).unwrap();
    let p = profile_of(s.trigger().await.unwrap());
    assert!(extract_five_points(&p, &jig(), &ExtractionSettings::default()).is_err());
}

async fn invalid_points_and_free_run_median() {
    let style = ProfileStyle {
        dropout_probability: 0.3,
        ..ProfileStyle::default()
    };
    let _peer = peer(GenicamPeerConfig {
        style,
        ..GenicamPeerConfig::default()
    });
    let mut s = open(&link_config("ip:127.0.0.1", GenicamConfig::default())).unwrap();
    let p = profile_of(s.trigger().await.unwrap());
    let invalid = p.points_sensor.len() - p.valid_points();
    // 30 % of 2001 columns drop out (plus returns out of range): binomial, far from 0 and all.
    assert!((400..900).contains(&invalid), "{invalid} invalid points");
    assert!(p.points_sensor.iter().flatten().all(|q| q.y > 50.0));
    drop(s);
    // Free-running, median of 3 profiles: the dropouts of one profile are filled by the others.
    let free = GenicamConfig {
        acquisition: Acquisition::FreeRun,
        median_of: 3,
        ..GenicamConfig::default()
    };
    let mut s = open(&link_config("ip:127.0.0.1", free)).unwrap();
    let p = profile_of(s.trigger().await.unwrap());
    let invalid_median = p.points_sensor.len() - p.valid_points();
    assert!(invalid_median < invalid, "{invalid_median} vs {invalid}");
    assert!(five_point_error_mm(&p) < 0.15);
    let p2 = profile_of(s.trigger().await.unwrap());
    assert!(p2.frame_counter > p.frame_counter && p2.timestamp_us > p.timestamp_us);
    let stats = s.stats();
    // Every call gives up at least its marker buffer.
    assert!(stats.stale_replies >= 2, "{stats:?}");
}

async fn packet_loss_silence_and_a_device_that_comes_back() {
    let peer1 = peer(GenicamPeerConfig::default());
    let mut config = link_config("ip:127.0.0.1", GenicamConfig::default());
    config.trigger_retries = 10;
    config.trigger_timeout_ms = 800;
    let mut s = open(&config).unwrap();
    profile_of(s.trigger().await.unwrap());
    // 10 % of GVSP packets lost; the emulator never resends, so a buffer with a hole is
    // refused and the trigger repeated.
    peer1.set_packet_loss(0.1);
    let mut good = 0;
    for _ in 0..20 {
        if let Ok(m) = s.trigger().await {
            assert!(five_point_error_mm(&profile_of(m)) < 0.15);
            good += 1;
        }
    }
    let st = s.stats();
    assert!(good >= 15, "{good} of 20 triggers gave a profile: {st:?}");
    assert!(st.rejected_buffers + st.missed_replies > 0, "{st:?}");
    // Nothing arrives at all: a trigger that never answers.
    peer1.set_packet_loss(1.0);
    let mut config_quiet = config.clone();
    config_quiet.trigger_retries = 1;
    let mut quiet = open(&config_quiet).unwrap();
    drop(s);
    let e = quiet.trigger().await.unwrap_err();
    assert!(matches!(e, SensorError::NoProfile { missed: 2, .. }), "{e}");
    peer1.set_packet_loss(0.0);
    profile_of(quiet.trigger().await.unwrap());
    // The device goes away: no profile, the link says so.
    drop(peer1);
    let e = quiet.trigger().await.unwrap_err();
    assert!(
        matches!(
            e,
            SensorError::NoProfile { .. } | SensorError::Connect { .. }
        ),
        "{e}"
    );
    // ... and comes back: the next call reconnects.
    let _peer2 = peer(GenicamPeerConfig::default());
    let p = profile_of(quiet.trigger().await.unwrap());
    assert!(five_point_error_mm(&p) < 0.15);
    let st = quiet.stats();
    assert!(st.reconnects >= 1, "{st:?}");
    // The time from trigger to profile over the emulator (reported, not asserted).
    let n = 20;
    let start = Instant::now();
    for _ in 0..n {
        profile_of(quiet.trigger().await.unwrap());
    }
    println!(
        "genicam: trigger -> profile over the emulator: {:.1} ms mean over {n}",
        start.elapsed().as_secs_f64() * 1000.0 / f64::from(n)
    );
}

#[test]
fn genicam_link_against_the_aravis_emulator() {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let first = peer(GenicamPeerConfig::default());
        discovery(first.serial()).await;
        drop(first);
        each_format_gives_the_five_points_and_the_jig_pose().await;
        selection_and_refusals().await;
        invalid_points_and_free_run_median().await;
        packet_loss_silence_and_a_device_that_comes_back().await;
    });
    drop(runtime);
    a_whole_campaign_over_gige_vision_matches_the_tcp_sensor();
}

/// `scpcal demo --sensor genicam` and `--sensor tcp` on the same simulated cell: both
/// campaigns complete and the SCP error over GigE Vision is that over the TCP protocol's.
fn a_whole_campaign_over_gige_vision_matches_the_tcp_sensor() {
    use scpcal::cli::demo::{run, DemoArgs, DemoSensor, DemoVia};
    use scpcal::mock::cell::RobotProtocol;
    let demo = |sensor| {
        let args = DemoArgs {
            state_dir: None,
            seed: 1,
            joint_speed_deg_s: 3000.0,
            json: true,
            robot_protocol: RobotProtocol::Line,
            sensor,
            via: DemoVia::Operator,
            bump_sensor: None,
        };
        let mut out = Vec::new();
        run(&args, &mut out)
            .unwrap_or_else(|e| panic!("{sensor:?}: {e}\n{}", String::from_utf8_lossy(&out)));
        // With --json the output is the JSON document alone (the progress goes to stderr).
        let json: serde_json::Value = serde_json::from_slice(&out).unwrap();
        json["error"]["position_mm"].as_f64().unwrap()
    };
    let started = Instant::now();
    let over_genicam = demo(DemoSensor::Genicam);
    let genicam_s = started.elapsed().as_secs_f64();
    let over_tcp = demo(DemoSensor::Tcp);
    println!(
        "genicam: demo campaign SCP position error {over_genicam:.4} mm over GigE Vision ({genicam_s:.1} s), {over_tcp:.4} mm over TCP"
    );
    // The same cell and the same noise model: the same accuracy class, not the same digits
    // (the two sensors draw their noise from different streams).
    assert!(over_genicam < 0.5, "{over_genicam} mm");
    assert!(
        over_genicam < 3.0 * over_tcp + 0.05,
        "{over_genicam} vs {over_tcp} mm"
    );
}
