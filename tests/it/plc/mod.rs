//! The PLC side: the Modbus TCP register map, and `pymodbus` driving it.

pub mod modbus;
pub mod modbus_python;
