//! `scpcal demo --via opcua` (feature `opcua`): the demo campaign driven as a PLC or MES
//! drives it over OPC UA (`protocol/opcua.md`): connect as the cell's user, `Start`, watch
//! `Scpcal.Job.State`, move the jig when the job asks and call `JigMoved`, `Accept`, read the
//! result's key figures.
//!
//! Poses are `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`), mm and degrees.

use super::outcome::{err, DemoError, Finished};
use crate::core::pose::Pose6;
use crate::daemon::plc::opcua::client::{as_text, JobSession, UaVariant};
use crate::mock::cell::MockCell;
use std::io::Write;
use std::path::Path;
use std::time::Duration;

/// The demo's one user (its users file lives in the demo's own state directory).
pub(super) const USER: &str = "demo-plc";
pub(super) const PASSWORD: &str = "demo-password-on-loopback";

/// How often the PLC reads the state (a PLC cycle).
const CYCLE: Duration = Duration::from_millis(20);

/// Writes the users file, mode 0600.
pub(super) fn users_file(dir: &Path) -> Result<std::path::PathBuf, DemoError> {
    let path = dir.join("opcua-users");
    std::fs::write(&path, format!("{USER}:{PASSWORD}\n")).map_err(err)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).map_err(err)?;
    }
    Ok(path)
}

fn number(v: &UaVariant) -> f64 {
    match v {
        UaVariant::Double(x) => *x,
        UaVariant::UInt16(n) => f64::from(*n),
        UaVariant::UInt32(n) => f64::from(*n),
        UaVariant::Int32(n) => f64::from(*n),
        _ => f64::NAN,
    }
}

/// Acts as the PLC; the operator port only for what a PLC must not do (accepting a result
/// that fails its verdict, `--force`).
pub(super) async fn drive(
    cell: &MockCell,
    url: &str,
    pki: &Path,
    operator: &str,
    out: &mut dyn Write,
) -> Result<Finished, DemoError> {
    writeln!(out, "PLC: OPC UA {url} as user {USER}").map_err(err)?;
    let campaign_started = std::time::Instant::now();
    let plc = JobSession::connect(url, Some((USER, PASSWORD)), pki)
        .await
        .map_err(err)?;
    let started = plc
        .call("Scpcal.Start", vec![UaVariant::from("")])
        .await
        .map_err(err)?;
    let job = started.first().and_then(as_text).unwrap_or("").to_string();
    writeln!(out, "started campaign {job}").map_err(err)?;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(300);
    let mut shown = (String::new(), f64::NAN);
    let result_code = loop {
        if tokio::time::Instant::now() > deadline {
            return Err(err("the campaign did not finish within 300 s"));
        }
        let v = plc
            .read(&[
                "Scpcal.Job.State",
                "Scpcal.Job.ResultCode",
                "Scpcal.Job.PosesDone",
                "Scpcal.Job.PosesPlanned",
            ])
            .await
            .map_err(err)?;
        let state = as_text(&v[0]).unwrap_or("").to_string();
        let code = number(&v[1]);
        if state != shown.0 {
            writeln!(out, "job: {state} (result code {code})").map_err(err)?;
        }
        let poses = number(&v[2]);
        if poses != shown.1 {
            writeln!(out, "  poses {poses}/{}", number(&v[3])).map_err(err)?;
        }
        shown = (state.clone(), poses);
        match state.as_str() {
            "waiting_for_jig" => {
                let p = cell
                    .next_placement()
                    .ok_or_else(|| err("no further jig placement in the simulated cell"))?;
                writeln!(
                    out,
                    "PLC: jig moved to placement {}",
                    cell.world.truth.placements[p].name
                )
                .map_err(err)?;
                plc.call("Scpcal.JigMoved", vec![]).await.map_err(err)?;
            }
            "deciding" => break code,
            "error" | "aborted" => {
                let reason = plc
                    .read_string("Scpcal.Job.Reason")
                    .await
                    .unwrap_or_default();
                return Err(err(format!(
                    "the campaign stopped: {state} (result code {code}): {reason}"
                )));
            }
            _ => tokio::time::sleep(CYCLE).await,
        }
    };
    let campaign_s = campaign_started.elapsed().as_secs_f64();
    let verdict = if result_code == 10.0 { "pass" } else { "fail" };
    if verdict == "pass" {
        plc.call("Scpcal.Accept", vec![]).await.map_err(err)?;
    } else {
        // A failing result is refused over OPC UA: forcing it is for a person.
        writeln!(
            out,
            "accept refused over OPC UA (the result fails its verdict); accepting with --force at the operator port"
        )
        .map_err(err)?;
        let mut control = crate::daemon::operator::OperatorClient::connect(operator)
            .await
            .map_err(err)?;
        control
            .call(crate::daemon::api::Command::Accept { force: true })
            .await
            .map_err(err)?;
    }
    // The variables follow the engine's published status: a cycle or two after the answer.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(30);
    while plc.read_string("Scpcal.Job.State").await.map_err(err)? != "done" {
        if tokio::time::Instant::now() > deadline {
            return Err(err(
                "the job did not show done within 30 s of the acceptance",
            ));
        }
        tokio::time::sleep(CYCLE).await;
    }
    let ids = [
        "Scpcal.Result.X",
        "Scpcal.Result.Y",
        "Scpcal.Result.Z",
        "Scpcal.Result.Rx",
        "Scpcal.Result.Ry",
        "Scpcal.Result.Rz",
    ];
    let v = plc.read(&ids).await.map_err(err)?;
    let sensor = Pose6 {
        x: number(&v[0]),
        y: number(&v[1]),
        z: number(&v[2]),
        rx: number(&v[3]),
        ry: number(&v[4]),
        rz: number(&v[5]),
    };
    if [sensor.x, sensor.y, sensor.z].iter().any(|x| x.is_nan()) {
        return Err(err("the address space shows no result"));
    }
    let calibration = plc
        .read_string("Scpcal.Calibration.Id")
        .await
        .map_err(err)?;
    let state = plc.read_string("Scpcal.Job.State").await.map_err(err)?;
    let result_of = plc
        .read_string("Scpcal.Result.Campaign")
        .await
        .map_err(err)?;
    writeln!(
        out,
        "PLC: job {job} {state}, result of {result_of}, calibration {calibration}"
    )
    .map_err(err)?;
    plc.close().await;
    Ok(Finished {
        result: serde_json::json!({"campaign": job, "verdict": verdict}),
        accepted: serde_json::json!({"calibration": calibration}),
        sensor,
        campaign_s,
        verify: None,
    })
}
