//! Device links: the adapters between the pure core and the cell's hardware. Each speaks a
//! documented protocol (`protocol/*.md`) over TCP or a serial line, with timeouts everywhere.
// pub mod robot;
pub mod sensor;
