//! The KUKAVARPROXY side of the mock: the proxy on TCP and `scpcal_kvp.src` behind its
//! globals.

use super::accept::{self, MockKukaServer};
use super::program::{KrlCommand, KVP_WATCHDOG_TICK};
use super::MockKuka;
use crate::devices::robot::kuka::krl_value::{format_real, KrlValue};
use crate::devices::robot::kuka::kvp::{KvpAnswer, KvpOp, KvpRequest, KvpServerCodec};
use crate::devices::robot::kuka::vars;
use bytes::BytesMut;
use futures::StreamExt;
use std::io;
use std::time::Duration;
use tokio::io::AsyncWriteExt;
use tokio::net::{TcpListener, TcpStream};
use tokio::time::{timeout, Instant};
use tokio_util::codec::FramedRead;

/// The proxy's client limit (`g_nMaxClients = 10` in `basMain.bas`).
pub const MAX_CLIENTS: usize = 10;

impl MockKuka {
    /// Listens on 127.0.0.1, a free port.
    pub async fn serve_kvp(&self) -> io::Result<MockKukaServer> {
        self.serve_kvp_on("127.0.0.1:0").await
    }

    /// Listens on `address` (`host:port`, port 0 for a free one).
    pub async fn serve_kvp_on(&self, address: &str) -> io::Result<MockKukaServer> {
        let listener = TcpListener::bind(address).await?;
        let addr = listener.local_addr()?;
        let kuka = self.clone();
        {
            // `scpcal_kvp.src` starts: whatever SCP_SEQ holds is stale.
            let mut side = kuka.lock();
            let seq = side.globals.seq;
            side.globals.seen = seq;
            side.program.ack = seq;
            side.program.done = seq;
        }
        Ok(accept::serve(
            kuka,
            listener,
            addr,
            accept::Path {
                max_clients: MAX_CLIENTS,
                tick: Some((KVP_WATCHDOG_TICK, MockKuka::kvp_watch)),
                serve: |kuka: MockKuka, stream: TcpStream| async move {
                    serve_link(&kuka, stream).await
                },
            },
        ))
    }
}

/// What to do after a request.
enum Answer {
    Send(KvpAnswer),
    Nothing,
    Drop,
}

async fn serve_link(kuka: &MockKuka, stream: TcpStream) {
    let (read, mut write) = stream.into_split();
    let mut requests = FramedRead::new(read, KvpServerCodec);
    let mut drop_signal = kuka.robot.drop_signal();
    drop_signal.mark_unchanged();
    let config = kuka.config();
    loop {
        let item = tokio::select! {
            _ = drop_signal.changed() => return,
            item = timeout(config.kvp_idle_timeout, requests.next()) => item,
        };
        let request = match item {
            // Idle too long: the proxy drops the client.
            Err(_) => return,
            Ok(None) => return,
            Ok(Some(Err(e))) => {
                MockKuka::note_fault(&mut kuka.lock(), format!("KUKAVARPROXY: {e}"));
                return;
            }
            Ok(Some(Ok(request))) => request,
        };
        if !config.kvp_latency.is_zero() {
            tokio::time::sleep(config.kvp_latency).await;
        }
        let answer = match request {
            Ok(request) => {
                if let Some(hold) = kuka.take_kvp_hold(&request) {
                    tokio::time::sleep(hold).await;
                }
                kuka.answer_kvp(&request)
            }
            // The proxy answers what it cannot use with a failure under the same id.
            Err((id, e)) => {
                MockKuka::note_fault(&mut kuka.lock(), format!("KUKAVARPROXY: {e}"));
                Answer::Send(KvpAnswer {
                    id,
                    mode: 0,
                    value: String::new(),
                    ok: false,
                })
            }
        };
        let answer = match answer {
            Answer::Send(answer) => answer,
            Answer::Nothing => continue,
            Answer::Drop => return,
        };
        let (garbage, corrupt) = kuka.robot.with_state(|s| {
            (
                s.script.garbage_before_next_reply.take(),
                std::mem::take(&mut s.script.corrupt_next_reply),
            )
        });
        let mut out = BytesMut::new();
        if let Some(garbage) = garbage {
            out.extend_from_slice(&garbage);
        }
        if answer.encode(&mut out).is_err() {
            continue;
        }
        if corrupt {
            // The status block's length, 1, becomes 2: the tail no longer parses.
            let at = out.len() - 2;
            out[at] = 2;
        }
        kuka.lock().counters.sent += 1;
        if write.write_all(&out).await.is_err() {
            return;
        }
    }
}

