//! [`AnyWire`]: the robot wire a configuration names, whichever protocol it speaks, and
//! [`AnyRobot`], that wire behind the one guard.
//!
//! [`RobotWire`] returns `impl Future`, so it is not object-safe; the daemon holds one concrete
//! type and this enum dispatches to the protocol's wire. Each protocol adds one variant here,
//! one arm in [`AnyWire::from_config`], and nothing else in the layers above.
//!
//! The per-protocol clients' `from_config` constructors live here too, above the protocols:
//! `config.rs` names every protocol's link, so a protocol that read it would import upwards.

use super::config::{ClientSettings, ConfigError, LinkConfig, RobotLinkConfig};
use super::guard::{
    Capabilities, Guarded, MoveError, Reading, RobotWire, WireCounters, WireTimeouts,
};
use super::kuka::{KukaEkiWire, KukaKvpWire};
use super::line::transport::{LinkConnector, SerialConnector, TcpConnector};
use super::line::{LineWire, RobotClient};
use super::seam::SetupError;
use super::simple_message::{SimpleMessageClient, SimpleMessageWire};
use super::ur::{UrClient, UrWire};
use super::{Identity, MotionLimits, MoveTarget, RobotError};
use tokio::time::Instant;

/// One robot controller wire, chosen by `[links.robot] link.kind`.
// One long-lived value per daemon: the size difference between variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum AnyWire {
    /// `protocol/robot.md` over TCP or a serial line (`kind = "tcp"` or `"serial"`).
    Line(LineWire<LinkConnector>),
    /// ROS-Industrial simple_message (`kind = "simple-message"`).
    SimpleMessage(SimpleMessageWire),
    /// A Universal Robots controller: URScript moves, RTDE state (`kind = "ur"`).
    Ur(UrWire),
    /// A KUKA controller over EthernetKRL (`kind = "kuka-eki"`).
    KukaEki(KukaEkiWire),
    /// A KUKA controller over KUKAVARPROXY (`kind = "kuka-kvp"`).
    KukaKvp(KukaKvpWire),
}

/// The robot link a configuration names, behind the guard.
pub type AnyRobot = Guarded<AnyWire>;

impl AnyWire {
    /// The wire for the link the configuration names, with its validated settings.
    pub fn from_config(
        config: &RobotLinkConfig,
        axes: usize,
    ) -> Result<(Self, ClientSettings), SetupError> {
        let settings = config.validate()?;
        let timeouts = WireTimeouts::of(&settings);
        let wire = match &config.link {
            LinkConfig::SimpleMessage(link) => {
                AnyWire::SimpleMessage(SimpleMessageWire::new(link.validate()?, timeouts, axes))
            }
            LinkConfig::Ur(ur) => AnyWire::Ur(UrWire::new(ur.clone(), timeouts)),
            LinkConfig::KukaEki(link) => {
                AnyWire::KukaEki(KukaEkiWire::new(link.clone(), &settings))
            }
            LinkConfig::KukaKvp(link) => {
                AnyWire::KukaKvp(KukaKvpWire::new(link.clone(), &settings))
            }
            LinkConfig::Tcp { .. } | LinkConfig::Serial { .. } => AnyWire::Line(LineWire::new(
                LinkConnector::try_from(&config.link)?,
                timeouts,
            )),
        };
        Ok((wire, settings))
    }
}

impl AnyRobot {
    /// The guarded link the configuration names; does not connect yet.
    pub fn from_config(config: &RobotLinkConfig, limits: MotionLimits) -> Result<Self, SetupError> {
        let (wire, settings) = AnyWire::from_config(config, limits.axis_count())?;
        Guarded::with_wire(wire, settings, limits)
    }
}

/// Calls the same method on whichever wire the enum holds.
macro_rules! dispatch {
    ($self:ident, $wire:ident => $call:expr) => {
        match $self {
            AnyWire::Line($wire) => $call,
            AnyWire::SimpleMessage($wire) => $call,
            AnyWire::Ur($wire) => $call,
            AnyWire::KukaEki($wire) => $call,
            AnyWire::KukaKvp($wire) => $call,
        }
    };
}

