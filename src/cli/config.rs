//! `scpcal config --defaults`: the full, commented reference configuration
//! (`config/reference.toml`), every key with its default. The text is compiled in, so the
//! binary always prints the reference of its own version.

use super::EXIT_FAILURE;
use std::io::Write;

/// The reference configuration, as shipped in the repository.
pub const REFERENCE: &str = include_str!("../../config/reference.toml");

#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// Print the reference configuration: every key, its meaning and its default.
    #[arg(long, required = true)]
    pub defaults: bool,
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigCliError {
    #[error("writing the reference configuration: {0}")]
    Output(#[from] std::io::Error),
}

impl ConfigCliError {
    pub fn exit_code(&self) -> u8 {
        EXIT_FAILURE
    }
}

pub fn run(_args: &ConfigArgs, out: &mut dyn Write) -> Result<(), ConfigCliError> {
    out.write_all(REFERENCE.as_bytes())?;
    Ok(())
}
