//! The LMI Gocator Protocol: decoders, document, frame mapping, link and a whole campaign.

pub mod gocator_campaign;
pub mod gocator_decoders;
pub mod gocator_doc;
pub mod gocator_faults;
pub mod gocator_frame;
pub mod gocator_link;
pub mod gocator_sdk;
pub mod gocator_temperatures;
