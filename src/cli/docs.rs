//! `scpcal completions SHELL` and `scpcal man`: shell completions and the man page, generated
//! from the same clap definitions the binary parses with (so they cannot drift). The README's
//! service steps install them.

use super::{Cli, EXIT_FAILURE};
use clap::CommandFactory;
use std::io::Write;

/// The version `--version` prints: the package version and the git commit it was built from.
pub const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("SCPCAL_GIT_COMMIT"),
    ")"
);

#[derive(Debug, Clone, clap::Args)]
pub struct CompletionsArgs {
    /// The shell to complete for.
    #[arg(value_enum)]
    pub shell: clap_complete::Shell,
}

#[derive(Debug, Clone, clap::Args)]
pub struct ManArgs {}

#[derive(Debug, thiserror::Error)]
pub enum DocsError {
    #[error("writing: {0}")]
    Output(#[from] std::io::Error),
}

impl DocsError {
    pub fn exit_code(&self) -> u8 {
        EXIT_FAILURE
    }
}

/// Writes the completion script for `args.shell`.
pub fn completions(args: &CompletionsArgs, out: &mut dyn Write) -> Result<(), DocsError> {
    let mut buffer = Vec::new();
    clap_complete::generate(args.shell, &mut Cli::command(), "scpcal", &mut buffer);
    out.write_all(&buffer)?;
    Ok(())
}

/// Writes the man page `scpcal(1)` (roff): synopsis, options and the list of subcommands.
pub fn man(_args: &ManArgs, out: &mut dyn Write) -> Result<(), DocsError> {
    let mut buffer = Vec::new();
    clap_mangen::Man::new(Cli::command()).render(&mut buffer)?;
    out.write_all(&buffer)?;
    Ok(())
}
