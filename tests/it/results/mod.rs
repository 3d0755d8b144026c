//! What a campaign produces: the dataset format, the solve report, `scpcal export`, and
//! verification of an accepted calibration.

pub mod dataset_doc;
pub mod export;
pub mod export_kuka;
pub mod solve_report_doc;
pub mod verify;
pub mod verify_scheduled;
