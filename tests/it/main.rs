//! The one integration-test binary; each module covers one area.
mod dataset_doc;
mod solve_cli;
