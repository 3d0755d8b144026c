//! The operator interface: a TCP port speaking newline-delimited JSON (`protocol/operator.md`)
//! in front of the campaign engine's [`EngineHandle`](crate::daemon::handle::EngineHandle).
//!
//! - [`settings`]: the `[operator]` configuration section, raw and validated (the loopback and
//!   token rules are checked here).
//! - [`token`]: the operator token: private file, constant-time comparison.
//! - [`lines`]: capped newline framing for both ends.
//! - [`protocol`]: requests, replies, stream lines and the request parser.
//! - [`server`]: the listener, connection limit, per-connection handler and subscriptions.
//! - [`client`]: [`OperatorClient`], the other end (used by `scpcal ctl` and the demo).
pub mod client;
pub mod lines;
pub mod protocol;
pub mod server;
pub mod settings;
pub mod token;

pub use client::{ClientError, OperatorClient, Subscription};
pub use server::{bind, serve, ServeError};
pub use settings::{OperatorConfig, OperatorConfigError, OperatorSettings, DEFAULT_PORT};
pub use token::{Token, TokenError};
