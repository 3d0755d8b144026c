//! KUKA (EthernetKRL and KUKAVARPROXY): decoders, document, the shipped KRL, both paths end
//! to end.

pub mod kuka_checks;
pub mod kuka_decoders;
pub mod kuka_doc;
pub mod kuka_faults;
pub mod kuka_krl;
pub mod kuka_link;
