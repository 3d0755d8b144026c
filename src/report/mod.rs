//! Reports of a solve at the edge (mm and degrees): the ML estimator's sections of the text and
//! `--json` report ([`ml`]) and the picture of `--report FILE.svg` ([`svg`]), and the
//! verdict against the `[acceptance]` criteria ([`verdict`]); [`solve_figure`] draws a stored
//! report; [`trend_svg`] draws the trend of a calibration's stored verifications; [`utc`]
//! writes dates. Pure formatting:
//! nothing here reads or writes files.
pub mod ml;
pub mod solve_figure;
pub mod svg;
pub mod trend_svg;
pub mod utc;
pub mod verdict;
