//! `scpcal serve`: the process skeleton, in a fixed order (as linkerd2-proxy does it):
//! configuration, state directory, devices, listeners, engine; then READY to systemd, STATUS
//! lines while running, watchdog pings only while the engine's loop is alive, and on SIGTERM
//! a bounded shutdown that stops motion and persists the campaign.

use super::clock::Clock;
use super::config::{self, ConfigError, Settings};
use super::engine::{Devices, Engine};
use super::handle::EngineHandle;
use super::operator;
use super::plc;
use super::store::{Store, StoreError};
use crate::devices::robot::AnyRobot;
use crate::devices::sensor;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// Why the service could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("configuration: {0}")]
    Setup(String),
    #[error("state directory: {0}")]
    Store(#[from] StoreError),
    #[error("operator port {addr}: {source}")]
    Bind {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("modbus port {addr}: {source}")]
    ModbusBind {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("opcua port {addr}: {source}")]
    OpcuaBind {
        addr: String,
        #[source]
        source: std::io::Error,
    },
}

impl ServeError {
    /// Errors a restart cannot fix (systemd's RestartPreventExitStatus covers their code).
    pub fn is_configuration(&self) -> bool {
        matches!(self, ServeError::Config(_) | ServeError::Setup(_))
    }
}

/// How long SIGTERM may take: stop motion, persist, close.
const SHUTDOWN_BUDGET: Duration = Duration::from_secs(10);

/// Tells systemd, when run by it (a no-op otherwise).
fn notify(state: &[sd_notify::NotifyState]) {
    let _ = sd_notify::notify(false, state);
}

/// Loads everything and runs until SIGTERM or SIGINT.
pub async fn serve(config_path: &Path) -> Result<(), ServeError> {
    let (shutdown_tx, shutdown_rx) = watch::channel(false);
    let signals = tokio::spawn(async move {
        wait_for_signal().await;
        let _ = shutdown_tx.send(true);
    });
    let result = serve_until(config_path, shutdown_rx).await;
    signals.abort();
    result
}

/// [`serve`] with its shutdown trigger supplied. The file is read and validated by
/// [`config::load`], the very function `check-config` uses, so both accept the same files.
pub async fn serve_until(
    config_path: &Path,
    shutdown: watch::Receiver<bool>,
) -> Result<(), ServeError> {
    let text = config::load_text(config_path)?;
    let settings = Arc::new(config::parse(&text, &config_path.display().to_string())?);
    tracing::info!("{}", start_line(&settings, config_path));
    run(settings, text, shutdown).await
}

/// The one line `serve` logs at start: what runs, from which file, where it listens and
/// keeps its state, and which devices it will talk to.
pub fn start_line(settings: &Settings, config_path: &Path) -> String {
    use crate::devices::robot::LinkConfig;
    let robot = match &settings.links.robot.link {
        LinkConfig::Tcp { address } => format!("line protocol tcp {address}"),
        LinkConfig::Serial { port, baud, .. } => format!("line protocol serial {port} {baud} baud"),
        LinkConfig::SimpleMessage(sm) => {
            format!("simple_message {} at {}", sm.profile.name(), sm.host)
        }
        LinkConfig::Ur(ur) => format!(
            "Universal Robots {} (RTDE {}, script {})",
            ur.host, ur.rtde_port, ur.script_port
        ),
        LinkConfig::KukaEki(k) => format!("KUKA EthernetKRL {}", k.address()),
        LinkConfig::KukaKvp(k) => format!("KUKA KUKAVARPROXY {}", k.address()),
    };
    let sensor = match settings.links.sensor.kind {
        sensor::SensorKind::Tcp => format!("tcp {}", settings.links.sensor.address),
        sensor::SensorKind::Genicam => format!("genicam {}", settings.links.sensor.address),
        sensor::SensorKind::Gocator => format!("gocator {}", settings.links.sensor.address),
    };
    let modbus = settings
        .modbus
        .as_ref()
        .map(|m| format!(", modbus {}", m.listen))
        .unwrap_or_default();
    let opcua = settings
        .opcua
        .as_ref()
        .map(|o| format!(", opcua {}", o.listen))
        .unwrap_or_default();
    format!(
        "scpcal {} (commit {}) starting: config {}, operator {}{modbus}{opcua}, state {}, robot {robot}, sensor {sensor}",
        env!("CARGO_PKG_VERSION"),
        env!("SCPCAL_GIT_COMMIT"),
        config_path.display(),
        settings.operator.listen,
        settings.state_dir.display(),
    )
}

