//! The Gocator link (`kind = "gocator"`) against the mock Gocator: measurements with the
//! Gocator's frame index, timestamp and temperatures; both profile types and free run; every
//! fault the mock plays answered as `protocol/gocator.md` ("Faults the mock can play") says;
//! the refusals named.

use scpcal::core::jig::Crossing;
use scpcal::core::profile::{extract_five_points, ExtractionSettings};
use scpcal::core::testkit::{standard_jig, standard_view};
use scpcal::devices::sensor::gocator::{GocatorAcquisition, GocatorConfig};
use scpcal::devices::sensor::{
    open, LineSensor, Measurement, SensorError, SensorKind, SensorLinkConfig,
};
use scpcal::mock::gocator::{MockGocator, MockGocatorConfig, MockProfileOutput, MockTrigger};
use scpcal::mock::sensor::CrossingSource;
use std::sync::Arc;

fn crossings() -> [Crossing; 5] {
    standard_jig()
        .crossings(&standard_view().to_isometry())
        .expect("the standard view sees every string")
}

fn source() -> CrossingSource {
    let c = crossings();
    Arc::new(move || Some(c))
}

async fn mock(config: MockGocatorConfig) -> MockGocator {
    MockGocator::spawn(source(), config)
        .await
        .expect("mock Gocator")
}

fn link_config(mock: &MockGocator, acquisition: GocatorAcquisition) -> SensorLinkConfig {
    let a = mock.addrs();
    let mut c = SensorLinkConfig::new(a.control.to_string());
    c.kind = SensorKind::Gocator;
    c.trigger_timeout_ms = 500;
    c.connect_timeout_ms = 300;
    c.backoff = scpcal::devices::backoff::Backoff::new(
        std::time::Duration::from_millis(20),
        std::time::Duration::from_millis(100),
        2.0,
        5,
    )
    .expect("backoff");
    c.gocator = Some(GocatorConfig {
        data_port: a.data.port(),
        health_port: a.health.port(),
        acquisition,
        ..GocatorConfig::new(275.0)
    });
    c
}

fn link(mock: &MockGocator) -> Box<dyn LineSensor> {
    open(&link_config(mock, GocatorAcquisition::SoftwareTrigger)).expect("gocator link")
}

fn profile(m: Measurement) -> scpcal::core::profile::Profile {
    match m {
        Measurement::Profile(p) => p,
        other => panic!("{other:?}"),
    }
}

fn sees_the_jig(p: &scpcal::core::profile::Profile) {
    let e = extract_five_points(p, &standard_jig(), &ExtractionSettings::default())
        .unwrap_or_else(|e| panic!("{e}"));
    for (got, c) in e.points.iter().zip(crossings()) {
        assert!(
            (got - c.yz_sensor).norm() < 0.5,
            "{got:?} vs {:?}",
            c.yz_sensor
        );
    }
}