fn bool_text(v: bool) -> String {
    if v { "TRUE" } else { "FALSE" }.to_string()
}

impl MockKuka {
    fn take_kvp_hold(&self, request: &KvpRequest) -> Option<Duration> {
        match &request.op {
            KvpOp::Write { name, .. } if name.eq_ignore_ascii_case(vars::SEQUENCE) => {
                self.robot.with_state(|s| s.script.hold_next_move.take())
            }
            _ => None,
        }
    }

    /// `scp_cycle()` on the globals: a new SCP_SEQ, once the previous motion ended, is the
    /// next command.
    fn kvp_cycle(&self, now: Instant) {
        let mut side = self.lock();
        let side = &mut *side;
        self.robot.with_state(|s| {
            side.program.step(s, now);
            let g = &mut side.globals;
            if !side.program.busy && g.seq != g.seen {
                g.seen = g.seq;
                side.program.queue.push_back(KrlCommand {
                    seq: g.seq,
                    vel_pct: g.vel_pct,
                    axes_deg: g.target_deg,
                });
                side.program.step(s, now);
                if side.program.busy {
                    g.silent_since = now;
                }
            }
        });
    }

    /// `scp_watch()`, every 100 ms: the beat, and the brake when SCP_ALIVE stood still.
    fn kvp_watch(&self) {
        let now = Instant::now();
        self.kvp_cycle(now);
        let mut side = self.lock();
        let side = &mut *side;
        side.program.tick = side.program.tick.wrapping_add(1);
        let g = &mut side.globals;
        if g.alive != g.alive_seen {
            g.alive_seen = g.alive;
            g.silent_since = now;
        }
        let limit = Duration::from_millis(u64::try_from(g.watchdog_ms).unwrap_or(0));
        if side.program.busy && now.duration_since(g.silent_since) >= limit {
            self.robot.with_state(|s| side.program.lost(s, now));
            MockKuka::note_fault(side, "SCP_ALIVE stood still: target braked".into());
        }
    }

    fn read_var(&self, name: &str, now: Instant) -> String {
        let mut side = self.lock();
        let side = &mut *side;
        let upper = name.to_ascii_uppercase();
        let p = &side.program;
        let g = &side.globals;
        let axes = |a: &[f64]| {
            let mut fields: Vec<(String, KrlValue)> = (0..6)
                .map(|i| {
                    (
                        format!("A{}", i + 1),
                        KrlValue::Real(a.get(i).copied().unwrap_or(0.0)),
                    )
                })
                .collect();
            fields.extend((1..=6).map(|i| (format!("E{i}"), KrlValue::Real(0.0))));
            KrlValue::Aggregate {
                type_name: Some("E6AXIS".into()),
                fields,
            }
            .to_krl()
        };
        self.robot.with_state(|s| {
            let st = s.state(now);
            match upper.as_str() {
                vars::PING => vars::PONG.into(),
                vars::STATE => {
                    let (result, reason) = p.result.codes();
                    let int = |v: i32| KrlValue::Int(i64::from(v));
                    KrlValue::Aggregate {
                        type_name: Some("SCP_STATE_T".into()),
                        fields: vec![
                            ("ACK".into(), int(p.ack)),
                            ("RESULT".into(), int(result)),
                            ("REASON".into(), int(reason)),
                            ("DONE".into(), int(p.done)),
                            ("STOPS".into(), int(p.stops)),
                            ("DROPPED".into(), int(p.dropped)),
                            ("LOSTS".into(), int(p.losts)),
                            ("BEAT".into(), int(p.tick)),
                            ("BUSY".into(), KrlValue::Bool(p.busy)),
                        ],
                    }
                    .to_krl()
                }
                vars::VERSION => p.settings.version.to_string(),
                vars::SEQUENCE => g.seq.to_string(),
                vars::VELOCITY => format_real(g.vel_pct),
                vars::TARGET => axes(&g.target_deg),
                vars::STOP => bool_text(false),
                vars::ALIVE => g.alive.to_string(),
                vars::WATCHDOG_MS => g.watchdog_ms.to_string(),
                vars::AXIS_ACT_MEAS => axes(&s.actual_joints_deg_at(now)),
                vars::PRO_MOVE => bool_text(st.in_motion),
                vars::MODE_OP => format!("#{}", p.mode.krl()),
                vars::OV_PRO => p.override_pct.to_string(),
                vars::PERI_RDY => bool_text(st.servo_on && !st.estop),
                vars::ALARM_STOP => bool_text(!st.estop),
                vars::STOPMESS => bool_text(st.fault_code != 0),
                vars::MODEL_NAME => format!("\"{}\"", side.config.model_name),
                // CrossComm cannot read it; the proxy still answers success, with nothing.
                _ => String::new(),
            }
        })
    }