/// The service proper, with its shutdown trigger supplied (tests and `demo` use their own).
pub async fn run(
    settings: Arc<Settings>,
    config_text: String,
    shutdown: watch::Receiver<bool>,
) -> Result<(), ServeError> {
    let listen = settings.operator.listen;
    let listener = tokio::net::TcpListener::bind(listen)
        .await
        .map_err(|source| ServeError::Bind {
            addr: listen.to_string(),
            source,
        })?;
    run_on(settings, config_text, listener, shutdown).await
}

/// [`run`] on an operator listener already bound (tests and `demo` bind 127.0.0.1:0); the
/// Modbus listener, when `[modbus]` is enabled, is bound here.
pub async fn run_on(
    settings: Arc<Settings>,
    config_text: String,
    listener: tokio::net::TcpListener,
    shutdown: watch::Receiver<bool>,
) -> Result<(), ServeError> {
    let modbus = match &settings.modbus {
        Some(m) => Some(
            tokio::net::TcpListener::bind(m.listen)
                .await
                .map_err(|source| ServeError::ModbusBind {
                    addr: m.listen.to_string(),
                    source,
                })?,
        ),
        None => None,
    };
    run_with(settings, config_text, listener, modbus, shutdown).await
}

/// [`run_on`] with the Modbus listener bound too (tests and `demo --via modbus`); it must be
/// `Some` exactly when `[modbus]` is enabled. The OPC UA listener, when `[opcua]` is
/// enabled, is bound here.
pub async fn run_with(
    settings: Arc<Settings>,
    config_text: String,
    listener: tokio::net::TcpListener,
    modbus_listener: Option<tokio::net::TcpListener>,
    shutdown: watch::Receiver<bool>,
) -> Result<(), ServeError> {
    let opcua = match &settings.opcua {
        Some(o) => Some(
            tokio::net::TcpListener::bind(o.listen)
                .await
                .map_err(|source| ServeError::OpcuaBind {
                    addr: o.listen.to_string(),
                    source,
                })?,
        ),
        None => None,
    };
    run_with_plc(
        settings,
        config_text,
        listener,
        PlcListeners {
            modbus: modbus_listener,
            opcua,
        },
        shutdown,
    )
    .await
}

/// The PLC interfaces' listeners, each `Some` exactly when its section is enabled.
#[derive(Default)]
pub struct PlcListeners {
    pub modbus: Option<tokio::net::TcpListener>,
    pub opcua: Option<tokio::net::TcpListener>,
}

/// [`run_with`] with every PLC listener bound by the caller (tests and `demo --via opcua`
/// bind 127.0.0.1:0).
pub async fn run_with_plc(
    settings: Arc<Settings>,
    config_text: String,
    listener: tokio::net::TcpListener,
    plc_listeners: PlcListeners,
    shutdown: watch::Receiver<bool>,
) -> Result<(), ServeError> {
    run_with_clock(
        settings,
        config_text,
        listener,
        plc_listeners,
        Clock::wall(),
        shutdown,
    )
    .await
}

