//! Serving the protocol: one task per link, requests handled strictly in order.

use super::MockRobot;
use crate::devices::robot::codec::{encode_line, FrameError, RobotSideCodec};
use crate::devices::robot::message::{ErrorCode, Frame, ParseError, Reply, Request};
use bytes::BytesMut;
use futures::StreamExt;
use std::io;
use std::net::SocketAddr;
use tokio::io::{AsyncRead, AsyncWrite, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio::task::{JoinHandle, JoinSet};
use tokio::time::Instant;
use tokio_serial::{SerialPort, SerialStream};
use tokio_util::codec::Framed;

/// A TCP endpoint on 127.0.0.1; stops (closing every link) when dropped.
pub struct MockTcpServer {
    addr: SocketAddr,
    task: JoinHandle<()>,
}

impl MockTcpServer {
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for MockTcpServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

/// A pseudo-terminal endpoint: the client opens [`MockPtyServer::path`] like a real serial
/// port. Stops when dropped.
pub struct MockPtyServer {
    path: String,
    task: JoinHandle<()>,
}

impl MockPtyServer {
    /// The slave side's device path (`/dev/pts/N`).
    pub fn path(&self) -> &str {
        &self.path
    }
}

impl Drop for MockPtyServer {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl MockRobot {
    /// Listens on 127.0.0.1 on a free port; each connection is served until it closes, the
    /// server is dropped, or [`MockRobot::drop_links`] is called.
    pub async fn serve_tcp(&self) -> io::Result<MockTcpServer> {
        self.serve_tcp_on("127.0.0.1:0").await
    }

    /// [`MockRobot::serve_tcp`] on a given `host:port` (port 0: a free one).
    pub async fn serve_tcp_on(&self, address: &str) -> io::Result<MockTcpServer> {
        let listener = TcpListener::bind(address).await?;
        let addr = listener.local_addr()?;
        let robot = self.clone();
        let task = tokio::spawn(async move {
            // Owned here so that aborting the accept loop also ends every link.
            let mut links = JoinSet::new();
            loop {
                tokio::select! {
                    accepted = listener.accept() => {
                        let Ok((stream, _)) = accepted else { continue };
                        let _ = stream.set_nodelay(true);
                        let refused = robot.with_state(|s| {
                            s.counters.connections += 1;
                            s.script.refuse_links
                        });
                        if refused {
                            drop(stream);
                            continue;
                        }
                        links.spawn(serve_link(robot.clone(), stream));
                    }
                    Some(_) = links.join_next(), if !links.is_empty() => {}
                }
            }
        });
        Ok(MockTcpServer { addr, task })
    }

    /// Creates a pseudo-terminal pair and serves the master side. The slave stays open in
    /// the server so the terminal survives the client closing and reopening it; dropping the
    /// links closes both sides, which removes the device like an unplugged adapter.
    pub fn serve_pty(&self) -> io::Result<MockPtyServer> {
        let (master, slave) = SerialStream::pair().map_err(io::Error::from)?;
        let path = slave
            .name()
            .ok_or_else(|| io::Error::other("pty slave has no name"))?;
        let robot = self.clone();
        robot.with_state(|s| s.counters.connections += 1);
        let task = tokio::spawn(async move {
            let _slave_kept_open = slave;
            serve_link(robot, master).await;
        });
        Ok(MockPtyServer { path, task })
    }
}

impl MockRobot {
    /// Serves one already-open stream (e.g. one end of `tokio::io::duplex`) until it closes
    /// or the links are dropped.
    pub async fn serve_stream<S: AsyncRead + AsyncWrite + Unpin>(&self, stream: S) {
        self.with_state(|s| s.counters.connections += 1);
        serve_link(self.clone(), stream).await;
    }
}

/// What to send back for one received line.
enum Answer {
    Reply(Frame<Reply>),
    Nothing,
    DropLink,
}

/// Serves one link until EOF, an I/O error or a drop signal.
async fn serve_link<S: AsyncRead + AsyncWrite + Unpin>(robot: MockRobot, stream: S) {
    let mut drop_signal = robot.drop_signal();
    drop_signal.mark_unchanged();
    let mut framed = Framed::new(stream, RobotSideCodec::default());
    loop {
        let item = tokio::select! {
            _ = drop_signal.changed() => return,
            item = framed.next() => item,
        };
        let answer = match item {
            None | Some(Err(_)) => return,
            Some(Ok(Err(frame_error))) => robot.answer_bad_line(frame_error),
            Some(Ok(Ok(frame))) => {
                if let Some(hold) = robot.take_move_hold(&frame.message) {
                    // Held on the wire: nothing else on this link is read meanwhile, and the
                    // MOVE is acted on afterwards even if the host closed the link (a line in
                    // flight is delivered whether or not its sender still waits).
                    tokio::time::sleep(hold).await;
                }
                robot.answer(frame)
            }
        };
        let reply = match answer {
            Answer::Reply(reply) => reply,
            Answer::Nothing => continue,
            Answer::DropLink => return,
        };
        let (garbage, corrupt) = robot.with_state(|s| {
            let garbage = s.script.garbage_before_next_reply.take();
            (garbage, std::mem::take(&mut s.script.corrupt_next_reply))
        });
        let mut out = BytesMut::new();
        if let Some(garbage) = garbage {
            out.extend_from_slice(&garbage);
        }
        let start = out.len();
        if encode_line(&reply.to_body(), &mut out).is_err() {
            continue;
        }
        if corrupt {
            // Flip a bit in the first body byte: the CRC no longer matches.
            out[start] ^= 0x01;
        }
        let stream = framed.get_mut();
        if stream.write_all(&out).await.is_err() || stream.flush().await.is_err() {
            return;
        }
    }
}

impl MockRobot {
    /// The hold scripted for this request, if it is the MOVE that `hold_next_move` waits for.
    fn take_move_hold(&self, request: &Request) -> Option<std::time::Duration> {
        if !matches!(request, Request::MoveTo { .. }) {
            return None;
        }
        self.with_state(|s| s.script.hold_next_move.take())
    }

    fn answer(&self, frame: Frame<Request>) -> Answer {
        self.with_state(|s| {
            s.counters.requests += 1;
            if let Some(mut hook) = s.hook.0.take() {
                hook(&frame.message, s);
                // The hook may have installed another one; keep that.
                if s.hook.0.is_none() {
                    s.hook.0 = Some(hook);
                }
            }
            if s.script.silent {
                if let Request::MoveTo {
                    speed_pct,
                    joints_deg,
                } = &frame.message
                {
                    s.record_move(*speed_pct, joints_deg, Instant::now());
                }
                return Answer::Nothing;
            }
            if s.script.ignore_stops && matches!(frame.message, Request::Stop) {
                return Answer::Nothing;
            }
            let reply = s.execute(&frame.message, Instant::now());
            if s.script.drop_link_on == Some(frame.message.verb()) {
                s.script.drop_link_on = None;
                return Answer::DropLink;
            }
            Answer::Reply(Frame {
                seq: frame.seq,
                message: reply,
            })
        })
    }

    /// Damaged lines get no answer (their sequence number cannot be trusted); a line with a
    /// good CRC that does not parse gets `ERR SYNTAX`/`ERR UNKNOWN` under its own number.
    fn answer_bad_line(&self, error: FrameError) -> Answer {
        self.with_state(|s| s.counters.lines_rejected += 1);
        match error {
            FrameError::Parse {
                seq: Some(seq),
                error,
            } => {
                let code = match error {
                    ParseError::UnknownVerb(_) => ErrorCode::Unknown,
                    _ => ErrorCode::Syntax,
                };
                Answer::Reply(Frame {
                    seq,
                    message: Reply::error(code, &error.to_string()),
                })
            }
            _ => Answer::Nothing,
        }
    }
}
