//! The PLC side: the Modbus TCP register map, and `pymodbus` driving it.

pub mod modbus;
pub mod modbus_python;
#[cfg(feature = "opcua")]
pub mod opcua;
#[cfg(feature = "opcua")]
pub mod opcua_python;
