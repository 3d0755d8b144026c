//! The Universal Robots link (URScript + RTDE): decoders, document, link, daemon, and UR's
//! own `ur_rtde` client against the mock.

pub mod ur_daemon;
pub mod ur_decoders;
pub mod ur_doc;
pub mod ur_link;
pub mod ur_python;
