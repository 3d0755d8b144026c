//! `scpcal serve` and `scpcal check-config`: the daemon's entry points.

use super::{EXIT_CONFIG, EXIT_FAILURE};
use crate::daemon::config;
use crate::daemon::service::{self, ServeError};
use std::io::Write;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// The configuration file (see config/scpcal.toml).
    #[arg(long)]
    pub config: PathBuf,
}

#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum DaemonCliError {
    #[error(transparent)]
    Serve(#[from] ServeError),
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    #[error("{0}")]
    Runtime(std::io::Error),
}

impl DaemonCliError {
    pub fn exit_code(&self) -> u8 {
        match self {
            DaemonCliError::Serve(e) if e.is_configuration() => EXIT_CONFIG,
            DaemonCliError::Config(_) => EXIT_CONFIG,
            _ => EXIT_FAILURE,
        }
    }
}

pub fn serve(args: &ServeArgs) -> Result<(), DaemonCliError> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(DaemonCliError::Runtime)?;
    runtime.block_on(service::serve(&args.config))?;
    Ok(())
}

/// Loads and validates the file, touching nothing else.
pub fn check_config(args: &CheckConfigArgs, out: &mut dyn Write) -> Result<(), DaemonCliError> {
    let s = config::load(&args.file)?;
    let poses: usize = s
        .campaigns
        .values()
        .flat_map(|c| c.iter())
        .map(|p| match &p.poses {
            config::PoseSource::Explicit(v) => v.len(),
            config::PoseSource::Generated(g) => g.count,
        })
        .sum();
    let _ = writeln!(
        out,
        "{}: ok ({} joints, {} campaigns, {} poses, state directory {})",
        args.file.display(),
        s.robot_nominal.joint_count(),
        s.campaigns.len(),
        poses,
        s.state_dir.display()
    );
    if let crate::devices::robot::LinkConfig::SimpleMessage(link) = &s.links.robot.link {
        let file = args.file.display().to_string();
        explain_simple_message(link, &s, out).map_err(|message| {
            DaemonCliError::Config(config::ConfigError::Invalid {
                file,
                line: 0,
                field: "links.robot".into(),
                message,
            })
        })?;
    }
    if let crate::devices::robot::LinkConfig::Ur(ur) = &s.links.robot.link {
        let _ = writeln!(out, "{}", ur_limits_note(ur));
    }
    Ok(())
}

/// What the controller must run for a simple_message link, and the checks that need the
/// motion limits (a Fanuc speed register above the cap is refused here, not at start).
fn explain_simple_message(
    link: &crate::devices::robot::simple_message::SimpleMessageLink,
    s: &config::Settings,
    out: &mut dyn Write,
) -> Result<(), String> {
    let limits = crate::devices::robot::MotionLimits {
        joint_min_deg: s.limits.joint_min_deg.clone(),
        joint_max_deg: s.limits.joint_max_deg.clone(),
        max_speed_pct: s.limits.max_speed_pct,
    };
    crate::devices::robot::AnyRobot::from_config(&s.links.robot, limits)
        .map_err(|e| e.to_string())?;
    let sm = link.validate().map_err(|e| e.to_string())?;
    let _ = writeln!(
        out,
        "robot link: simple-message profile {} (motion {}, state {}, {:?}-endian, {}-byte reals)\ncontroller must run: {}",
        sm.profile.name(),
        sm.motion_address,
        sm.state_address,
        sm.format.byte_order,
        u8::from(sm.format.real_bytes),
        sm.profile.controller_requirements()
    );
    Ok(())
}

/// What an integrator must know about the UR path before commissioning (`protocol/ur.md`).
pub fn ur_limits_note(ur: &crate::devices::robot::UrLinkConfig) -> String {
    format!(
        "robot link: Universal Robots at {} (RTDE {}, URScript on {}, {} Hz). Limits of this path: \
         an e-Series controller in local control ignores programs from the network (switch the \
         pendant to remote control); the secondary interface acknowledges nothing, so a move \
         counts as accepted only when RTDE shows its program running within {} ms, else it is \
         reported unconfirmed and never re-sent; any program running on the controller is \
         replaced by the next move or stop.",
        ur.host, ur.rtde_port, ur.script_port, ur.frequency_hz, ur.accept_timeout_ms
    )
}
