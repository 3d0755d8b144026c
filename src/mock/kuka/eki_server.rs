//! The EthernetKRL side of the mock: `ScpCal.xml`'s channel with `scpcal_eki.src` behind it.

use super::accept::{self, MockKukaServer};
use super::program::KrlCommand;
use super::MockKuka;
use crate::devices::robot::kuka::eki::{self, EkiCommand};
use crate::devices::robot::kuka::xml::{Element, XmlStreamCodec};
use futures::StreamExt;
use std::io;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::time::{interval, Instant, MissedTickBehavior};
use tokio_util::codec::FramedRead;

impl MockKuka {
    /// Opens the channel on 127.0.0.1, a free port.
    pub async fn serve_eki(&self) -> io::Result<MockKukaServer> {
        self.serve_eki_on("127.0.0.1:0").await
    }

    /// Opens the channel on `address` (`host:port`, port 0 for a free one).
    pub async fn serve_eki_on(&self, address: &str) -> io::Result<MockKukaServer> {
        let listener = TcpListener::bind(address).await?;
        let addr = listener.local_addr()?;
        // The channel is one connection: a second client is not served.
        Ok(accept::serve(
            self.clone(),
            listener,
            addr,
            accept::Path {
                max_clients: 1,
                tick: None,
                serve: |kuka: MockKuka, stream: TcpStream| async move {
                    serve_link(&kuka, stream).await
                },
            },
        ))
    }
}

/// Why a link ends.
enum End {
    Closed,
    Fault(String),
    Dropped,
}

/// Serves one connection until it closes; then the lost-connection interrupt.
async fn serve_link(kuka: &MockKuka, stream: TcpStream) {
    let end = run_link(kuka, stream).await;
    let now = Instant::now();
    let mut side = kuka.lock();
    if let End::Fault(message) = end {
        MockKuka::note_fault(&mut side, message);
    }
    // `scp_on_lost()`: BRAKE, EKI_Clear, reopen.
    let side = &mut *side;
    kuka.robot.with_state(|s| side.program.lost(s, now));
}

async fn run_link(kuka: &MockKuka, stream: TcpStream) -> End {
    let (read, mut write) = stream.into_split();
    let mut documents = FramedRead::new(read, XmlStreamCodec);
    let mut drop_signal = kuka.robot.drop_signal();
    drop_signal.mark_unchanged();
    let mut ticker = interval(kuka.config().eki_state_period);
    ticker.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        tokio::select! {
            _ = drop_signal.changed() => return End::Dropped,
            _ = ticker.tick() => {
                match kuka.state_bytes() {
                    Some(Ok(bytes)) if write.write_all(&bytes).await.is_err() => {
                        return End::Closed;
                    }
                    Some(Ok(_)) | None => {}
                    Some(Err(())) => return End::Dropped,
                }
            }
            item = documents.next() => match item {
                None => return End::Closed,
                Some(Err(e)) => return End::Fault(format!("EKI: {e}; connection closed")),
                Some(Ok(doc)) => {
                    if let Some(hold) = kuka.take_hold(&doc) {
                        tokio::time::sleep(hold).await;
                    }
                    if let Some(end) = kuka.receive(&doc) {
                        return end;
                    }
                }
            },
        }
    }
}

impl MockKuka {
    fn take_hold(&self, doc: &Element) -> Option<std::time::Duration> {
        if doc.name != eki::cmd::ROOT {
            return None;
        }
        self.robot.with_state(|s| s.script.hold_next_move.take())
    }

    /// Acts on one received document as EthernetKRL and the program would; `Some` ends the
    /// link.
    fn receive(&self, doc: &Element) -> Option<End> {
        let now = Instant::now();
        let mut side = self.lock();
        let side = &mut *side;
        side.counters.received += 1;
        let limit = side.config.eki_buffer_limit;
        self.robot.with_state(|s| {
            s.counters.requests += 1;
            let command = EkiCommand::from_document(doc);
            if s.script.silent {
                if let Ok(EkiCommand::Move { vel_pct, axes_deg, .. }) = &command {
                    s.record_move(*vel_pct, axes_deg, now);
                }
                return None;
            }
            let verb = match command {
                Ok(EkiCommand::Stop) => {
                    if s.script.ignore_stops {
                        return None;
                    }
                    s.counters.last_stop_at = Some(now);
                    side.program.stop(s, now);
                    "STOP"
                }
                Ok(EkiCommand::Move {
                    seq,
                    vel_pct,
                    axes_deg,
                }) => {
                    side.program.queue.push_back(KrlCommand {
                        seq,
                        vel_pct,
                        axes_deg,
                    });
                    if side.program.queue.len() > limit {
                        return Some(End::Fault(format!(
                            "EKI: more than {limit} elements in the buffer of ScpCmd; connection closed"
                        )));
                    }
                    side.program.step(s, now);
                    "MOVE"
                }
                // A <ScpCmd> missing an element: `got <> 8`, dropped.
                Err(_) if doc.name == eki::cmd::ROOT => {
                    s.record_move(0.0, &[], now);
                    side.program.dropped += 1;
                    "MOVE"
                }
                // Elements the channel does not declare are not stored.
                Err(_) => return None,
            };
            if s.script.drop_link_on == Some(verb) {
                s.script.drop_link_on = None;
                return Some(End::Dropped);
            }
            None
        })
    }

    /// The next state document's bytes (with scripted garbage or damage); `None` when
    /// silent, `Err` when the link is scripted to drop here.
    fn state_bytes(&self) -> Option<Result<Vec<u8>, ()>> {
        let now = Instant::now();
        let mut side = self.lock();
        let side = &mut *side;
        self.robot.with_state(|s| {
            side.program.step(s, now);
            if s.script.silent {
                return None;
            }
            if s.script.drop_link_on == Some("STATE") {
                s.script.drop_link_on = None;
                return Some(Err(()));
            }
            side.program.tick = side.program.tick.wrapping_add(1);
            let report = side.program.report(s, now);
            let mut bytes = s
                .script
                .garbage_before_next_reply
                .take()
                .unwrap_or_default();
            let start = bytes.len();
            bytes.extend_from_slice(eki::state_document(&report).to_xml().as_bytes());
            bytes.extend_from_slice(b"\r\n");
            if std::mem::take(&mut s.script.corrupt_next_reply) {
                // A closing tag that does not match: the document cannot be read.
                if let Some(b) = bytes.get_mut(start + 1) {
                    *b = b'X';
                }
            }
            side.counters.sent += 1;
            Some(Ok(bytes))
        })
    }
}
