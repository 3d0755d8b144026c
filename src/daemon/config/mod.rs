//! The daemon's configuration file (`config/scpcal.toml` is the documented example).
//!
//! Two stages, as ripgrep does it: [`RawConfig`] mirrors the file exactly (serde, unknown keys
//! refused), then [`Settings::from_raw`] checks everything that involves more than one field and
//! builds the typed settings the daemon runs on. Every error names the file, the line and the
//! field (`scpcal.toml:42: campaigns.default.placements[1].poses[3]: joint 5 = 200° is outside
//! its limits [-120, 120]`).
//!
//! - [`raw`]: the schema of every section but the campaigns, as written.
//! - [`raw_campaign`]: the `[campaigns.<name>]` tables as written.
//! - [`raw_verify`]: `[verify]`: the test's figures and the scheduled checks.
//! - [`settings`]: the validated settings ([`Settings`]) and a placement's pose source.
//! - [`validate`]: stage two, the cross-field checks per section ([`Settings::from_raw`]).
//! - [`campaigns`]: the checks of the campaign tables.
//! - [`field_path`]: where a problem is in the file.
//! - [`load`]: reading a file and turning every refusal into a [`ConfigError`] with its line.

pub mod campaigns;
pub mod field_path;
pub mod load;
pub mod raw;
pub mod raw_campaign;
pub mod raw_verify;
pub mod settings;
#[cfg(test)]
mod tests;
pub mod validate;

/// Which estimator the campaign's identification uses (the same type as `scpcal solve
/// --method`).
pub use crate::solve::{KinematicsMode, Method};

pub use field_path::{FieldPath, PathSeg};
pub use load::{load, load_text, parse, ConfigError};
pub use raw::{
    CampaignDefaults, NoiseFigures, RawConfig, RawEstimator, RawJig, RawLinks, RawRobot, RawSensor,
    RawState,
};
pub use raw_campaign::{MovedJoints, RawCampaign, RawGenerate, RawPlacement, WholeArm};
pub use raw_verify::{RawVerify, VerifySchedule};
pub use settings::{GenerateSettings, PlacementSettings, PoseSource, Settings};
