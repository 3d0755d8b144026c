//! `scpcal serve` as a child process, for what only a process can show: SIGKILL (power loss),
//! SIGTERM and sd_notify. Its stderr is read by a thread; the operator address comes from its
//! "scpcal ready" log line.

use super::PATIENCE;
use scpcal::daemon::config::RawConfig;
use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// Writes a configuration file for a child daemon.
pub fn write_config(raw: &RawConfig, path: &Path) {
    std::fs::write(path, toml::to_string(raw).expect("config serialises")).expect("write config");
}

/// `scpcal serve` as a child process; its stderr is read by a thread.
pub struct ChildDaemon {
    pub child: Child,
    pub addr: SocketAddr,
    pub stderr: mpsc::Receiver<String>,
}

/// The `scpcal` binary Cargo built for these tests.
pub fn scpcal_bin() -> &'static str {
    env!("CARGO_BIN_EXE_scpcal")
}

impl ChildDaemon {
    /// Starts `scpcal serve --config FILE` (through `sh -c` when `watchdog_usec` is given, so
    /// that `WATCHDOG_PID` can be the daemon's own pid, as systemd sets it) and waits until it
    /// logs its operator address.
    pub async fn spawn(config: &Path, env: &[(&str, String)], watchdog_usec: Option<u64>) -> Self {
        let mut cmd = match watchdog_usec {
            None => {
                let mut c = std::process::Command::new(scpcal_bin());
                c.arg("serve").arg("--config").arg(config);
                c
            }
            Some(usec) => {
                let mut c = std::process::Command::new("sh");
                c.arg("-c")
                    .arg(r#"WATCHDOG_PID=$$ WATCHDOG_USEC="$1" exec "$2" serve --config "$3""#)
                    .arg("sh")
                    .arg(usec.to_string())
                    .arg(scpcal_bin())
                    .arg(config);
                c
            }
        };
        cmd.env("RUST_LOG", "scpcal=info")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        for (k, v) in env {
            cmd.env(k, v);
        }
        let mut child = cmd.spawn().expect("scpcal serve starts");
        let stderr = child.stderr.take().expect("piped stderr");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines() {
                let Ok(line) = line else { return };
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        let deadline = tokio::time::Instant::now() + PATIENCE;
        let mut seen = Vec::new();
        let addr = loop {
            match rx.try_recv() {
                Ok(line) => {
                    if let Some(addr) = ready_address(&line) {
                        break addr;
                    }
                    seen.push(line);
                }
                Err(mpsc::TryRecvError::Empty) => {
                    if let Ok(Some(status)) = child.try_wait() {
                        panic!("scpcal serve exited with {status}: {seen:#?}");
                    }
                    assert!(
                        tokio::time::Instant::now() < deadline,
                        "no ready line: {seen:#?}"
                    );
                    tokio::time::sleep(Duration::from_millis(2)).await;
                }
                Err(mpsc::TryRecvError::Disconnected) => panic!("stderr closed: {seen:#?}"),
            }
        };
        ChildDaemon {
            child,
            addr,
            stderr: rx,
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGKILL, as a power loss would end it.
    pub fn kill(&mut self) {
        self.child.kill().expect("SIGKILL");
        self.child.wait().expect("reaped");
    }

    /// Sends SIGTERM.
    pub fn terminate(&self) {
        let status = std::process::Command::new("kill")
            .arg("-TERM")
            .arg(self.pid().to_string())
            .status()
            .expect("kill runs");
        assert!(status.success(), "kill -TERM failed");
    }

    /// Waits for the process to exit on its own (up to `limit`).
    pub async fn wait(&mut self, limit: Duration) -> std::process::ExitStatus {
        let deadline = tokio::time::Instant::now() + limit;
        loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                return status;
            }
            if tokio::time::Instant::now() >= deadline {
                let log: Vec<String> = self.stderr.try_iter().collect();
                panic!("the daemon did not exit within {limit:?}; its log: {log:#?}");
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
}

impl Drop for ChildDaemon {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The operator address from the service's "scpcal ready" log line.
fn ready_address(line: &str) -> Option<SocketAddr> {
    if !line.contains("scpcal ready") {
        return None;
    }
    let rest = line.split("listen=").nth(1)?;
    rest.split_whitespace().next()?.parse().ok()
}
