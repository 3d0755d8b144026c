//! Fault rows for the PLC interfaces: a PLC (a Modbus client, an OPC UA client) that drops
//! its connection mid-campaign pauses nothing and moves nothing by itself. The campaign the
//! PLC started goes on to the end of its placement with no PLC connected, then waits for the
//! jig with the robot still; only a new `jig_moved` moves it on.
//!
//! "Still" is observed over a window (no event marks the absence of a MOVE): the mock
//! controller's MOVE count must not change for 300 ms after the job reached
//! `waiting_for_jig`, as `motion_safety.rs` observes a restart.

use crate::harness::{config, start_cell, NoMotionWindow, RobotLink, PATIENCE};
use scpcal::daemon::api::Phase;
use scpcal::daemon::job::JobCommand;
use scpcal::daemon::plc::modbus::client::JobClient;
use std::time::Duration;

/// Polls `phase` (the operator port's view) until `want` holds.
async fn until_phase<F, Fut>(what: &str, mut phase: F, want: impl Fn(Option<Phase>) -> bool)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Option<Phase>>,
{
    let deadline = tokio::time::Instant::now() + PATIENCE;
    loop {
        let now = phase().await;
        if want(now) {
            return;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "{what}: still {now:?}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

fn phase_of(status: &serde_json::Value) -> Option<Phase> {
    serde_json::from_value(status["campaign"]["phase"].clone()).ok()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_modbus_plc_dropping_its_connection_pauses_nothing_and_moves_nothing() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon =
        crate::plc::modbus::PlcDaemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let mut plc = JobClient::connect(daemon.modbus).await.unwrap();
    plc.command(JobCommand::Start, None, PATIENCE)
        .await
        .expect("start");
    until_phase(
        "measuring",
        || async { phase_of(&daemon.status().await) },
        |p| matches!(p, Some(Phase::Measuring | Phase::WaitingForJig)),
    )
    .await;
    drop(plc); // the cable pulled mid-campaign
    until_phase(
        "the placement finished with no PLC",
        || async { phase_of(&daemon.status().await) },
        |p| {
            assert_ne!(p, Some(Phase::Paused), "a lost PLC paused the job");
            p == Some(Phase::WaitingForJig)
        },
    )
    .await;
    // From the wait for the jig to the returning PLC's command, observed at the wire: the
    // robot makes no move of its own while the job waits for a PLC that is gone.
    let window = NoMotionWindow::open(&cell, "waiting for the jig with no PLC connected");
    let moves = cell.robot.counters().moves_received;
    assert_eq!(phase_of(&daemon.status().await), Some(Phase::WaitingForJig));
    // The PLC back: its jig_moved is what moves the robot on.
    let mut plc = JobClient::connect(daemon.modbus).await.unwrap();
    cell.next_placement().expect("a further placement");
    window.close(&cell);
    plc.command(JobCommand::JigMoved, None, PATIENCE)
        .await
        .expect("jig moved");
    crate::harness::until("a move after jig_moved", || {
        cell.robot.counters().moves_received > moves
    })
    .await;
    plc.command(JobCommand::Abort, None, PATIENCE)
        .await
        .expect("abort");
    daemon.stop().await;
}

#[cfg(feature = "opcua")]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_opcua_plc_dropping_its_connection_pauses_nothing_and_moves_nothing() {
    use crate::plc::opcua::{OpcuaDaemon, PASSWORD, USER};
    use scpcal::daemon::plc::opcua::settings::AnonymousAccess;
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = OpcuaDaemon::start(
        config(&cell, dir.path(), RobotLink::Tcp),
        AnonymousAccess::None,
    )
    .await;
    let phase = || async { daemon.status().await.campaign.map(|c| c.phase) };
    let plc = daemon.session(Some((USER, PASSWORD))).await.unwrap();
    plc.call("Scpcal.Start", vec!["default".into()])
        .await
        .expect("start");
    until_phase("measuring", phase, |p| {
        matches!(p, Some(Phase::Measuring | Phase::WaitingForJig))
    })
    .await;
    plc.drop_connection(); // no CloseSession: the socket just closes
    until_phase("the placement finished with no PLC", phase, |p| {
        assert_ne!(p, Some(Phase::Paused), "a lost PLC paused the job");
        p == Some(Phase::WaitingForJig)
    })
    .await;
    let window = NoMotionWindow::open(&cell, "waiting for the jig with no PLC connected");
    let moves = cell.robot.counters().moves_received;
    assert_eq!(phase().await, Some(Phase::WaitingForJig));
    let plc = daemon.session(Some((USER, PASSWORD))).await.unwrap();
    assert_eq!(
        plc.read_string("Scpcal.Job.State").await.unwrap(),
        "waiting_for_jig"
    );
    cell.next_placement().expect("a further placement");
    window.close(&cell);
    plc.call("Scpcal.JigMoved", vec![])
        .await
        .expect("jig moved");
    crate::harness::until("a move after JigMoved", || {
        cell.robot.counters().moves_received > moves
    })
    .await;
    plc.call("Scpcal.Abort", vec![]).await.expect("abort");
    plc.close().await;
    daemon.stop().await;
}