    /// One write as CrossComm's SetVar would take it; `false` when refused.
    fn write_var(&self, name: &str, value: &str, now: Instant) -> bool {
        let parsed = KrlValue::parse(value);
        let mut side = self.lock();
        let side = &mut *side;
        let g = &mut side.globals;
        let Ok(v) = parsed else { return false };
        match name.to_ascii_uppercase().as_str() {
            vars::TARGET => {
                let KrlValue::Aggregate { fields, .. } = &v else {
                    return false;
                };
                let mut target = g.target_deg;
                for (field, value) in fields {
                    let index = match field.as_str() {
                        "A1" => 0,
                        "A2" => 1,
                        "A3" => 2,
                        "A4" => 3,
                        "A5" => 4,
                        "A6" => 5,
                        f if f.starts_with('E') => continue,
                        _ => return false,
                    };
                    let Ok(real) = value.as_real() else {
                        return false;
                    };
                    target[index] = real;
                }
                g.target_deg = target;
            }
            vars::VELOCITY => match v.as_real() {
                Ok(vel) => g.vel_pct = vel,
                Err(_) => return false,
            },
            vars::SEQUENCE => match v.as_int() {
                Ok(seq) => g.seq = seq,
                Err(_) => return false,
            },
            vars::ALIVE => match v.as_int() {
                Ok(alive) => g.alive = alive,
                Err(_) => return false,
            },
            vars::WATCHDOG_MS => match v.as_int() {
                Ok(ms) => g.watchdog_ms = ms,
                Err(_) => return false,
            },
            vars::OV_PRO => match v.as_int() {
                Ok(ov) if (0..=100).contains(&ov) => side.program.override_pct = ov,
                _ => return false,
            },
            vars::STOP => match v.as_bool() {
                // The interrupt: brakes, resets SCP_STOP, counts. Ignored when the script
                // says STOPs do not get through.
                Ok(true) => self.robot.with_state(|s| {
                    s.counters.last_stop_at = Some(now);
                    if !s.script.ignore_stops {
                        side.program.stop(s, now);
                    }
                }),
                Ok(false) => {}
                Err(_) => return false,
            },
            _ => return false,
        }
        true
    }

    fn answer_kvp(&self, request: &KvpRequest) -> Answer {
        let now = Instant::now();
        self.lock().counters.received += 1;
        let name = request.op.name().to_ascii_uppercase();
        let verb = match &request.op {
            KvpOp::Write { .. } if name == vars::SEQUENCE => Some("MOVE"),
            KvpOp::Write { .. } if name == vars::STOP => Some("STOP"),
            KvpOp::Read { .. } if name == vars::STATE => Some("STATE"),
            _ => None,
        };
        let (silent, drop_here) = self.robot.with_state(|s| {
            s.counters.requests += 1;
            let drop_here = verb.is_some() && s.script.drop_link_on == verb;
            if drop_here {
                s.script.drop_link_on = None;
            }
            (s.script.silent, drop_here)
        });
        if silent {
            if verb == Some("MOVE") {
                let (vel, target) = {
                    let side = self.lock();
                    (side.globals.vel_pct, side.globals.target_deg)
                };
                self.robot.with_state(|s| s.record_move(vel, &target, now));
            }
            return Answer::Nothing;
        }
        if drop_here && verb == Some("STATE") {
            return Answer::Drop;
        }
        let answer = match &request.op {
            KvpOp::Read { name } => {
                self.kvp_cycle(now);
                KvpAnswer {
                    id: request.id,
                    mode: 0,
                    value: self.read_var(name, now),
                    ok: true,
                }
            }
            KvpOp::Write { name, value } => {
                let ok = self.write_var(name, value, now);
                self.kvp_cycle(now);
                KvpAnswer {
                    id: request.id,
                    mode: 1,
                    value: value.clone(),
                    ok,
                }
            }
        };
        if drop_here {
            return Answer::Drop;
        }
        Answer::Send(answer)
    }
}
