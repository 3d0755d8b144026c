//! `scpcal demo --via modbus`: the demo campaign driven as a PLC drives it, over the Modbus
//! TCP register map (`protocol/modbus.md`): start, poll the job state every cycle, move the
//! jig when the job asks and answer `jig_moved`, accept, read the result's key figures.
//!
//! Poses are `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and degrees.

use super::outcome::{err, DemoError, Finished};
use crate::daemon::job::{JobCommand, JobState, ResultCode};
use crate::daemon::plc::modbus::client::{Inputs, JobClient};
use crate::daemon::plc::modbus::map::ir;
use crate::mock::cell::MockCell;
use std::io::Write;
use std::net::SocketAddr;
use std::time::Duration;

/// How long one command may take to be acknowledged.
const COMMAND_LIMIT: Duration = Duration::from_secs(30);

fn state_name(code: u16) -> &'static str {
    JobState::ALL
        .into_iter()
        .find(|s| s.code() == code)
        .map_or("unknown", JobState::name)
}

/// Acts as the PLC; the operator port only for what a PLC must not do (accepting a result
/// that fails its verdict, `--force`).
pub(super) async fn drive(
    cell: &MockCell,
    modbus: SocketAddr,
    operator: &str,
    out: &mut dyn Write,
) -> Result<Finished, DemoError> {
    writeln!(out, "PLC: Modbus TCP {modbus}").map_err(err)?;
    let campaign_started = std::time::Instant::now();
    let mut plc = JobClient::connect(modbus).await.map_err(err)?;
    let started = plc
        .command(JobCommand::Start, None, COMMAND_LIMIT)
        .await
        .map_err(err)?;
    writeln!(out, "started campaign {}", started.job_id()).map_err(err)?;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(300);
    let mut shown = (u16::MAX, u16::MAX);
    let inputs: Inputs = loop {
        if tokio::time::Instant::now() > deadline {
            return Err(err("the campaign did not finish within 300 s"));
        }
        let inputs = plc.read().await.map_err(err)?;
        let now = (inputs.state(), inputs.get(ir::POSES_DONE));
        if now.0 != shown.0 {
            writeln!(
                out,
                "job: {} (result code {})",
                state_name(now.0),
                inputs.result_code()
            )
            .map_err(err)?;
        }
        if now.1 != shown.1 {
            writeln!(out, "  poses {}/{}", now.1, inputs.get(ir::POSES_PLANNED)).map_err(err)?;
        }
        shown = now;
        match inputs.state() {
            s if s == JobState::WaitingForJig.code() => {
                let p = cell
                    .next_placement()
                    .ok_or_else(|| err("no further jig placement in the simulated cell"))?;
                writeln!(
                    out,
                    "PLC: jig moved to placement {}",
                    cell.world.truth.placements[p].name
                )
                .map_err(err)?;
                plc.command(JobCommand::JigMoved, None, COMMAND_LIMIT)
                    .await
                    .map_err(err)?;
            }
            s if s == JobState::Deciding.code() => break inputs,
            s if s == JobState::Error.code() || s == JobState::Aborted.code() => {
                return Err(err(format!(
                    "the campaign stopped: {} (result code {})",
                    state_name(s),
                    inputs.result_code()
                )));
            }
            _ => tokio::time::sleep(plc.poll).await,
        }
    };
    let campaign_s = campaign_started.elapsed().as_secs_f64();
    let campaign = inputs.job_id();
    let verdict = if inputs.result_code() == ResultCode::ResultPass.code() {
        "pass"
    } else {
        "fail"
    };
    let accepted = if verdict == "pass" {
        plc.command(JobCommand::Accept, None, COMMAND_LIMIT)
            .await
            .map_err(err)?
    } else {
        // A failing result is refused over Modbus: forcing it is for a person.
        writeln!(
            out,
            "accept refused over Modbus (the result fails its verdict); accepting with --force at the operator port"
        )
        .map_err(err)?;
        let mut control = crate::daemon::operator::OperatorClient::connect(operator)
            .await
            .map_err(err)?;
        control
            .call(crate::daemon::api::Command::Accept { force: true })
            .await
            .map_err(err)?;
        plc.read().await.map_err(err)?
    };
    let sensor = accepted
        .t_flange_sensor()
        .ok_or_else(|| err("the register map shows no result"))?;
    writeln!(
        out,
        "PLC: job {} {}, result of {}, calibration {}",
        accepted.job_id(),
        state_name(accepted.state()),
        accepted.result_job_id(),
        accepted.calibration_id()
    )
    .map_err(err)?;
    Ok(Finished {
        result: serde_json::json!({"campaign": campaign, "verdict": verdict}),
        accepted: serde_json::json!({"calibration": accepted.calibration_id()}),
        sensor,
        campaign_s,
        verify: None,
    })
}
