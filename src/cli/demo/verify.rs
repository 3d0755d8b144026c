//! `scpcal demo --bump-sensor`: after the accepted campaign, knock the simulated sensor on
//! the flange (the mock cell's `bump-sensor`), run `verify` over the operator port as an
//! operator would, and end with its verdict and the estimated SCP change.

use super::outcome::{err, BumpVerified, DemoError};
use crate::core::pose::Pose6;
use crate::daemon::api::{Command, Reply};
use crate::daemon::operator::OperatorClient;
use crate::mock::cell::MockCell;
use std::io::Write;

/// `DX,DY,DZ,DRX,DRY,DRZ`: six finite numbers, mm and degrees.
pub fn parse_bump(text: &str) -> Result<Pose6, String> {
    let v: Vec<f64> = text
        .split(',')
        .map(|w| {
            w.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{w}` is not a number"))
        })
        .collect::<Result<_, _>>()?;
    let c: [f64; 6] = v.try_into().map_err(|v: Vec<f64>| {
        format!("six numbers DX,DY,DZ,DRX,DRY,DRZ expected, got {}", v.len())
    })?;
    Ok(crate::core::verify::pose6(c))
}

/// Bumps the simulated sensor, then runs `verify`.
pub async fn bump_and_verify(
    cell: &MockCell,
    addr: &str,
    bump: &Pose6,
    out: &mut dyn Write,
) -> Result<BumpVerified, DemoError> {
    cell.mount.bump(bump);
    writeln!(
        out,
        "operator: the sensor was knocked by x {} y {} z {} mm, rx {} ry {} rz {} deg; verify",
        bump.x, bump.y, bump.z, bump.rx, bump.ry, bump.rz
    )
    .map_err(err)?;
    let mut control = OperatorClient::connect(addr).await.map_err(err)?;
    let started = std::time::Instant::now();
    let reply = control.call(Command::Verify).await.map_err(err)?;
    let verify_s = started.elapsed().as_secs_f64();
    let typed = match Reply::from_wire(&Command::Verify, reply.clone()).map_err(err)? {
        Reply::Verified(v) => v,
        other => return Err(err(format!("verify answered {other:?}"))),
    };
    Ok(BumpVerified {
        bump: *bump,
        reply,
        typed,
        verify_s,
    })
}

/// The `--json` document with `verify`, `bump_sensor` and `verify_s` added.
pub fn with_verify_members(
    mut summary: serde_json::Value,
    verify: Option<&BumpVerified>,
) -> serde_json::Value {
    if let (Some(v), Some(o)) = (verify, summary.as_object_mut()) {
        o.insert("bump_sensor".into(), serde_json::json!(v.bump));
        o.insert("verify".into(), v.reply.clone());
        o.insert("verify_s".into(), serde_json::json!(v.verify_s));
    }
    summary
}

/// The verification's lines; the last two are the verdict and the estimated change.
pub fn print_text(v: &BumpVerified, campaign_s: f64, out: &mut dyn Write) -> Result<(), DemoError> {
    let t = &v.typed;
    writeln!(
        out,
        "verify: {} poses in {:.1} s (the campaign: {:.1} s); jig-origin spread {:.3} mm (threshold {} mm)",
        t.poses, v.verify_s, campaign_s, t.max_deviation_mm, t.threshold_mm
    )
    .map_err(err)?;
    match &t.test {
        Some(test) => {
            writeln!(
                out,
                "verify verdict: {} (statistic {:.2}, critical {:.2}, p = {:.3e})",
                test.verdict.name(),
                test.statistic,
                test.critical_value,
                test.p_value
            )
            .map_err(err)?;
            writeln!(
                out,
                "estimated change: {}",
                crate::cli::ctl::print_verify::change_line(test)
            )
            .map_err(err)
        }
        None => writeln!(
            out,
            "verify verdict: none ({})",
            t.test_error.as_deref().unwrap_or("no test")
        )
        .map_err(err),
    }
}