/// [`run_with_plc`] on a clock of the caller's: the tests of scheduled checks drive a
/// [`Clock::manual`] (the engine's thread never sees a test's paused tokio time).
pub async fn run_with_clock(
    settings: Arc<Settings>,
    config_text: String,
    listener: tokio::net::TcpListener,
    plc_listeners: PlcListeners,
    clock: Clock,
    shutdown: watch::Receiver<bool>,
) -> Result<(), ServeError> {
    let PlcListeners {
        modbus: modbus_listener,
        opcua: opcua_listener,
    } = plc_listeners;
    if modbus_listener.is_some() != settings.modbus.is_some() {
        return Err(ServeError::Setup(
            "a modbus listener needs [modbus] enabled, and [modbus] enabled a listener".into(),
        ));
    }
    if opcua_listener.is_some() != settings.opcua.is_some() {
        return Err(ServeError::Setup(
            "an opcua listener needs [opcua] enabled, and [opcua] enabled a listener".into(),
        ));
    }
    let store = Store::open(&settings.state_dir)?;
    let robot = AnyRobot::from_config(&settings.links.robot, settings.limits.clone())
        .map_err(|e| ServeError::Setup(format!("links.robot: {e}")))?;
    let sensor = sensor::open(&settings.links.sensor)
        .map_err(|e| ServeError::Setup(format!("links.sensor: {e}")))?;
    let operator_settings = settings.operator.clone();
    let listen = listener
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    let (handle, inbox) = EngineHandle::channel(64);
    let engine = Engine::new(
        settings.clone(),
        config_text,
        store,
        Devices { robot, sensor },
    )?
    .with_clock(clock);
    let heartbeat = engine.heartbeat();
    // Before anything can connect: the campaign found on disk shows at once.
    inbox.status.send_replace(engine.status());
    let engine_done = spawn_engine_thread(engine, inbox, wait_true(shutdown.clone()))
        .map_err(|e| ServeError::Setup(format!("cannot start the engine thread: {e}")))?;
    let server = tokio::spawn(operator::serve(
        listener,
        operator_settings,
        handle.clone(),
        wait_true(shutdown.clone()),
    ));
    let modbus = match (modbus_listener, settings.modbus.clone()) {
        (Some(listener), Some(modbus)) => Some(tokio::spawn(plc::modbus::serve(
            listener,
            modbus,
            handle.clone(),
            heartbeat.clone(),
            wait_true(shutdown.clone()),
        ))),
        _ => None,
    };
    let opcua = spawn_opcua(
        opcua_listener,
        &settings,
        handle.clone(),
        wait_true(shutdown.clone()),
    )?;

    notify(&[
        sd_notify::NotifyState::Ready,
        sd_notify::NotifyState::Status("ready"),
    ]);
    tracing::info!(%listen, state = %settings.state_dir.display(), "scpcal ready");
    let watchdog = tokio::spawn(watchdog_and_status(handle.clone(), heartbeat));

    let mut down = shutdown.clone();
    let _ = down.wait_for(|v| *v).await;
    notify(&[
        sd_notify::NotifyState::Stopping,
        sd_notify::NotifyState::Status("stopping"),
    ]);
    tracing::info!("shutting down: stopping motion and persisting");
    if tokio::time::timeout(SHUTDOWN_BUDGET, engine_done)
        .await
        .is_err()
    {
        tracing::error!("the engine did not stop within {:?}", SHUTDOWN_BUDGET);
    }
    let _ = tokio::time::timeout(Duration::from_secs(2), server).await;
    if let Some(modbus) = modbus {
        let _ = tokio::time::timeout(Duration::from_secs(2), modbus).await;
    }
    if let Some(opcua) = opcua {
        let _ = tokio::time::timeout(Duration::from_secs(2), opcua).await;
    }
    watchdog.abort();
    Ok(())
}

