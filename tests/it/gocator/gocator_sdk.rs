//! Byte writers that follow GoSdk's serializer calls one for one: what LMI's own SDK would
//! send, for the Gocator decoders' tests (`gocator_decoders.rs`).

/// `GoSerializer_VWriteObject` (`Internal/GoSerializer.c` l. 84-110): per item
/// `kSerializer_BeginWrite(k32u, includeSize = kTRUE)`, then `GoSerializer_WriteTypeId`
/// (l. 153-175: `typeId = (isLast << 15) | id`, `Write16u`), the item, `EndWrite`, which
/// back-fills the size including its own four bytes (`kApi/Io/kSerializer.c` l. 345-410).
pub fn item(id: u16, is_last: bool, fields: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&((4 + 2 + fields.len()) as u32).to_le_bytes());
    out.extend_from_slice(&((u16::from(is_last) << 15) | id).to_le_bytes());
    out.extend_from_slice(fields);
    out
}

/// `GoStampMsg_WriteV1` (`Messages/GoDataTypes.c` l. 170-196).
pub fn stamp(source: u8, frame_index: u64, timestamp: u64, encoder: i64, serial: u32) -> Vec<u8> {
    let mut f = Vec::new();
    f.extend_from_slice(&1u32.to_le_bytes()); // Write32u count
    f.extend_from_slice(&56u16.to_le_bytes()); // Write16u GO_STAMP_MSG_STAMP_SIZE_1_56
    f.push(source); // Write8u source
    f.push(0); // Write8u 0
    f.extend_from_slice(&frame_index.to_le_bytes()); // Write64u frameIndex
    f.extend_from_slice(&timestamp.to_le_bytes()); // Write64u timestamp
    f.extend_from_slice(&encoder.to_le_bytes()); // Write64s encoder
    f.extend_from_slice(&(-7i64).to_le_bytes()); // Write64s encoderAtZ
    f.extend_from_slice(&0x11u64.to_le_bytes()); // Write64u status
    f.extend_from_slice(&serial.to_le_bytes()); // Write32u id
    f.extend_from_slice(&0u32.to_le_bytes()); // Write32u reserved32u
    f.extend_from_slice(&0u64.to_le_bytes()); // Write64u reserved64u
    f
}

/// `GoProfileMsg_WriteV5` (l. 1011-1034) for point clouds (`id` 5) and
/// `GoResampledProfileMsg_WriteV6` (l. 1228-1251) for uniform profiles (`id` 6); both
/// write attribute size 32 (`GO_PROFILE_MSG_ATTR_5_32`, `GoDataTypes.x.h` l. 185).
pub fn profile(uniform: bool, scales: [u32; 2], offsets: [i32; 2], values: &[i16]) -> Vec<u8> {
    let per_point = if uniform { 1 } else { 2 };
    let mut f = Vec::new();
    f.extend_from_slice(&32u16.to_le_bytes()); // Write16u attribute size
    f.extend_from_slice(&1u32.to_le_bytes()); // Write32u count
    f.extend_from_slice(&((values.len() / per_point) as u32).to_le_bytes()); // width
    f.extend_from_slice(&scales[0].to_le_bytes()); // xResolution (nm)
    f.extend_from_slice(&scales[1].to_le_bytes()); // zResolution (nm)
    f.extend_from_slice(&offsets[0].to_le_bytes()); // xOffset (um)
    f.extend_from_slice(&offsets[1].to_le_bytes()); // zOffset (um)
    f.push(0); // source
    f.extend_from_slice(&4000u32.to_le_bytes()); // exposure (ns)
    f.push(if uniform { 0 } else { 1 }); // cameraIndex (V5) / 0 (V6)
    f.extend_from_slice(&[0, 0]); // two reserved bytes
    for v in values {
        f.extend_from_slice(&v.to_le_bytes()); // Write16sArray
    }
    f
}

/// `GoHealthMsg_WriteV0` (`Messages/GoHealth.c` l. 115-137).
pub fn health(indicators: &[(u32, u32, i64)]) -> Vec<u8> {
    let mut f = Vec::new();
    f.extend_from_slice(&(indicators.len() as u32).to_le_bytes()); // Write32u count
    f.extend_from_slice(&[0, 0, 0, 0]); // source, 3 × Write8u 0
    for (id, instance, value) in indicators {
        f.extend_from_slice(&id.to_le_bytes());
        f.extend_from_slice(&instance.to_le_bytes());
        f.extend_from_slice(&value.to_le_bytes());
    }
    f
}
