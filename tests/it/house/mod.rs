//! Checks on the repository as a whole: the layering of `src/`, the Rust version, the
//! configuration reference, man page and version, the README's walkthrough, the mock cell's
//! document.

pub mod config_reference;
pub mod layering;
pub mod man_and_version;
pub mod mock_cell_config_doc;
pub mod mock_cell_doc;
pub mod mock_cell_peers;
pub mod msrv;
pub mod walkthrough;
