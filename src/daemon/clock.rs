//! The daemon's calendar time: what stored verifications and scheduled checks are dated by,
//! and what a scheduled check sleeps on. In production the wall clock at the start plus the
//! engine's monotonic time since (a step of the system clock neither reorders verifications
//! nor fires a check early); a test or an embedding drives a [`ManualClock`] instead.
//!
//! It exists because the engine runs on its own thread and runtime
//! (`service::spawn_engine_thread`): a test's `tokio::time::pause()` never reaches it, and
//! pausing the engine's own runtime would also fire every device timeout the moment the
//! runtime waits on a real socket. Only the schedule and the dates go through this clock;
//! the devices' timeouts stay on tokio's (real) time.

use std::time::Duration;
use tokio::sync::watch;
use tokio::time::Instant;

/// Unix time in milliseconds, as the daemon reckons it; cheap to clone.
#[derive(Debug, Clone)]
pub struct Clock {
    source: Source,
}

#[derive(Debug, Clone)]
enum Source {
    /// The wall clock read once, then tokio's monotonic time.
    Wall { start_unix_ms: u64, start: Instant },
    /// Moved only by its [`ManualClock`].
    Manual(watch::Receiver<u64>),
}

impl Clock {
    /// The production clock. Must be created on the runtime that will sleep on it (tokio's
    /// `Instant` is that runtime's).
    pub fn wall() -> Self {
        let start_unix_ms = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64);
        Clock {
            source: Source::Wall {
                start_unix_ms,
                start: Instant::now(),
            },
        }
    }

    /// A clock standing at `unix_ms` until its hand moves it.
    pub fn manual(unix_ms: u64) -> (Clock, ManualClock) {
        let (tx, rx) = watch::channel(unix_ms);
        (
            Clock {
                source: Source::Manual(rx),
            },
            ManualClock(tx),
        )
    }

    /// Now, Unix milliseconds.
    pub fn unix_ms(&self) -> u64 {
        match &self.source {
            Source::Wall {
                start_unix_ms,
                start,
            } => start_unix_ms + start.elapsed().as_millis() as u64,
            Source::Manual(rx) => *rx.borrow(),
        }
    }

    /// Now, Unix seconds.
    pub fn unix_s(&self) -> f64 {
        self.unix_ms() as f64 / 1000.0
    }

    /// Resolves once the clock reads `unix_ms` or later. A manual clock whose hand is dropped
    /// never gets there.
    pub async fn sleep_until(&self, unix_ms: u64) {
        match &self.source {
            Source::Wall {
                start_unix_ms,
                start,
            } => {
                let after = Duration::from_millis(unix_ms.saturating_sub(*start_unix_ms));
                tokio::time::sleep_until(*start + after).await
            }
            Source::Manual(rx) => {
                let mut rx = rx.clone();
                if rx.wait_for(|now| *now >= unix_ms).await.is_err() {
                    std::future::pending::<()>().await
                }
            }
        }
    }
}

/// The hand of a [`Clock::manual`]: moving it wakes whatever sleeps on the clock.
#[derive(Debug)]
pub struct ManualClock(watch::Sender<u64>);

impl ManualClock {
    /// Moves the clock forward by `by`.
    pub fn advance(&self, by: Duration) {
        self.0
            .send_modify(|now| *now = now.saturating_add(by.as_millis() as u64));
    }

    /// What the clock reads, Unix milliseconds.
    pub fn unix_ms(&self) -> u64 {
        *self.0.borrow()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_manual_clock_wakes_its_sleepers_only_when_moved_far_enough() {
        let (clock, hand) = Clock::manual(1_000);
        let sleeper = {
            let clock = clock.clone();
            tokio::spawn(async move { clock.sleep_until(61_000).await })
        };
        hand.advance(Duration::from_secs(30));
        tokio::task::yield_now().await;
        assert!(!sleeper.is_finished(), "woken at {}", clock.unix_ms());
        hand.advance(Duration::from_secs(30));
        sleeper.await.unwrap();
        assert_eq!(clock.unix_ms(), 61_000);
    }

    #[tokio::test(start_paused = true)]
    async fn the_wall_clock_sleeps_on_tokio_time() {
        let clock = Clock::wall();
        let start = clock.unix_ms();
        let due = start + 3_600_000;
        let sleeper = {
            let clock = clock.clone();
            tokio::spawn(async move { clock.sleep_until(due).await })
        };
        tokio::time::advance(Duration::from_secs(3599)).await;
        tokio::task::yield_now().await;
        assert!(!sleeper.is_finished());
        tokio::time::advance(Duration::from_secs(2)).await;
        sleeper.await.unwrap();
        assert!(clock.unix_ms() >= due);
    }
}
