//! The RTDE side of the mock UR controller and the listeners of both ports.

use super::script_sink::serve_script_link;
use super::MockUr;
use crate::devices::robot::ur::recipe::{FieldType, Recipe, Value};
use crate::devices::robot::ur::rtde::{
    ClientPackage, ControllerPackage, RawPackage, RtdeCodec, PROTOCOL_VERSION,
};
use crate::devices::robot::ur::state::{output_type, UrState, SAFETY_NORMAL};
use futures::{SinkExt, StreamExt};
use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::time::Duration;
use tokio::net::{TcpListener, TcpStream};
use tokio::task::{JoinHandle, JoinSet};
use tokio_util::codec::Framed;

/// Both listeners; dropping this closes them and every link.
pub struct MockUrServer {
    rtde_addr: SocketAddr,
    script_addr: SocketAddr,
    tasks: Vec<JoinHandle<()>>,
}

impl MockUrServer {
    pub fn rtde_addr(&self) -> SocketAddr {
        self.rtde_addr
    }

    pub fn script_addr(&self) -> SocketAddr {
        self.script_addr
    }
}

impl Drop for MockUrServer {
    fn drop(&mut self) {
        for task in &self.tasks {
            task.abort();
        }
    }
}

impl MockUr {
    /// Listens on 127.0.0.1, free ports for both.
    pub async fn serve(&self) -> io::Result<MockUrServer> {
        self.serve_on(IpAddr::V4(Ipv4Addr::LOCALHOST), 0, 0).await
    }

    /// Listens on `ip` with the given ports (0 = any free one). Clients with a fixed port
    /// (UR's own use 30004) get an address of their own, e.g. `127.0.0.x`.
    pub async fn serve_on(
        &self,
        ip: IpAddr,
        rtde_port: u16,
        script_port: u16,
    ) -> io::Result<MockUrServer> {
        let rtde = TcpListener::bind((ip, rtde_port)).await?;
        let script = TcpListener::bind((ip, script_port)).await?;
        let (rtde_addr, script_addr) = (rtde.local_addr()?, script.local_addr()?);
        let tasks = vec![
            tokio::spawn(accept_loop(self.clone(), rtde, Port::Rtde)),
            tokio::spawn(accept_loop(self.clone(), script, Port::Script)),
        ];
        Ok(MockUrServer {
            rtde_addr,
            script_addr,
            tasks,
        })
    }
}

#[derive(Clone, Copy)]
enum Port {
    Rtde,
    Script,
}

async fn accept_loop(ur: MockUr, listener: TcpListener, port: Port) {
    // Owned here so that aborting the accept loop also ends every link.
    let mut links = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => {
                let Ok((stream, _)) = accepted else { continue };
                let _ = stream.set_nodelay(true);
                let refused = ur.robot.with_state(|s| s.script.refuse_links);
                {
                    let mut side = ur.lock();
                    match port {
                        Port::Rtde => side.counters.rtde_connections += 1,
                        Port::Script => side.counters.script_connections += 1,
                    }
                }
                if refused {
                    drop(stream);
                    continue;
                }
                match port {
                    Port::Rtde => links.spawn(serve_rtde_link(ur.clone(), stream)),
                    Port::Script => links.spawn(serve_script_link(ur.clone(), stream)),
                };
            }
            Some(_) = links.join_next(), if !links.is_empty() => {}
        }
    }
}

/// One RTDE connection's setup.
#[derive(Default)]
struct Session {
    version_accepted: bool,
    /// Requested names, their recipe (when every name was found), the rate.
    outputs: Option<(Recipe, bool, f64)>,
    started: bool,
}

/// The recipe id this mock gives every output setup.
const RECIPE_ID: u8 = 1;

/// Serves one RTDE link until EOF, a framing error or a drop signal.
async fn serve_rtde_link(ur: MockUr, stream: TcpStream) {
    let mut drop_signal = ur.robot.drop_signal();
    drop_signal.mark_unchanged();
    let mut framed = Framed::new(stream, RtdeCodec);
    let mut session = Session::default();
    let mut ticker = tokio::time::interval(Duration::from_millis(8));
    ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        let streaming = session.started && session.outputs.is_some();
        tokio::select! {
            _ = drop_signal.changed() => return,
            item = framed.next() => {
                let raw = match item {
                    None | Some(Err(_)) => return,
                    Some(Ok(raw)) => raw,
                };
                let silent = ur.robot.with_state(|s| s.script.silent);
                let reply = answer(&ur, &mut session, &raw);
                if let Some((_, _, hz)) = &session.outputs {
                    let period = Duration::from_secs_f64(1.0 / hz);
                    if ticker.period() != period {
                        ticker = tokio::time::interval(period);
                        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                    }
                }
                if silent {
                    continue;
                }
                if let Some(reply) = reply.and_then(|r| r.encode().ok()) {
                    if framed.send(reply).await.is_err() {
                        return;
                    }
                }
            }
            _ = ticker.tick(), if streaming => {
                if ur.robot.with_state(|s| s.script.silent) {
                    continue;
                }
                let Some((recipe, _, _)) = &session.outputs else { continue };
                let state = ur.snapshot();
                let values: Vec<Value> = recipe
                    .fields
                    .iter()
                    .map(|(name, _)| value_of(name, &state))
                    .collect();
                let Ok(body) = recipe.encode(&values) else { continue };
                let data = RawPackage {
                    kind: crate::devices::robot::ur::rtde::kind::DATA_PACKAGE,
                    payload: [&[recipe.id][..], &body].concat(),
                };
                if framed.send(data).await.is_err() {
                    return;
                }
                ur.lock().counters.data_packages_sent += 1;
            }
        }
    }
}

