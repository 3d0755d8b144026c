//! The accept loop both mock KUKA servers run: each connection is counted (on the KUKA side
//! and on the shared arm's counters), refused while the arm's fault script refuses links or
//! when the path's client limit is reached (EthernetKRL's channel is one connection;
//! KUKAVARPROXY serves 10, `g_nMaxClients` in `basMain.bas`), otherwise served on a task of
//! its own; a path's periodic work (the KVP program's watchdog) runs between accepts.

use super::MockKuka;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio::task::{JoinHandle, JoinSet};
use tokio::time::{interval, MissedTickBehavior};

/// A listening mock server of either path; dropping it closes the listener and every link.
pub struct MockKukaServer {
    addr: SocketAddr,
    task: JoinHandle<()>,
}

impl MockKukaServer {
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for MockKukaServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// Work a path does periodically while it runs (the KVP program's watchdog).
pub(super) type PeriodicWork = fn(&MockKuka);

/// What a path does besides serving its links.
pub(super) struct Path<S> {
    /// Clients served at once; a further one is closed at once.
    pub max_clients: usize,
    /// Work done every period while the server runs.
    pub tick: Option<(Duration, PeriodicWork)>,
    /// Serves one link until it ends.
    pub serve: S,
}

/// Runs the accept loop of `path` on `listener`.
pub(super) fn serve<S, F>(
    kuka: MockKuka,
    listener: TcpListener,
    addr: SocketAddr,
    path: Path<S>,
) -> MockKukaServer
where
    S: Fn(MockKuka, TcpStream) -> F + Send + 'static,
    F: Future<Output = ()> + Send + 'static,
{
    let task = tokio::spawn(async move {
        let active = Arc::new(AtomicUsize::new(0));
        let mut links = JoinSet::new();
        let mut ticker = path.tick.map(|(period, work)| {
            let mut i = interval(period);
            i.set_missed_tick_behavior(MissedTickBehavior::Delay);
            (i, work)
        });
        loop {
            tokio::select! {
                accepted = listener.accept() => {
                    let Ok((stream, _)) = accepted else { continue };
                    let _ = stream.set_nodelay(true);
                    kuka.lock().counters.connections += 1;
                    let refused = kuka.robot.with_state(|s| {
                        s.counters.connections += 1;
                        s.script.refuse_links
                    });
                    if refused || active.load(Ordering::SeqCst) >= path.max_clients {
                        drop(stream);
                        continue;
                    }
                    active.fetch_add(1, Ordering::SeqCst);
                    let (link, active) = ((path.serve)(kuka.clone(), stream), active.clone());
                    links.spawn(async move {
                        link.await;
                        active.fetch_sub(1, Ordering::SeqCst);
                    });
                }
                _ = async {
                    match ticker.as_mut() {
                        Some((i, _)) => { i.tick().await; }
                        None => std::future::pending::<()>().await,
                    }
                } => {
                    if let Some((_, work)) = &ticker {
                        work(&kuka);
                    }
                }
                Some(_) = links.join_next(), if !links.is_empty() => {}
            }
        }
    });
    MockKukaServer { addr, task }
}
