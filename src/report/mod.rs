//! Reports of a solve at the edge (mm and degrees): the ML estimator's sections of the text and
//! `--json` report ([`ml`]) and the picture of `--report FILE.svg` ([`svg`]). Pure formatting:
//! nothing here reads or writes files.
pub mod ml;
pub mod svg;
