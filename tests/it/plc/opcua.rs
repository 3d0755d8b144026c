//! The OPC UA server (`protocol/opcua.md`, feature `opcua`) against a daemon on the mock
//! cell, with our own client (`plc::opcua::client`): the document's example read on the
//! live server, anonymous sessions read-only, wrong credentials refused, a method in the
//! wrong state refused with the documented code and nothing changed, and STOP honoured.
//! (`opcua_python.rs` runs a whole campaign with an independent client, asyncua;
//! `plc_faults.rs` drops the connection mid-campaign.)

use crate::harness::{config, start_cell, until, RobotLink, PATIENCE};
use scpcal::daemon::api::{Command, Phase, Status};
use scpcal::daemon::config::{RawConfig, Settings};
use scpcal::daemon::operator::OperatorClient;
use scpcal::daemon::plc::opcua::address_space as spec;
use scpcal::daemon::plc::opcua::client::{
    as_text, type_name, JobSession, OpcuaClientError, UaStatus,
};
use scpcal::daemon::plc::opcua::settings::AnonymousAccess;
use scpcal::daemon::plc::opcua::OpcuaConfig;
use scpcal::daemon::service::{self, PlcListeners, ServeError};
use scpcal::daemon::store::Store;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tokio::sync::watch;
use tokio::task::JoinHandle;

pub const USER: &str = "line-plc";
pub const PASSWORD: &str = "correct-horse-battery-staple";

/// Writes the users file with mode 0600, as `[opcua] users_file` wants it.
pub fn users_file(dir: &Path) -> PathBuf {
    let path = dir.join("opcua-users");
    std::fs::write(&path, format!("# the cell PLC\n{USER}:{PASSWORD}\n")).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    }
    path
}

/// A daemon in this process with its operator port and its OPC UA server on free loopback
/// ports; security `None` allowed (loopback), one user, anonymous as asked.
pub struct OpcuaDaemon {
    pub operator: SocketAddr,
    pub opcua: SocketAddr,
    pub state_dir: PathBuf,
    pub pki: tempfile::TempDir,
    stop: watch::Sender<bool>,
    task: JoinHandle<Result<(), ServeError>>,
}

impl OpcuaDaemon {
    pub async fn start(raw: RawConfig, anonymous: AnonymousAccess) -> OpcuaDaemon {
        Self::start_with(raw, |c| c.anonymous = anonymous).await
    }

    /// [`Self::start`] with `[opcua]` edited further.
    pub async fn start_with(
        mut raw: RawConfig,
        edit: impl FnOnce(&mut OpcuaConfig),
    ) -> OpcuaDaemon {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let opcua = listener.local_addr().unwrap();
        raw.opcua = OpcuaConfig {
            enabled: true,
            listen: opcua,
            allow_security_none: true,
            users_file: Some(users_file(&raw.state.directory)),
            ..OpcuaConfig::default()
        };
        edit(&mut raw.opcua);
        let text = toml::to_string(&raw).unwrap();
        let state_dir = raw.state.directory.clone();
        let settings =
            Arc::new(Settings::from_raw(raw).unwrap_or_else(|(p, m)| panic!("config: {p}: {m}")));
        let operator_listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let operator = operator_listener.local_addr().unwrap();
        let (stop, stop_rx) = watch::channel(false);
        let task = tokio::spawn(service::run_with_plc(
            settings,
            text,
            operator_listener,
            PlcListeners {
                modbus: None,
                opcua: Some(listener),
            },
            stop_rx,
        ));
        OpcuaDaemon {
            operator,
            opcua,
            state_dir,
            pki: tempfile::tempdir().unwrap(),
            stop,
            task,
        }
    }

    pub fn url(&self) -> String {
        format!("opc.tcp://{}/", self.opcua)
    }

    /// A session as the user (or anonymous), retried until the server answers.
    pub async fn session(
        &self,
        user: Option<(&str, &str)>,
    ) -> Result<JobSession, OpcuaClientError> {
        let deadline = tokio::time::Instant::now() + PATIENCE;
        loop {
            match JobSession::connect(&self.url(), user, self.pki.path()).await {
                // Not yet listening: the server task starts with the daemon.
                Err(OpcuaClientError::Status(
                    UaStatus::BadNotConnected | UaStatus::BadCommunicationError,
                )) if tokio::time::Instant::now() < deadline => {
                    tokio::time::sleep(std::time::Duration::from_millis(20)).await;
                }
                other => return other,
            }
        }
    }

    pub async fn status(&self) -> Status {
        let mut c = OperatorClient::connect(self.operator).await.unwrap();
        serde_json::from_value(c.call(Command::Status).await.unwrap()).unwrap()
    }

    pub async fn stop(self) {
        let _ = self.stop.send(true);
        tokio::time::timeout(PATIENCE, self.task)
            .await
            .expect("the daemon stops in time")
            .expect("no panic")
            .expect("clean end");
    }
}

