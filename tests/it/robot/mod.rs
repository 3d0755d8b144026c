//! The robot links behind the guard: the line protocol and simple_message, against their
//! mock controllers over real sockets, and their documents.

pub mod guard_defects;
pub mod guard_links;
pub mod hostile_robot;
pub mod robot_doc;
pub mod robot_link;
pub mod simple_message;
pub mod simple_message_doc;
pub mod simple_message_faults;