impl RobotWire for AnyWire {
    fn protocol(&self) -> &'static str {
        dispatch!(self, w => w.protocol())
    }

    fn endpoint(&self) -> String {
        dispatch!(self, w => w.endpoint())
    }

    fn capabilities(&self) -> Capabilities {
        dispatch!(self, w => w.capabilities())
    }

    fn check_limits(&self, limits: &MotionLimits) -> Result<(), SetupError> {
        dispatch!(self, w => w.check_limits(limits))
    }

    fn is_connected(&self) -> bool {
        dispatch!(self, w => w.is_connected())
    }

    async fn connect(&mut self) -> Result<Identity, RobotError> {
        dispatch!(self, w => w.connect().await)
    }

    fn disconnect(&mut self) {
        dispatch!(self, w => w.disconnect())
    }

    async fn identify(&mut self) -> Result<Identity, RobotError> {
        dispatch!(self, w => w.identify().await)
    }

    async fn read(&mut self) -> Result<Reading, RobotError> {
        dispatch!(self, w => w.read().await)
    }

    fn as_sent(&self, target: &MoveTarget) -> MoveTarget {
        dispatch!(self, w => w.as_sent(target))
    }

    async fn send_move(
        &mut self,
        target: &MoveTarget,
        from: &Reading,
        give_up: Instant,
    ) -> Result<(), MoveError> {
        dispatch!(self, w => w.send_move(target, from, give_up).await)
    }

    async fn send_stop(&mut self) -> Result<(), RobotError> {
        dispatch!(self, w => w.send_stop().await)
    }

    async fn watch(&mut self) -> Result<(), RobotError> {
        dispatch!(self, w => w.watch().await)
    }

    async fn after_settled(&mut self) {
        dispatch!(self, w => w.after_settled().await)
    }

    fn fault_name(&self, code: u32) -> Option<&'static str> {
        dispatch!(self, w => w.fault_name(code))
    }

    fn counters(&self) -> WireCounters {
        dispatch!(self, w => w.counters())
    }
}

impl RobotClient<LinkConnector> {
    /// A client for the TCP or serial endpoint a config names; does not connect yet.
    pub fn from_config(config: &RobotLinkConfig, limits: MotionLimits) -> Result<Self, SetupError> {
        let settings = config.validate()?;
        RobotClient::new(LinkConnector::try_from(&config.link)?, settings, limits)
    }
}

impl SimpleMessageClient {
    /// The client for a `kind = "simple-message"` link; does not connect yet.
    pub fn from_config(config: &RobotLinkConfig, limits: MotionLimits) -> Result<Self, SetupError> {
        let LinkConfig::SimpleMessage(link) = &config.link else {
            return Err(ConfigError::Invalid {
                field: "link.kind",
                reason: "this client speaks simple-message only".into(),
            }
            .into());
        };
        let settings = config.validate()?;
        SimpleMessageClient::new(link, settings, limits)
    }
}

impl UrClient {
    /// The client for a `kind = "ur"` link; other kinds are refused. Does not connect yet.
    pub fn from_config(config: &RobotLinkConfig, limits: MotionLimits) -> Result<Self, SetupError> {
        let settings = config.validate()?;
        let LinkConfig::Ur(ur) = &config.link else {
            return Err(SetupError::Config(ConfigError::Invalid {
                field: "link.kind",
                reason: "the UR client needs kind = \"ur\"".into(),
            }));
        };
        UrClient::new(ur.clone(), settings, limits)
    }
}

impl TryFrom<&LinkConfig> for LinkConnector {
    type Error = ConfigError;

    /// The line protocol's transports; another protocol's link kind is refused by name.
    fn try_from(config: &LinkConfig) -> Result<Self, ConfigError> {
        Ok(match config {
            LinkConfig::Tcp { address } => LinkConnector::Tcp(TcpConnector {
                address: address.clone(),
            }),
            LinkConfig::Serial {
                port,
                baud,
                data_bits,
                parity,
                stop_bits,
                flow_control,
            } => LinkConnector::Serial(SerialConnector {
                port: port.clone(),
                baud: *baud,
                data_bits: *data_bits,
                parity: *parity,
                stop_bits: *stop_bits,
                flow_control: *flow_control,
            }),
            LinkConfig::SimpleMessage(_) => return Err(ConfigError::Invalid {
                field: "link.kind",
                reason:
                    "\"simple-message\" is not a transport of the line protocol (protocol/robot.md)"
                        .into(),
            }),
            LinkConfig::Ur(_) => {
                return Err(ConfigError::Invalid {
                    field: "link.kind",
                    reason: "\"ur\" is not a line-protocol link (tcp or serial)".into(),
                })
            }
            LinkConfig::KukaEki(_) | LinkConfig::KukaKvp(_) => {
                return Err(ConfigError::Invalid {
                    field: "link.kind",
                    reason: "a KUKA link is not a line-protocol link (tcp or serial)".into(),
                })
            }
        })
    }
}
