//! The laser sensor links: the line sensor protocol and GenICam (payload decoders; the link
//! against aravis's emulator under the `genicam` feature).

pub mod genicam_link;
pub mod genicam_payload;
pub mod profile_background_piece;
pub mod sensor_codec;
pub mod sensor_doc;
pub mod sensor_extraction;
pub mod sensor_link;
pub mod sensor_protocol;