pub fn status_of(e: &OpcuaClientError) -> Option<UaStatus> {
    match e {
        OpcuaClientError::Status(s) => Some(*s),
        _ => None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn anonymous_reads_but_calls_nothing_and_wrong_credentials_are_refused() {
    use UaStatus as StatusCode;
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = OpcuaDaemon::start(
        config(&cell, dir.path(), RobotLink::Tcp),
        AnonymousAccess::Read,
    )
    .await;
    let anonymous = daemon.session(None).await.expect("anonymous may read");
    assert_eq!(
        anonymous.read_string("Scpcal.Job.State").await.unwrap(),
        "idle"
    );
    let refused = anonymous
        .call("Scpcal.Start", vec!["default".into()])
        .await
        .expect_err("anonymous may not start");
    assert_eq!(
        status_of(&refused),
        Some(StatusCode::BadUserAccessDenied),
        "{refused}"
    );
    anonymous.close().await;

    let wrong = daemon
        .session(Some((USER, "correct-horse-battery-stapler")))
        .await
        .err()
        .expect("a wrong password is refused");
    // (asyncua sees the code itself, `BadUserAccessDenied`: opcua_python.rs.)
    assert!(status_of(&wrong).is_some_and(|s| s.is_bad()), "{wrong}");

    // A user, a method in the wrong state: refused with BadInvalidState, nothing changes.
    let plc = daemon
        .session(Some((USER, PASSWORD)))
        .await
        .expect("the user");
    for method in [
        "Scpcal.Accept",
        "Scpcal.JigMoved",
        "Scpcal.Reject",
        "Scpcal.Resume",
    ] {
        let e = plc.call(method, vec![]).await.expect_err(method);
        assert_eq!(
            status_of(&e),
            Some(StatusCode::BadInvalidState),
            "{method}: {e}"
        );
    }
    // An unknown campaign: the engine's refusal, mapped.
    let e = plc
        .call("Scpcal.Start", vec!["no-such-campaign".into()])
        .await
        .expect_err("unknown campaign");
    assert_eq!(status_of(&e), Some(StatusCode::BadNotFound), "{e}");
    assert!(daemon.status().await.campaign.is_none(), "nothing started");
    let store = Store::open(&daemon.state_dir).unwrap();
    assert!(store.campaign_ids().unwrap().is_empty());

    // STOP honoured at once: start, then Stop while the robot works.
    let started = plc
        .call("Scpcal.Start", vec!["default".into()])
        .await
        .unwrap();
    let job = as_text(&started[0]).expect("JobId").to_string();
    assert!(job.ends_with("-default"), "{job}");
    until("the robot moving", || {
        cell.robot.counters().moves_received > 0
    })
    .await;
    plc.call("Scpcal.Stop", vec![]).await.expect("stop");
    let status = daemon.status().await;
    assert_eq!(
        status.campaign.unwrap().phase,
        Phase::Paused,
        "stop pauses the job"
    );
    assert_eq!(plc.read_string("Scpcal.Job.State").await.unwrap(), "error");
    plc.close().await;
    daemon.stop().await;
}

/// `protocol/opcua.md`'s address-space table: (node id, type) of every variable row.
pub fn documented_variables() -> Vec<(String, String)> {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocol/opcua.md"))
        .expect("protocol/opcua.md");
    doc.lines()
        .filter_map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            (cells.len() > 3 && cells[1].starts_with("`Scpcal.") && cells[3] == "read")
                .then(|| (cells[1].trim_matches('`').to_string(), cells[2].to_string()))
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_documented_address_space_is_the_live_servers() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = OpcuaDaemon::start(
        config(&cell, dir.path(), RobotLink::Tcp),
        AnonymousAccess::Read,
    )
    .await;
    let session = daemon.session(None).await.unwrap();
    let documented = documented_variables();
    let ids: Vec<&str> = documented.iter().map(|(id, _)| id.as_str()).collect();
    let values = session
        .read(&ids)
        .await
        .expect("every documented node reads");
    let want = spec::variables(&scpcal::daemon::job::Job::of(&Status::default()), 0);
    for ((id, ty), value) in documented.iter().zip(&values) {
        let (_, spec_value) = want
            .iter()
            .find(|(i, _)| i == id)
            .unwrap_or_else(|| panic!("{id} not served"));
        assert_eq!(ty, spec_value.type_name(), "{id}");
        assert_eq!(type_name(value), ty, "{id} live: {value:?}");
    }
    // The document's example, idle: every line's value exactly.
    let example = crate::plc::opcua_doc::example();
    assert!(example.len() >= 8, "{example:?}");
    let ids: Vec<&str> = example.iter().map(|(id, _)| id.as_str()).collect();
    let live = session.read(&ids).await.expect("the example's nodes read");
    for ((id, want), got) in example.iter().zip(&live) {
        assert_eq!(&crate::plc::opcua_doc::shown(got), want, "{id}");
    }
    session.close().await;
    daemon.stop().await;
}

/// `scpcal demo --via opcua` runs the demo campaign through the OPC UA server and ends with
/// the operator demo's last line: the same campaign, the same result (Doubles, so the same
/// figure to the printed digits).
#[test]
fn the_demo_via_opcua_ends_as_the_operator_demo_does() {
    let run = |args: &[&str]| {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_scpcal"))
            .args(args)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "{args:?}: {out:?}");
        stdout
    };
    let opcua = run(&["demo", "--via", "opcua"]);
    let operator = run(&["demo"]);
    assert!(
        opcua.contains("PLC: OPC UA opc.tcp://127.0.0.1:"),
        "{opcua}"
    );
    assert!(opcua.contains("PLC: jig moved to placement B"), "{opcua}");
    assert!(opcua.contains("job: deciding (result code 10)"), "{opcua}");
    assert!(opcua.contains("accepted calibration cal-000001"), "{opcua}");
    let last = |text: &str| text.lines().last().unwrap_or_default().to_string();
    assert!(
        last(&opcua).starts_with("error against the simulated truth: position "),
        "{opcua}"
    );
    assert_eq!(last(&opcua), last(&operator));
}
