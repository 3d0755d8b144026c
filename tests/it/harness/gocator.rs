//! A mock cell whose sensor is a mock LMI Gocator (`protocol/gocator.md`), and a daemon whose
//! sensor link speaks the Gocator Protocol to it, as `scpcal demo --sensor gocator` wires them:
//! for the campaign-level Gocator tests (`tests/it/gocator/`).

use super::daemon::{config, start_cell, Daemon, RobotLink};
use scpcal::cli::gocator_peer::{point_link_at, standoff_mm};
use scpcal::mock::cell::{MockCell, MockCellConfig};
use scpcal::mock::gocator::{MockGocator, MockGocatorConfig};

/// The cell (3000 deg/s over TCP), a mock Gocator rendering what its sensor sees (the cell's
/// profile style and seed, the rest as `adjust` leaves it), a fresh state directory (keep it
/// bound) and a daemon on the test configuration with the sensor link pointed at the Gocator.
pub async fn gocator_cell_and_daemon(
    adjust: impl FnOnce(&mut MockGocatorConfig),
) -> (MockCell, MockGocator, tempfile::TempDir, Daemon) {
    let cell = start_cell(3000.0, false).await;
    let cell_config = MockCellConfig::default();
    let mut mock_config = MockGocatorConfig {
        style: cell_config.sensor.style.clone(),
        seed: cell_config.sensor.seed,
        ..MockGocatorConfig::default()
    };
    adjust(&mut mock_config);
    let gocator = MockGocator::spawn(cell.crossing_source(), mock_config)
        .await
        .expect("the mock Gocator starts");
    let dir = tempfile::tempdir().unwrap();
    let mut raw = config(&cell, dir.path(), RobotLink::Tcp);
    point_link_at(&gocator, standoff_mm(&cell_config), &mut raw.links.sensor);
    let daemon = Daemon::start(raw).await;
    (cell, gocator, dir, daemon)
}