#[tokio::test]
async fn each_trigger_gives_a_new_profile_with_the_gocator_stamp_and_temperature() {
    let m = mock(MockGocatorConfig {
        temperature_c: 41.5,
        ..MockGocatorConfig::default()
    })
    .await;
    let mut s = link(&m);
    let mut last = None;
    for _ in 0..3 {
        let p = profile(s.trigger().await.unwrap());
        sees_the_jig(&p);
        let frame = s.last_frame().expect("a frame");
        assert_eq!(frame.frame_counter, p.frame_counter);
        assert!(
            last.is_none_or(|l| p.frame_counter > l),
            "{last:?} then {}",
            p.frame_counter
        );
        last = Some(p.frame_counter);
    }
    // The mock counts frames from 0; the connect's probe trigger took frame 0.
    assert_eq!(last, Some(3));
    assert_eq!(m.stats().triggers, 4);
    // The temperature arrives on the health channel every 200 ms: trigger until it has.
    let mut temperature = None;
    for _ in 0..50 {
        s.trigger().await.unwrap();
        temperature = s
            .last_frame()
            .and_then(|f| f.temperatures)
            .and_then(|t| t.internal_c);
        if temperature.is_some() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert_eq!(temperature, Some(41.5));
    let ping = s.ping().await.unwrap();
    assert!(ping.sensor_timestamp_us > 0);
    let stats = s.stats();
    assert_eq!(
        (stats.link_losses, stats.reconnects, stats.rejected_buffers),
        (0, 0, 0)
    );
}

#[tokio::test]
async fn point_clouds_and_free_run_are_read_too() {
    let m = mock(MockGocatorConfig {
        output: MockProfileOutput::PointCloud,
        attr_size: 32,
        ..MockGocatorConfig::default()
    })
    .await;
    let mut s = link(&m);
    sees_the_jig(&profile(s.trigger().await.unwrap()));

    let m = mock(MockGocatorConfig {
        trigger: MockTrigger::Time,
        frame_period_ms: 5,
        ..MockGocatorConfig::default()
    })
    .await;
    let mut s = open(&link_config(&m, GocatorAcquisition::FreeRun)).unwrap();
    let a = profile(s.trigger().await.unwrap());
    let b = profile(s.trigger().await.unwrap());
    sees_the_jig(&b);
    assert!(b.frame_counter > a.frame_counter && b.timestamp_us > a.timestamp_us);
    // Free run sends no trigger.
    assert_eq!(m.stats().triggers, 0);
}

#[tokio::test]
async fn faults_are_survived_and_never_give_a_stale_profile() {
    let m = mock(MockGocatorConfig::default()).await;
    let faults = m.faults();
    let mut s = link(&m);
    let first = profile(s.trigger().await.unwrap());

    // Garbage claiming a 4 GiB profile: fault, reconnect, re-trigger.
    faults.send_garbage(64);
    let p = profile(s.trigger().await.unwrap());
    sees_the_jig(&p);
    let st = s.stats();
    assert!(st.link_losses >= 1 && st.reconnects >= 1, "{st:?}");

    // The previous group again: stale (its stamp is before the trigger), never taken.
    let before = s.stats();
    faults.repeat_frames(1);
    let q = profile(s.trigger().await.unwrap());
    assert!(q.frame_counter > p.frame_counter);
    let after = s.stats();
    assert!(
        after.stale_replies + after.repeated_frames > before.stale_replies + before.repeated_frames,
        "{after:?}"
    );

    // A group held back and sent before the next one: the late one is stale.
    faults.delay_frames(1);
    let r = profile(s.trigger().await.unwrap());
    assert!(r.frame_counter > q.frame_counter);

    // A dropped trigger: missed, re-triggered.
    faults.miss_triggers(1);
    let before = s.stats().missed_replies;
    profile(s.trigger().await.unwrap());
    assert_eq!(s.stats().missed_replies, before + 1);

    // Every connection dropped: reconnect and measure.
    faults.drop_link();
    let t = profile(s.trigger().await.unwrap());
    sees_the_jig(&t);
    assert!(t.frame_counter > first.frame_counter);

    // Silence: no profile, an error.
    faults.set_silent(true);
    let e = s.trigger().await.unwrap_err();
    assert!(
        matches!(
            e,
            SensorError::NoMeasurement { .. } | SensorError::Connect { .. }
        ),
        "{e}"
    );
    faults.set_silent(false);
    profile(s.trigger().await.unwrap());
}

async fn refusal(config: MockGocatorConfig) -> String {
    let m = mock(config).await;
    let mut s = link(&m);
    match s.trigger().await {
        Err(SensorError::Device { reason, .. }) => reason,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[tokio::test]
async fn a_sensor_that_cannot_serve_a_calibration_is_refused_by_name() {
    let r = refusal(MockGocatorConfig {
        aligned: true,
        ..MockGocatorConfig::default()
    })
    .await;
    assert!(r.contains("aligned") && r.contains("allow_aligned"), "{r}");
    let r = refusal(MockGocatorConfig {
        trigger: MockTrigger::Time,
        ..MockGocatorConfig::default()
    })
    .await;
    assert!(
        r.contains("trigger source") && r.contains("free-run"),
        "{r}"
    );
    let r = refusal(MockGocatorConfig {
        scan_mode: 3,
        ..MockGocatorConfig::default()
    })
    .await;
    assert!(r.contains("surface") && r.contains("Profile"), "{r}");
    let r = refusal(MockGocatorConfig {
        protocol_version: [102, 0],
        ..MockGocatorConfig::default()
    })
    .await;
    assert!(r.contains("102.0") && r.contains("101"), "{r}");

    // An aligned sensor is accepted when the integrator says so.
    let m = mock(MockGocatorConfig {
        aligned: true,
        ..MockGocatorConfig::default()
    })
    .await;
    let mut c = link_config(&m, GocatorAcquisition::SoftwareTrigger);
    c.gocator.as_mut().unwrap().allow_aligned = true;
    profile(open(&c).unwrap().trigger().await.unwrap());
}

#[tokio::test]
async fn gopxl_is_refused_by_name() {
    // A GoPxL sensor's web/REST stack answers HTTP where the Gocator Protocol is expected.
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        while let Ok((mut s, _)) = listener.accept().await {
            let mut b = [0u8; 64];
            let _ = s.read(&mut b).await;
            let _ = s
                .write_all(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
                .await;
        }
    });
    let mut c = SensorLinkConfig::new(addr.to_string());
    c.kind = SensorKind::Gocator;
    c.gocator = Some(GocatorConfig::new(275.0));
    let e = open(&c).unwrap().trigger().await.unwrap_err().to_string();
    assert!(e.contains("GoPxL") && e.contains("3600"), "{e}");
    // And the GoPxL ports themselves are refused by the configuration check.
    let mut c = SensorLinkConfig::new("192.168.1.10:3600");
    c.kind = SensorKind::Gocator;
    c.gocator = Some(GocatorConfig::new(275.0));
    assert!(open(&c).is_err_and(|e| e.to_string().contains("GoPxL")));
}
