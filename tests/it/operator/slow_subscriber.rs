//! Issue 17: a subscriber that never reads, under a campaign whose events exceed the socket
//! buffers, is dropped by the daemon, and the campaign takes about as long as with no such
//! subscriber (a generous bound: the point is that nothing waits for it, not a timing figure).
//!
//! The campaign emits more than a routine one (30 poses per placement, every status change
//! written on its own: `stream_interval_ms = 0`, about 32 KB of events), and the socket
//! buffers are small: the daemon's operator listener is bound here with a 4 KiB send buffer
//! (accepted connections inherit it), and the slow subscriber's receive buffer is 4 KiB. The
//! figures go to `target/slow-subscriber.txt`.

use crate::harness::*;
use scpcal::daemon::config::{RawCampaign, RawConfig, RawPlacement, Settings};
use scpcal::daemon::service::{self, ServeError};
use scpcal::mock::cell::MockCell;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// The socket buffers asked for (the kernel doubles them for its bookkeeping).
const BUFFER_BYTES: u32 = 4096;

/// The daemon in this process, on an operator listener with a small send buffer.
struct SmallBufferDaemon {
    addr: SocketAddr,
    stop: watch::Sender<bool>,
    task: JoinHandle<Result<(), ServeError>>,
}

impl SmallBufferDaemon {
    async fn start(raw: RawConfig) -> Self {
        let text = toml::to_string(&raw).expect("config serialises");
        let settings = Arc::new(
            Settings::from_raw(raw).unwrap_or_else(|(path, m)| panic!("config: {path}: {m}")),
        );
        let socket = TcpSocket::new_v4().expect("socket");
        socket
            .set_send_buffer_size(BUFFER_BYTES)
            .expect("SO_SNDBUF");
        socket
            .bind("127.0.0.1:0".parse().expect("address"))
            .expect("bind");
        let listener = socket.listen(64).expect("listen");
        let addr = listener.local_addr().expect("addr");
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(service::run_on(settings, text, listener, stop_rx));
        SmallBufferDaemon { addr, stop, task }
    }

    async fn stop(self) {
        let _ = self.stop.send(true);
        tokio::time::timeout(PATIENCE, self.task)
            .await
            .expect("the daemon stops in time")
            .expect("the daemon task did not panic")
            .expect("the daemon ends cleanly");
    }
}

const LONG: &str = "long";
/// Each placement of the default campaign, its poses cycled to this many.
const POSES_PER_PLACEMENT: usize = 30;

fn long_config(cell: &MockCell, dir: &Path) -> RawConfig {
    let mut raw = config(cell, dir, RobotLink::Tcp);
    raw.operator.stream_interval_ms = 0;
    raw.operator.write_timeout_ms = 300;
    let long = RawCampaign {
        placements: raw.campaigns["default"]
            .placements
            .iter()
            .map(|p| RawPlacement {
                name: p.name.clone(),
                poses: p.poses.as_ref().map(|v| {
                    v.iter()
                        .cycle()
                        .take(POSES_PER_PLACEMENT)
                        .cloned()
                        .collect()
                }),
                generate: None,
            })
            .collect(),
    };
    raw.campaigns.insert(LONG.into(), long);
    raw
}

/// A raw subscription: the `subscribe` line sent, nothing read yet.
async fn subscribe_raw(addr: SocketAddr, receive_buffer: Option<u32>) -> TcpStream {
    let socket = TcpSocket::new_v4().expect("socket");
    if let Some(bytes) = receive_buffer {
        socket.set_recv_buffer_size(bytes).expect("SO_RCVBUF");
    }
    let mut stream = socket.connect(addr).await.expect("connect");
    stream
        .write_all(b"{\"cmd\":\"subscribe\"}\n")
        .await
        .expect("subscribe");
    stream
}

/// Reads until the daemon closes the connection; the bytes read, or `None` if it is still
/// open after `PATIENCE` of silence.
async fn read_until_closed(stream: &mut TcpStream) -> Option<usize> {
    let mut total = 0;
    let mut buf = vec![0u8; 64 * 1024];
    loop {
        match tokio::time::timeout(PATIENCE, stream.read(&mut buf)).await {
            Err(_) => return None,
            Ok(Ok(0)) | Ok(Err(_)) => return Some(total),
            Ok(Ok(n)) => total += n,
        }
    }
}

/// One long campaign driven to its decision; its wall time.
async fn run_campaign(cell: &MockCell, daemon: &SmallBufferDaemon) -> Duration {
    let mut events = Events::subscribe(daemon.addr).await;
    let mut control = client(daemon.addr).await;
    let started = Instant::now();
    start_named(&mut control, LONG).await;
    let end = drive(&mut events, &mut control, cell).await;
    assert_eq!(end, End::Decision);
    started.elapsed()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_subscriber_that_never_reads_is_dropped_and_the_campaign_is_not_slowed() {
    // Baseline: the same campaign with a subscriber that reads everything (its byte count is
    // the campaign's event volume).
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = SmallBufferDaemon::start(long_config(&cell, dir.path())).await;
    let mut reader = subscribe_raw(daemon.addr, None).await;
    let counting = tokio::spawn(async move { read_until_closed(&mut reader).await });
    let baseline = run_campaign(&cell, &daemon).await;
    daemon.stop().await;
    let volume = counting
        .await
        .expect("reader task")
        .expect("the stream ends when the daemon stops");

    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = SmallBufferDaemon::start(long_config(&cell, dir.path())).await;
    let mut slow = subscribe_raw(daemon.addr, Some(BUFFER_BYTES)).await;
    let with_slow = run_campaign(&cell, &daemon).await;
    // The daemon is idle now, waiting for a decision: a connection it still served would stay
    // open; one it dropped ends after what the buffers held.
    let got = read_until_closed(&mut slow).await;
    daemon.stop().await;
    let figure = format!(
        "campaign of {} poses: event stream {volume} bytes; baseline {:.2} s, with a subscriber \
         that never reads {:.2} s; the slow subscriber got {got:?} bytes before it was dropped\n",
        3 * POSES_PER_PLACEMENT,
        baseline.as_secs_f64(),
        with_slow.as_secs_f64()
    );
    eprintln!("{figure}");
    write_figure("slow-subscriber.txt", &figure);
    let got = got.expect("the daemon dropped the subscriber that never read");
    assert!(
        got < volume,
        "the dropped subscriber missed events ({got} of {volume} bytes)"
    );
    assert!(
        with_slow <= baseline * 3 + Duration::from_secs(5),
        "{figure}"
    );
}
