//! Mock devices: the *other end* of each wire, speaking the documented protocols, never a
//! stub inside the product.
pub mod robot;
