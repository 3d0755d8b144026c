//! Modbus commands 9 and 10 (`protocol/modbus.md`): a PLC allows and revokes unattended
//! verification motion; flag bit 7 and the operator port's `job.unattended_verification` show
//! it; a restarted daemon is back at `[verify] unattended` (false), whatever was allowed.

use crate::harness::{config, start_cell, RobotLink};
use crate::plc::modbus::{wait_for, PlcDaemon};
use scpcal::daemon::job::JobCommand;
use scpcal::daemon::plc::modbus::client::JobClient;
use scpcal::daemon::plc::modbus::map::flag;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(30);

fn allowed(flags: u16) -> bool {
    flags & flag::UNATTENDED_VERIFICATION != 0
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_plc_allows_and_revokes_unattended_verification_until_a_restart() {
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let raw = config(&cell, dir.path(), RobotLink::Tcp);
    assert!(!raw.verify.unattended);
    let daemon = PlcDaemon::start(raw.clone()).await;
    let mut plc = JobClient::connect(daemon.modbus).await.unwrap();
    assert!(
        !allowed(plc.read().await.unwrap().flags()),
        "never by default"
    );
    let job = daemon.status().await["job"].clone();
    assert_eq!(job["unattended_verification"]["allowed"], false, "{job}");
    assert_eq!(job["unattended_verification"]["source"], "config", "{job}");

    plc.command(JobCommand::AllowUnattended, None, LIMIT)
        .await
        .expect("allow");
    wait_for(&mut plc, "flag 7 set", |i| allowed(i.flags())).await;
    let shown = daemon.status().await["job"]["unattended_verification"].clone();
    assert_eq!(shown["allowed"], true, "{shown}");
    assert_eq!(shown["source"], "command", "{shown}");
    assert!(shown["since_unix_s"].as_u64().is_some(), "{shown}");

    plc.command(JobCommand::RevokeUnattended, None, LIMIT)
        .await
        .expect("revoke");
    wait_for(&mut plc, "flag 7 clear", |i| !allowed(i.flags())).await;
    let shown = daemon.status().await["job"]["unattended_verification"].clone();
    assert_eq!(shown["allowed"], false, "{shown}");
    assert_eq!(shown["source"], "command", "{shown}");

    // Allowed, then the daemon restarts: not allowed again (the file says false).
    plc.command(JobCommand::AllowUnattended, None, LIMIT)
        .await
        .expect("allow");
    wait_for(&mut plc, "flag 7 set", |i| allowed(i.flags())).await;
    drop(plc);
    daemon.stop().await;
    let daemon = PlcDaemon::start(raw).await;
    let mut plc = JobClient::connect(daemon.modbus).await.unwrap();
    assert!(
        !allowed(plc.read().await.unwrap().flags()),
        "a restart revokes"
    );
    let shown = daemon.status().await["job"]["unattended_verification"].clone();
    assert_eq!(shown["allowed"], false, "{shown}");
    assert_eq!(shown["source"], "config", "{shown}");
    drop(plc);
    daemon.stop().await;
}
