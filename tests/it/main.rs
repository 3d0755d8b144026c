//! The one integration-test binary. One folder per area (docs/architecture.md, "Tests", says
//! which); `harness/` is the one set of shared helpers.
mod harness;
mod house;
mod decoders;
mod operator;
mod daemon;
mod robot;
mod ur;
mod kuka;
mod sensor;
mod gocator;
mod plc;
mod identify;
mod results;

// The old root paths, until the tests name the folders (next commit).
#[allow(unused_imports)]
use harness::daemon as daemon_harness;
#[allow(unused_imports)]
use harness::live as live_daemon;
#[allow(unused_imports)]
use plc::modbus;