/// The reply to one client package, if it gets one.
fn answer(ur: &MockUr, session: &mut Session, raw: &RawPackage) -> Option<ControllerPackage> {
    let package = match ClientPackage::decode(raw) {
        Ok(p) => p,
        Err(e) => {
            tracing::info!(error = %e, "mock UR: RTDE package ignored");
            return None;
        }
    };
    Some(match package {
        ClientPackage::RequestProtocolVersion(v) => {
            session.version_accepted = v == PROTOCOL_VERSION;
            ControllerPackage::ProtocolVersionAccepted(session.version_accepted)
        }
        ClientPackage::GetUrcontrolVersion => {
            ControllerPackage::UrcontrolVersion(ur.config().version)
        }
        ClientPackage::SetupOutputs {
            frequency_hz,
            variables,
        } => {
            let types: Vec<Option<FieldType>> = variables.iter().map(|v| output_type(v)).collect();
            let all_found = types.iter().all(Option::is_some);
            let in_range = frequency_hz <= ur.config().max_frequency_hz;
            let recipe = Recipe {
                id: RECIPE_ID,
                fields: variables
                    .iter()
                    .zip(&types)
                    .map(|(n, t)| (n.clone(), t.unwrap_or(FieldType::Double)))
                    .collect(),
            };
            session.started = false;
            session.outputs =
                (in_range && !variables.is_empty()).then_some((recipe, all_found, frequency_hz));
            ControllerPackage::SetupOutputs {
                recipe_id: if in_range { RECIPE_ID } else { 0 },
                types: types
                    .iter()
                    .map(|t| t.map_or("NOT_FOUND", FieldType::name).to_string())
                    .collect(),
            }
        }
        ClientPackage::SetupInputs { variables } => ControllerPackage::SetupInputs {
            recipe_id: 0,
            types: variables.iter().map(|_| "NOT_FOUND".to_string()).collect(),
        },
        ClientPackage::Start => {
            let ok = session.version_accepted && matches!(&session.outputs, Some((_, true, _)));
            session.started = ok;
            ControllerPackage::Started(ok)
        }
        ClientPackage::Pause => {
            session.started = false;
            ControllerPackage::Paused(true)
        }
        ClientPackage::Data { .. } => return None,
    })
}

/// One variable's value in `state` (the recipe holds only names [`output_type`] knows).
fn value_of(name: &str, state: &UrState) -> Value {
    match name {
        "timestamp" => Value::Double(state.timestamp_s),
        "actual_q" => Value::Vector6d(state.actual_q_rad),
        "actual_qd" => Value::Vector6d(state.actual_qd_rad_s),
        "target_q" => Value::Vector6d(state.target_q_rad),
        "robot_mode" => Value::Int32(state.robot_mode),
        "safety_mode" | "safety_status" => Value::Int32(state.safety_mode),
        "runtime_state" => Value::Uint32(state.runtime_state),
        "robot_status_bits" => Value::Uint32(state.robot_status_bits),
        // `UrRtdeSafetyStatusBits`: bit (mode - 1) for the first modes.
        "safety_status_bits" => {
            Value::Uint32(1u32 << (state.safety_mode.clamp(SAFETY_NORMAL, 10) - 1))
        }
        "speed_scaling" | "target_speed_fraction" => Value::Double(1.0),
        _ => Value::Double(0.0),
    }
}

/// [`MockUr::serve`] on a thread of its own with its own runtime, like a controller of its own
/// (the demo runs the daemon on the caller's runtime). Stops when dropped.
pub struct MockUrThread {
    pub rtde_addr: SocketAddr,
    pub script_addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for MockUrThread {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl MockUr {
    pub fn serve_on_own_thread(&self) -> io::Result<MockUrThread> {
        let ur = self.clone();
        let (started_tx, started) = std::sync::mpsc::channel();
        let (stop, stop_rx) = tokio::sync::oneshot::channel::<()>();
        let thread = std::thread::Builder::new()
            .name("mock-ur".into())
            .spawn(move || {
                let runtime = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(runtime) => runtime,
                    Err(e) => {
                        let _ = started_tx.send(Err(e));
                        return;
                    }
                };
                runtime.block_on(async move {
                    match ur.serve().await {
                        Ok(server) => {
                            let _ = started_tx.send(Ok((server.rtde_addr(), server.script_addr())));
                            let _ = stop_rx.await;
                            drop(server);
                        }
                        Err(e) => {
                            let _ = started_tx.send(Err(e));
                        }
                    }
                });
            })?;
        let (rtde_addr, script_addr) = started
            .recv()
            .map_err(|_| io::Error::other("the mock UR thread ended"))??;
        Ok(MockUrThread {
            rtde_addr,
            script_addr,
            stop: Some(stop),
            thread: Some(thread),
        })
    }
}