/// Starts the OPC UA server when `[opcua]` is enabled (only a build with the feature has
/// it enabled: validation refuses it otherwise). A server that cannot be built (its
/// certificate) stops the start; one that ends later is logged, never fatal to the
/// calibration: a PLC interface that fails pauses nothing.
#[cfg(feature = "opcua")]
fn spawn_opcua(
    listener: Option<tokio::net::TcpListener>,
    settings: &Settings,
    handle: EngineHandle,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<Option<tokio::task::JoinHandle<()>>, ServeError> {
    let (Some(listener), Some(opcua)) = (listener, settings.opcua.clone()) else {
        return Ok(None);
    };
    let server = plc::opcua::serve(listener, opcua, &settings.state_dir, handle, shutdown)
        .map_err(ServeError::Setup)?;
    Ok(Some(tokio::spawn(async move {
        if let Err(e) = server.await {
            tracing::error!("{e}");
        }
    })))
}

#[cfg(not(feature = "opcua"))]
fn spawn_opcua(
    _listener: Option<tokio::net::TcpListener>,
    _settings: &Settings,
    _handle: EngineHandle,
    _shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<Option<tokio::task::JoinHandle<()>>, ServeError> {
    Ok(None)
}

/// Runs the engine on a thread of its own with a single-threaded runtime: the campaign's
/// device conversations (and so the motion) never queue behind operator traffic on the
/// server's workers, however many clients are subscribed. Resolves when the engine ends (or
/// its thread died).
fn spawn_engine_thread<R, S>(
    engine: Engine<R, S>,
    inbox: super::handle::EngineInbox,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<tokio::sync::oneshot::Receiver<()>>
where
    R: crate::devices::robot::RobotController + Send + 'static,
    S: crate::devices::sensor::LineSensor + Send + 'static,
{
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .thread_name("scpcal-engine")
        .build()?;
    let (done, done_rx) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name("scpcal-engine".into())
        .spawn(move || {
            runtime.block_on(engine.run(inbox, shutdown));
            // The blocking pool (an identification still running after an abort) is not
            // waited for: the engine no longer listens to it.
            runtime.shutdown_background();
            let _ = done.send(());
        })?;
    Ok(done_rx)
}

async fn wait_true(mut rx: watch::Receiver<bool>) {
    let _ = rx.wait_for(|v| *v).await;
}

/// How long the engine's heartbeat stays fresh: three of its beats. A wedged engine stops the
/// pings after this, so `WatchdogSec=` should be well above it (a few seconds).
const HEARTBEAT_STALE: Duration = Duration::from_millis(3 * super::engine::HEARTBEAT_MS);

/// STATUS lines when the device states change; WATCHDOG=1 at half the watchdog interval, but
/// only while the engine's heartbeat is fresh, so a wedged engine gets the service restarted.
async fn watchdog_and_status(handle: EngineHandle, heartbeat: Arc<AtomicU64>) {
    let mut watchdog_usec = 0u64;
    let enabled = sd_notify::watchdog_enabled(false, &mut watchdog_usec);
    let period = if enabled {
        Duration::from_micros(watchdog_usec / 2).max(Duration::from_millis(100))
    } else {
        Duration::from_secs(5)
    };
    let mut tick = tokio::time::interval(period);
    let mut last_status = String::new();
    let mut last_beat = heartbeat.load(Ordering::Relaxed);
    let mut last_change = tokio::time::Instant::now();
    loop {
        tick.tick().await;
        let s = handle.status();
        let line = format!(
            "robot: {}, sensor: {}{}",
            s.robot,
            s.sensor,
            s.campaign
                .as_ref()
                .map(|c| format!(
                    ", campaign {} {:?} {}/{}",
                    c.id, c.phase, c.samples, c.planned
                ))
                .unwrap_or_default()
        );
        if line != last_status {
            notify(&[sd_notify::NotifyState::Status(&line)]);
            last_status = line;
        }
        // The engine beats every HEARTBEAT; the ping period may be shorter than that, so a
        // beat counts as fresh for a few periods rather than "changed since the last ping".
        let beat = heartbeat.load(Ordering::Relaxed);
        if beat != last_beat {
            last_beat = beat;
            last_change = tokio::time::Instant::now();
        }
        if enabled && last_change.elapsed() <= HEARTBEAT_STALE {
            notify(&[sd_notify::NotifyState::Watchdog]);
        }
    }
}

async fn wait_for_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = match signal(SignalKind::terminate()) {
        Ok(s) => s,
        Err(_) => return std::future::pending().await,
    };
    tokio::select! {
        _ = term.recv() => {}
        _ = tokio::signal::ctrl_c() => {}
    }
}
