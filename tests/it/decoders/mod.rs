//! Every decoder against hostile input: arbitrary bytes, near misses of the documented
//! examples (bit flips, truncations, splices, extreme numbers), and huge declared lengths.
//! The invariants live in [`checks`], shared with the cargo-fuzz targets in `fuzz/`; this
//! module is how CI runs them (stable, seeded, a few hundred cases each), and it also replays
//! the fuzz seed corpora (`fuzz/seeds/<target>/`) and any saved crash (`fuzz/regressions/`).

pub mod checks;
pub mod examples;
mod lengths;
mod mutations;
mod seeds;

use bytes::{BufMut, BytesMut};
use proptest::prelude::*;
use scpcal::devices::robot::codec::{encode_line, HostCodec, MAX_LINE_LEN};
use scpcal::devices::sensor::codec::{crc32, Message, SensorCodec, MAX_FRAME_LEN, VERSION};
use std::path::{Path, PathBuf};
use tokio_util::codec::{Decoder, Encoder};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn read_doc(path: &str) -> String {
    std::fs::read_to_string(Path::new(ROOT).join(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The contents of every fenced block whose info string starts with `tag`.
fn fenced(markdown: &str, tag: &str) -> Vec<String> {
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in markdown.lines() {
        let fence = line.trim_start().strip_prefix("```");
        match (&mut current, fence) {
            (None, Some(info)) if info.trim().starts_with(tag) && !info.trim().is_empty() => {
                current = Some(String::new())
            }
            (Some(block), Some(_)) => {
                blocks.push(std::mem::take(block));
                current = None;
            }
            (Some(block), None) => {
                block.push_str(line);
                block.push('\n');
            }
            (None, _) => {}
        }
    }
    blocks
}

/// Lines of the transcripts in a protocol document, without their `> ` / `< ` marks.
fn transcript(doc: &str, direction: &str) -> Vec<Vec<u8>> {
    fenced(doc, "transcript")
        .iter()
        .flat_map(|b| b.lines().map(str::to_owned).collect::<Vec<_>>())
        .filter_map(|l| l.strip_prefix(direction).map(|l| l.as_bytes().to_vec()))
        .collect()
}
