//! A robot side that answers every line with arbitrary bytes: the client must return
//! (Ok or a named error), never panic, never hang past its timeouts.

use super::robot_link::{limits, settings};
use bytes::BytesMut;
use proptest::prelude::*;
use scpcal::devices::robot::transport::FnConnector;
use scpcal::devices::robot::RobotClient;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::time::Instant;

fn run(chunks: Vec<Vec<u8>>) -> Result<(), TestCaseError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .unwrap();
    runtime.block_on(async move {
        let (host, robot_end) = tokio::io::duplex(1 << 16);
        let mut host = Some(host);
        let connector = FnConnector::new("duplex", move || {
            let stream = host
                .take()
                .ok_or_else(|| std::io::Error::other("only one link"));
            async move { stream }
        });
        tokio::spawn(async move {
            let (read, mut write) = tokio::io::split(robot_end);
            let mut lines = BufReader::new(read).lines();
            let mut chunks = chunks.into_iter();
            while let Ok(Some(_)) = lines.next_line().await {
                // A valid ID first so the handshake passes and JOINTS parsing is reached.
                let mut out = BytesMut::new();
                scpcal::devices::robot::codec::encode_line("0 ID 1 6 x", &mut out).unwrap();
                if write.write_all(&out).await.is_err() {
                    return;
                }
                let Some(chunk) = chunks.next() else { return };
                if write.write_all(&chunk).await.is_err() {
                    return;
                }
            }
        });
        let mut client = RobotClient::new(connector, settings(), limits()).unwrap();
        let started = Instant::now();
        for _ in 0..3 {
            let _ = client.read_joints().await;
            let _ = client.state().await;
        }
        // Every call is bounded by its timeouts and backoff (paused time: exact).
        prop_assert!(started.elapsed() < Duration::from_secs(10));
        Ok(())
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn arbitrary_replies_never_panic(
        chunks in proptest::collection::vec(
            prop_oneof![
                proptest::collection::vec(any::<u8>(), 0..300),
                // Mostly-printable junk with terminators, closer to a noisy line.
                "[0-9A-Z =.*-]{0,80}\n".prop_map(String::into_bytes),
            ],
            0..6,
        )
    ) {
        run(chunks)?;
    }
}
