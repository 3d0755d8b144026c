//! The engine's one way to write the state directory: every write runs on the blocking pool.
//!
//! A write fsyncs the file and its directory: a millisecond, or (on a busy or failing disk)
//! seconds. The engine's runtime is single-threaded; a write inline would stall its heartbeat
//! (and so the watchdog) and the answer to `abort` for that long. Awaited, so the caller still
//! knows the file is on disk before it goes on; or started and awaited later ([`Persist::start`],
//! a sample's journal line, flushed while the robot moves to the next pose: `pending`). Reads
//! stay inline: they do not sync and are quick.

use super::pending::Flushed;
use crate::daemon::store::{Store, StoreError};
use futures::FutureExt;

/// A write that failed.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("the writing thread failed: {0}")]
    Crashed(String),
}

/// The state directory, written through the blocking pool.
#[derive(Debug, Clone)]
pub struct Persist {
    store: Store,
}

impl Persist {
    pub fn new(store: Store) -> Self {
        Persist { store }
    }

    /// The store, for reads.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// Runs one write (`job` gets the store) on the blocking pool and waits for it. If the
    /// caller is dropped meanwhile (abort), the write still completes in the background: a
    /// file then holds one step more than was announced, never less.
    pub async fn write<T: Send + 'static>(
        &self,
        job: impl FnOnce(&Store) -> Result<T, StoreError> + Send + 'static,
    ) -> Result<T, PersistError> {
        let store = self.store.clone();
        tokio::task::spawn_blocking(move || job(&store))
            .await
            .map_err(|e| PersistError::Crashed(e.to_string()))?
            .map_err(PersistError::Store)
    }

    /// Starts one write on the blocking pool without waiting for it: the returned future, which
    /// can be cloned and awaited by several parties, tells when it ended. Dropping every clone
    /// does not cancel the write: it completes in the background.
    pub fn start(
        &self,
        job: impl FnOnce(&Store) -> Result<(), StoreError> + Send + 'static,
    ) -> Flushed {
        let store = self.store.clone();
        let handle = tokio::task::spawn_blocking(move || job(&store));
        async move {
            match handle.await {
                Ok(Ok(())) => Ok(()),
                Ok(Err(e)) => Err(PersistError::Store(e).to_string()),
                Err(e) => Err(PersistError::Crashed(e.to_string()).to_string()),
            }
        }
        .boxed()
        .shared()
    }
}
