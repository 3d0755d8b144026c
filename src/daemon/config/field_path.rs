//! Where in the file a problem is: the field path (`campaigns.default.placements[1].poses[3]`)
//! that validation errors carry, turned into a line by [`super::load`].

use std::fmt;

/// One step of a path into the file: a key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PathSeg {
    Key(String),
    Index(usize),
}

pub(super) fn key(s: &str) -> PathSeg {
    PathSeg::Key(s.to_string())
}

/// A field path such as `campaigns.default.placements[1].poses[3]`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct FieldPath(pub Vec<PathSeg>);

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, s) in self.0.iter().enumerate() {
            match s {
                PathSeg::Key(k) if i == 0 => write!(f, "{k}")?,
                PathSeg::Key(k) => write!(f, ".{k}")?,
                PathSeg::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

impl FieldPath {
    pub(super) fn at(items: &[PathSeg]) -> Self {
        FieldPath(items.to_vec())
    }
}

/// A validation problem: where, and what is wrong.
pub type Problem = (FieldPath, String);

pub(super) fn finite(path: &[PathSeg], what: &str, v: f64) -> Result<(), Problem> {
    if v.is_finite() {
        Ok(())
    } else {
        Err((
            FieldPath::at(path),
            format!("{what} must be a finite number"),
        ))
    }
}
