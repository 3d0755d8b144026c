//! The one harness: a mock cell on real sockets, a daemon pointed at it (in this process or as
//! a child process), an operator client, the event stream, and what a campaign left on disk.
//! Every test that runs a daemon takes these; a helper two areas need lives here, not copied.

pub mod campaign;
pub mod child;
pub mod daemon;
pub mod fake_engine;
pub mod gocator;
pub mod live;
pub mod raw;
pub mod sensor;

pub use campaign::full_campaign;
pub use child::*;
pub use daemon::*;
pub use gocator::gocator_cell_and_daemon;
