//! The state socket: the server streams joint positions and STATUS (about 10 Hz); a task
//! reads them into a `watch` so the client always sees the latest, and notes when the
//! stream ended and why.

use super::frame::{FrameCodec, WireFormat, MAX_JOINTS};
use super::message::{Body, Message, Status};
use futures::StreamExt;
use tokio::net::TcpStream;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use tokio::time::Instant;
use tokio_util::codec::FramedRead;

/// What the state stream has said so far on this connection.
#[derive(Debug, Clone, Default)]
pub struct StateSnapshot {
    /// Latest JOINT_POSITION or JOINT_FEEDBACK positions, radians.
    pub joints_rad: Option<[f64; MAX_JOINTS]>,
    pub status: Option<Status>,
    /// STATUS messages received (settling counts consecutive ones).
    pub status_count: u64,
    /// When the last message of any kind arrived.
    pub last_message_at: Option<Instant>,
    /// Well-framed messages that did not decode (counted and skipped).
    pub rejected: u64,
    /// Set when the stream ended (EOF, i/o error, loss of sync): the link is dead.
    pub ended: Option<String>,
}

/// A running state reader; aborts its task when dropped.
pub struct StateLink {
    pub rx: watch::Receiver<StateSnapshot>,
    task: JoinHandle<()>,
}

impl Drop for StateLink {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl StateLink {
    pub fn spawn(stream: TcpStream, format: WireFormat) -> StateLink {
        let (tx, rx) = watch::channel(StateSnapshot::default());
        let task = tokio::spawn(read_state(stream, format, tx));
        StateLink { rx, task }
    }

    pub fn snapshot(&self) -> StateSnapshot {
        self.rx.borrow().clone()
    }
}

async fn read_state(stream: TcpStream, format: WireFormat, tx: watch::Sender<StateSnapshot>) {
    let mut frames = FramedRead::new(stream, FrameCodec::new(format));
    loop {
        let reason = match frames.next().await {
            None => "the state server closed the connection".to_string(),
            Some(Err(e)) => format!("state stream: {e}"),
            Some(Ok(frame)) => {
                let decoded = Message::decode(&frame, format);
                tx.send_modify(|s| {
                    s.last_message_at = Some(Instant::now());
                    match decoded {
                        Ok(Message {
                            body: Body::JointPosition { joints_rad, .. },
                            ..
                        }) => s.joints_rad = Some(joints_rad),
                        Ok(Message {
                            body: Body::JointFeedback(f),
                            ..
                        }) if f.robot_id == 0 => s.joints_rad = Some(f.positions_rad),
                        Ok(Message {
                            body: Body::Status(status),
                            ..
                        }) => {
                            s.status = Some(status);
                            s.status_count += 1;
                        }
                        Ok(_) => {}
                        Err(e) => {
                            s.rejected += 1;
                            tracing::warn!("state message skipped: {e}");
                        }
                    }
                });
                continue;
            }
        };
        tx.send_modify(|s| s.ended = Some(reason));
        return;
    }
}
