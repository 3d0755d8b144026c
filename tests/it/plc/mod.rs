//! The PLC side: the Modbus TCP register map, and `pymodbus` driving it.

pub mod modbus;
pub mod modbus_python;
pub mod modbus_unattended;
#[cfg(feature = "opcua")]
pub mod opcua;
pub mod opcua_doc;
#[cfg(feature = "opcua")]
pub mod opcua_events;
#[cfg(feature = "opcua")]
pub mod opcua_python;
#[cfg(feature = "opcua")]
pub mod opcua_x509;
pub mod plc_faults;
