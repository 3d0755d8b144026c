//! Where `scpcal ctl` writes: blocks of text, JSON lines, and the one progress line.

use super::CtlError;
use std::io::{self, Write};

/// Where `ctl` writes: on a terminal the progress line is redrawn in place, elsewhere each new
/// progress line is printed once.
#[derive(Debug)]
pub struct Output<W> {
    writer: W,
    live: bool,
    /// The progress line is on screen without its newline.
    open_line: bool,
    last_progress: String,
}

impl<W: Write> Output<W> {
    pub fn new(writer: W, live: bool) -> Self {
        Output {
            writer,
            live,
            open_line: false,
            last_progress: String::new(),
        }
    }

    pub fn into_inner(self) -> W {
        self.writer
    }

    fn io(result: io::Result<()>) -> Result<(), CtlError> {
        result.map_err(CtlError::Output)
    }

    /// A block of text (ending with a newline added if missing).
    pub fn print(&mut self, text: &str) -> Result<(), CtlError> {
        self.clear_line()?;
        let newline = if text.ends_with('\n') { "" } else { "\n" };
        Self::io(write!(self.writer, "{text}{newline}"))?;
        Self::io(self.writer.flush())
    }

    pub(super) fn json<T: serde::Serialize>(&mut self, value: &T) -> Result<(), CtlError> {
        let text = serde_json::to_string(value).map_err(|e| CtlError::Output(e.into()))?;
        self.print(&text)
    }

    pub(super) fn raw(&mut self, line: &[u8]) -> Result<(), CtlError> {
        Self::io(self.writer.write_all(line))?;
        Self::io(self.writer.flush())
    }

    pub(super) fn notice(&mut self, text: &str) -> Result<(), CtlError> {
        self.print(text)?;
        // The notice pushed the progress line away: draw it again next time even if unchanged.
        self.last_progress.clear();
        Ok(())
    }

    pub(super) fn progress(&mut self, line: &str) -> Result<(), CtlError> {
        if line == self.last_progress {
            return Ok(());
        }
        self.last_progress = line.to_owned();
        if self.live {
            Self::io(write!(self.writer, "\r\x1b[K{line}"))?;
            self.open_line = true;
        } else {
            Self::io(writeln!(self.writer, "{line}"))?;
        }
        Self::io(self.writer.flush())
    }

    fn clear_line(&mut self) -> Result<(), CtlError> {
        if self.open_line {
            Self::io(write!(self.writer, "\r\x1b[K"))?;
            self.open_line = false;
        }
        Ok(())
    }

    pub(super) fn finish(&mut self) -> Result<(), CtlError> {
        if self.open_line {
            Self::io(writeln!(self.writer))?;
            self.open_line = false;
        }
        Self::io(self.writer.flush())
    }
}
