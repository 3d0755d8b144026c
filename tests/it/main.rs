//! The one integration-test binary. One folder per area (docs/architecture.md, "Tests", says
//! which); `harness/` is the one set of shared helpers.
mod daemon;
mod decoders;
mod gocator;
mod harness;
mod house;
mod identify;
mod kuka;
mod operator;
mod plc;
mod results;
mod robot;
mod sensor;
mod ur;
