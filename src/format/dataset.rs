//! The dataset file (`protocol/dataset.md`): everything one identification needs, as JSON, in
//! millimetres and degrees, so a solve can be replayed on another machine.
//!
//! Reading goes through three stages so every refusal names the offending field:
//! 1. size and UTF-8 checks on the raw bytes, then the `format` tag alone (a file of another
//!    format gets "wrong format", not a confusing complaint about some field inside it);
//! 2. the serde edge types ([`DatasetFile`] and friends, `deny_unknown_fields` everywhere so
//!    typos surface) through `serde_path_to_error`, so type errors carry their path
//!    (`samples[3].points.Bp: invalid length 3, expected [y, z]`);
//! 3. a validation pass for what serde cannot express (finite numbers, joint counts, unique ids,
//!    size caps), with the same kind of path.
//!
//! Only then is the file converted to the core's [`CalibrationData`] (radians); the optional
//! per-sample extras that the core does not use travel alongside in [`DatasetExtras`].

//!
//! The module's concerns, one per file: `edge` (the serde edge types and the fixed-length
//! sequence visitor), `validate` (stages 1 to 3), `convert` (edge form to core units and
//! back); this file holds the limits, the error and the [`Dataset`] that joins them.

mod convert;
mod edge;
mod validate;

pub use edge::*;
pub(crate) use validate::check_sample;

use crate::core::data::CalibrationData;
use crate::core::identify::prior::PriorOptions;
use validate::check_size;

/// The value of the `format` field of every dataset this version reads and writes.
pub const FORMAT_TAG: &str = "scpcal.dataset/1";
/// Largest dataset accepted, in bytes (a 1000-sample dataset with raw profiles is a few MB).
pub const MAX_DATASET_BYTES: usize = 64 << 20;
/// Most samples in one dataset.
pub const MAX_SAMPLES: usize = 100_000;
/// Most joints in one robot.
pub const MAX_JOINTS: usize = 32;
/// Longest sample id or placement name, in characters.
pub const MAX_NAME_CHARS: usize = 64;
/// Most points in one stored raw profile.
pub const MAX_RAW_PROFILE_POINTS: usize = 16_384;
/// The range of a stored sensor temperature, °C: wider than any sensor works in, narrow
/// enough that centidegrees or kelvin written by mistake are refused.
pub const MIN_TEMPERATURE_C: f64 = -100.0;
pub const MAX_TEMPERATURE_C: f64 = 200.0;

/// Why a dataset was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DatasetError {
    #[error("dataset is {len} bytes, larger than the {max}-byte limit")]
    TooLarge { len: usize, max: usize },
    #[error("dataset is not UTF-8 text: invalid byte at offset {offset}")]
    NotUtf8 { offset: usize },
    /// Not JSON. `path` is the field being read when the parser gave up, if known.
    #[error(
        "not valid JSON: {message}{} (line {line}, column {column})",
        at_path(path)
    )]
    Syntax {
        message: String,
        path: Option<String>,
        line: usize,
        column: usize,
    },
    #[error("truncated: the JSON ends early (line {line}, column {column})")]
    Truncated { line: usize, column: usize },
    /// A field is missing, has the wrong type or an invalid value. `path` is the field's
    /// path (`samples[3].points.Bp`, or `dataset` for the top level).
    #[error("{path}: {message}")]
    Field { path: String, message: String },
}

fn at_path(path: &Option<String>) -> String {
    path.as_ref()
        .map(|p| format!(" at {p}"))
        .unwrap_or_default()
}

impl DatasetError {
    pub(crate) fn field(path: impl Into<String>, message: impl Into<String>) -> Self {
        DatasetError::Field {
            path: path.into(),
            message: message.into(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The dataset in core units.
// ---------------------------------------------------------------------------------------------

/// Dataset-level extras the core type has no place for.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DatasetExtras {
    pub noise: Option<NoiseFigures>,
    /// The priors of a MAP identification (`priors` in the file).
    pub priors: Option<PriorOptions>,
    /// One entry per sample of [`Dataset::data`], same order (missing entries mean "none").
    pub samples: Vec<SampleExtras>,
}

/// A read dataset: the core's view plus the extras, so a read-write round trip keeps them.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub data: CalibrationData,
    pub extras: DatasetExtras,
}

impl Dataset {
    /// A dataset without extras.
    pub fn new(data: CalibrationData) -> Self {
        Dataset {
            data,
            extras: DatasetExtras::default(),
        }
    }

    /// Reads a dataset from raw bytes (e.g. a file's content): size cap, UTF-8, then
    /// [`Dataset::from_json_str`].
    pub fn from_json_bytes(bytes: &[u8]) -> Result<Self, DatasetError> {
        check_size(bytes.len())?;
        let text = std::str::from_utf8(bytes).map_err(|e| DatasetError::NotUtf8 {
            offset: e.valid_up_to(),
        })?;
        Self::from_json_str(text)
    }

    /// Reads and validates a dataset.
    pub fn from_json_str(text: &str) -> Result<Self, DatasetError> {
        DatasetFile::parse(text)?.into_dataset()
    }

    /// Writes the dataset as pretty JSON. Refuses data that the reader would refuse (a
    /// non-finite number, say), so every file written can be read back.
    pub fn to_json_string(&self) -> Result<String, DatasetError> {
        let file = DatasetFile::from_dataset(self);
        file.validate()?;
        serde_json::to_string_pretty(&file)
            .map_err(|e| DatasetError::field("dataset", e.to_string()))
    }
}

/// Writes calibration data without extras (see [`Dataset::to_json_string`]).
pub fn to_json_string(data: &CalibrationData) -> Result<String, DatasetError> {
    Dataset::new(data.clone()).to_json_string()
}

#[cfg(test)]
mod tests;
