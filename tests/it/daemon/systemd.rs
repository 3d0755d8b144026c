//! The daemon under systemd: READY, STATUS and the watchdog on the notify socket, SIGTERM ending
//! it cleanly, and no READY when the state directory is unusable.

use crate::harness::*;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// What systemd would receive: every datagram on the notify socket, read as it arrives (a
/// full socket queue blocks the sender, so nobody may stop reading).
struct Notifications {
    heard: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
    news: std::sync::Arc<tokio::sync::Notify>,
    path: PathBuf,
}

/// What the test itself sends to the socket to mark "everything before this was read".
const SENTINEL: &str = "TEST_SENTINEL=1";

impl Notifications {
    fn listen(path: &Path) -> Notifications {
        let sock = tokio::net::UnixDatagram::bind(path).unwrap();
        let heard = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let news = std::sync::Arc::new(tokio::sync::Notify::new());
        let (into, told) = (heard.clone(), news.clone());
        tokio::spawn(async move {
            let mut buf = vec![0u8; 4096];
            while let Ok(n) = sock.recv(&mut buf).await {
                into.lock()
                    .unwrap()
                    .push(String::from_utf8_lossy(&buf[..n]).into_owned());
                told.notify_waiters();
            }
        });
        Notifications {
            heard,
            news,
            path: path.to_path_buf(),
        }
    }

    /// Everything heard since the last call, once it satisfies `done` (waits for the
    /// datagrams, bounded by `PATIENCE`).
    async fn until(&self, what: &str, done: impl Fn(&[String]) -> bool) -> Vec<String> {
        let deadline = tokio::time::Instant::now() + PATIENCE;
        loop {
            // Registered before the check, so a datagram read in between still wakes it.
            let news = self.news.notified();
            {
                let mut heard = self.heard.lock().unwrap();
                if done(&heard) {
                    return std::mem::take(&mut *heard);
                }
            }
            if tokio::time::timeout_at(deadline, news).await.is_err() {
                panic!(
                    "waited too long for {what}: {:?}",
                    self.heard.lock().unwrap()
                );
            }
        }
    }

    /// Everything sent to the socket so far (by a process that has exited, say): the test
    /// sends a datagram of its own and waits for it, so all sent before it has been read.
    async fn all_sent(&self) -> Vec<String> {
        let me = tokio::net::UnixDatagram::unbound().unwrap();
        me.send_to(SENTINEL.as_bytes(), &self.path).await.unwrap();
        let mut heard = self
            .until("the test's own datagram", |h| {
                h.iter().any(|m| m == SENTINEL)
            })
            .await;
        heard.retain(|m| m != SENTINEL);
        heard
    }

    /// Everything heard in the next `period`: for a rate (watchdog pings per second), where the
    /// period is what is measured.
    async fn during(&self, period: Duration) -> Vec<String> {
        tokio::time::sleep(period).await;
        std::mem::take(&mut *self.heard.lock().unwrap())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn systemd_is_told_ready_status_and_watchdog_and_sigterm_ends_it_cleanly() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("scpcal.toml");
    write_config(
        &config(&cell, &dir.path().join("state"), RobotLink::Tcp),
        &cfg,
    );
    let sock_path = dir.path().join("notify.sock");
    let heard = Notifications::listen(&sock_path);
    let env = [("NOTIFY_SOCKET", sock_path.display().to_string())];
    // WatchdogSec=0.4: pings every 200 ms.
    let mut daemon = ChildDaemon::spawn(&cfg, &env, Some(400_000)).await;

    let first = heard
        .until("READY=1", |h| {
            h.iter().any(|m| m.lines().any(|l| l == "READY=1"))
        })
        .await;
    let ready = first
        .iter()
        .position(|m| m.lines().any(|l| l == "READY=1"))
        .unwrap_or_else(|| panic!("no READY=1: {first:?}"));
    assert!(
        first[..ready].iter().all(|m| !m.contains("WATCHDOG=1")),
        "no watchdog ping before READY: {first:?}"
    );
    // READY means the operator port answers (it was bound before).
    let mut control = client(daemon.addr).await;
    assert_eq!(status(&mut control).await.campaign, None);

    let idle = heard.during(Duration::from_millis(1500)).await;
    let pings = idle.iter().filter(|m| m.contains("WATCHDOG=1")).count();
    assert!((4..=10).contains(&pings), "pings at ~200 ms: {idle:?}");
    assert!(
        idle.iter()
            .chain(&first)
            .any(|m| m.contains("STATUS=robot: not checked, sensor: not checked")),
        "{first:?} {idle:?}"
    );

    let mut events = Events::subscribe(daemon.addr).await;
    start_named(&mut control, QUICK).await;
    events.samples(2).await;
    assert_eq!(drive(&mut events, &mut control, &cell).await, End::Decision);
    let busy = heard
        .until("two pings and the campaign's STATUS", |h| {
            h.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 2
                && h.iter().any(|m| {
                    m.contains("STATUS=robot: connected, sensor: connected, campaign 000001-quick")
                })
        })
        .await;
    assert!(
        busy.iter().filter(|m| m.contains("WATCHDOG=1")).count() >= 2,
        "pings while measuring: {busy:?}"
    );
    assert!(
        busy.iter().any(
            |m| m.contains("STATUS=robot: connected, sensor: connected, campaign 000001-quick")
        ),
        "{busy:?}"
    );

    daemon.terminate();
    let exit = daemon.wait(Duration::from_secs(10)).await;
    assert!(exit.success(), "{exit}");
    let last = heard.all_sent().await;
    assert!(
        last.iter().any(|m| m.lines().any(|l| l == "STOPPING=1")),
        "{last:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_ready_when_the_state_directory_is_unusable() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    // A file where the state directory should be: not writable as a directory, even for root.
    let state = dir.path().join("state");
    std::fs::write(&state, b"not a directory").unwrap();
    let cfg = dir.path().join("scpcal.toml");
    write_config(&config(&cell, &state, RobotLink::Tcp), &cfg);
    let sock_path = dir.path().join("notify.sock");
    let heard = Notifications::listen(&sock_path);
    let out = tokio::process::Command::new(scpcal_bin())
        .arg("serve")
        .arg("--config")
        .arg(&cfg)
        .env("NOTIFY_SOCKET", &sock_path)
        .output()
        .await
        .unwrap();
    // A configuration error (78, in the unit's RestartPreventExitStatus), found by the same
    // validation `check-config` runs, so systemd does not restart-loop on it.
    assert_eq!(out.status.code(), Some(78), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("state.directory: ")
            && String::from_utf8_lossy(&out.stderr).contains("exists and is not a directory"),
        "{out:?}"
    );
    let heard = heard.all_sent().await;
    assert!(heard.iter().all(|m| !m.contains("READY=1")), "{heard:?}");
}
