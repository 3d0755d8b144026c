//! RTDE framing and control packages (`protocol/ur.md`), both directions, pure.
//!
//! A package is `size: u16 BE` (the whole package, header included), `type: u8` (an ASCII
//! letter), then the payload; every number is big-endian. Sources: UR's Python client
//! (`UniversalRobots/RTDE_Python_Client_Library:rtde/rtde.py`, `rtde/serialize.py`) and the C++
//! client (`UniversalRobots/Universal_Robots_Client_Library:include/ur_client_library/rtde/
//! package_header.h`, `src/rtde/*.cpp`). Only protocol version 2 is spoken: its data packages
//! carry a recipe id and its setup request a frequency.
//!
//! Decoding never panics: sizes are checked before every read, and any byte sequence gives a
//! package or an [`RtdeError`] naming what is wrong.

use bytes::{Buf, BufMut, BytesMut};
use thiserror::Error;
use tokio_util::codec::{Decoder, Encoder};

/// Bytes of `size` plus `type`.
pub const HEADER_LEN: usize = 3;
/// The size field is a u16 that counts the header too.
pub const MAX_PACKAGE_LEN: usize = u16::MAX as usize;
/// The RTDE protocol version this link negotiates.
pub const PROTOCOL_VERSION: u16 = 2;
/// Longest variable list accepted in a setup package (the controller's own limit is the u16
/// size field; the largest real recipe is a few kB).
pub const MAX_VARIABLES: usize = 2_000;

/// The package types (`package_header.h` `PackageType`).
pub mod kind {
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    pub const GET_URCONTROL_VERSION: u8 = b'v';
    pub const TEXT_MESSAGE: u8 = b'M';
    pub const DATA_PACKAGE: u8 = b'U';
    pub const SETUP_OUTPUTS: u8 = b'O';
    pub const SETUP_INPUTS: u8 = b'I';
    pub const START: u8 = b'S';
    pub const PAUSE: u8 = b'P';
}

/// Why bytes are not an RTDE package.
#[derive(Debug, Error)]
pub enum RtdeError {
    #[error("package size {0} is below the 3-byte header")]
    SizeBelowHeader(u16),
    #[error("package type {kind:#04x}: payload of {got} bytes, expected {expected}")]
    PayloadSize {
        kind: u8,
        got: usize,
        expected: &'static str,
    },
    #[error("unknown package type {0:#04x}")]
    UnknownType(u8),
    #[error("package type {kind:#04x} is not sent by {sender}")]
    WrongDirection { kind: u8, sender: &'static str },
    #[error("package type {kind:#04x}: text is not UTF-8")]
    NotUtf8 { kind: u8 },
    #[error("setup lists {0} variables, more than {MAX_VARIABLES}")]
    TooManyVariables(usize),
    #[error("setup names an empty variable")]
    EmptyVariable,
    #[error("package of {0} bytes does not fit the u16 size field")]
    TooLong(usize),
    #[error("output frequency {0} Hz is not a positive finite number")]
    Frequency(f64),
    #[error("data package: {0}")]
    Data(String),
    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
}

/// One package as framed: its type letter and payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawPackage {
    pub kind: u8,
    pub payload: Vec<u8>,
}

impl RawPackage {
    /// The bytes on the wire.
    pub fn to_bytes(&self) -> Result<Vec<u8>, RtdeError> {
        let mut out = BytesMut::new();
        RtdeCodec.encode(self.clone(), &mut out)?;
        Ok(out.to_vec())
    }
}

/// Frames RTDE packages on a byte stream (both directions use the same framing).
#[derive(Debug, Default, Clone, Copy)]
pub struct RtdeCodec;

impl Decoder for RtdeCodec {
    type Item = RawPackage;
    type Error = RtdeError;

    fn decode(&mut self, src: &mut BytesMut) -> Result<Option<RawPackage>, RtdeError> {
        if src.len() < HEADER_LEN {
            return Ok(None);
        }
        let size = u16::from_be_bytes([src[0], src[1]]);
        if (size as usize) < HEADER_LEN {
            // No way to find the next package boundary: the stream is lost.
            return Err(RtdeError::SizeBelowHeader(size));
        }
        if src.len() < size as usize {
            src.reserve(size as usize - src.len());
            return Ok(None);
        }
        let mut package = src.split_to(size as usize);
        package.advance(2);
        let kind = package.get_u8();
        Ok(Some(RawPackage {
            kind,
            payload: package.to_vec(),
        }))
    }
}

impl Encoder<RawPackage> for RtdeCodec {
    type Error = RtdeError;

    fn encode(&mut self, item: RawPackage, dst: &mut BytesMut) -> Result<(), RtdeError> {
        let size = HEADER_LEN + item.payload.len();
        if size > MAX_PACKAGE_LEN {
            return Err(RtdeError::TooLong(size));
        }
        dst.reserve(size);
        dst.put_u16(size as u16);
        dst.put_u8(item.kind);
        dst.put_slice(&item.payload);
        Ok(())
    }
}

/// Client to controller.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientPackage {
    RequestProtocolVersion(u16),
    GetUrcontrolVersion,
    /// Output rate and the variables, in order (the payload's text is comma-separated).
    SetupOutputs {
        frequency_hz: f64,
        variables: Vec<String>,
    },
    SetupInputs {
        variables: Vec<String>,
    },
    Start,
    Pause,
    /// An input data package: recipe id, then the values (not used by this link).
    Data {
        recipe_id: u8,
        body: Vec<u8>,
    },
}

/// The controller's version (`GET_URCONTROL_VERSION` reply).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UrcontrolVersion {
    pub major: u32,
    pub minor: u32,
    pub bugfix: u32,
    pub build: u32,
}

/// Controller to client.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerPackage {
    ProtocolVersionAccepted(bool),
    UrcontrolVersion(UrcontrolVersion),
    /// A v2 text message: `len u8, message, len u8, source, level u8` (`serialize.py`
    /// `Message.unpack`). Level 0 exception, 1 error, 2 warning, 3 info.
    Text {
        message: String,
        source: String,
        level: u8,
    },
    /// The setup reply: recipe id (0 = refused) and one type name per variable, or
    /// `NOT_FOUND` / `IN_USE` in its place.
    SetupOutputs {
        recipe_id: u8,
        types: Vec<String>,
    },
    SetupInputs {
        recipe_id: u8,
        types: Vec<String>,
    },
    Started(bool),
    Paused(bool),
    Data {
        recipe_id: u8,
        body: Vec<u8>,
    },
}

fn expect_len(p: &RawPackage, len: usize, expected: &'static str) -> Result<(), RtdeError> {
    if p.payload.len() == len {
        Ok(())
    } else {
        Err(RtdeError::PayloadSize {
            kind: p.kind,
            got: p.payload.len(),
            expected,
        })
    }
}

fn text(kind: u8, bytes: &[u8]) -> Result<String, RtdeError> {
    String::from_utf8(bytes.to_vec()).map_err(|_| RtdeError::NotUtf8 { kind })
}

fn names(kind: u8, bytes: &[u8]) -> Result<Vec<String>, RtdeError> {
    let joined = text(kind, bytes)?;
    // One trailing comma is tolerated: `ur_rtde` 1.6.5 (PyPI) ends its variable list with one
    // (seen on the wire in `tests/it/ur_python.rs`), and controllers serve it.
    let joined = joined.strip_suffix(',').unwrap_or(&joined);
    if joined.is_empty() {
        return Ok(Vec::new());
    }
    let list: Vec<String> = joined.split(',').map(str::to_string).collect();
    if list.len() > MAX_VARIABLES {
        return Err(RtdeError::TooManyVariables(list.len()));
    }
    if list.iter().any(|n| n.is_empty()) {
        return Err(RtdeError::EmptyVariable);
    }
    Ok(list)
}

fn join(list: &[String]) -> Result<Vec<u8>, RtdeError> {
    if list.len() > MAX_VARIABLES {
        return Err(RtdeError::TooManyVariables(list.len()));
    }
    if list.iter().any(|n| n.is_empty() || n.contains(',')) {
        return Err(RtdeError::EmptyVariable);
    }
    Ok(list.join(",").into_bytes())
}

fn success(p: &RawPackage) -> Result<bool, RtdeError> {
    expect_len(p, 1, "1")?;
    Ok(p.payload[0] != 0)
}

fn recipe_reply(p: &RawPackage) -> Result<(u8, Vec<String>), RtdeError> {
    let Some((&id, rest)) = p.payload.split_first() else {
        return Err(RtdeError::PayloadSize {
            kind: p.kind,
            got: 0,
            expected: "at least 1",
        });
    };
    Ok((id, names(p.kind, rest)?))
}

impl ClientPackage {
    pub fn decode(p: &RawPackage) -> Result<ClientPackage, RtdeError> {
        Ok(match p.kind {
            kind::REQUEST_PROTOCOL_VERSION => {
                expect_len(p, 2, "2")?;
                ClientPackage::RequestProtocolVersion(u16::from_be_bytes([
                    p.payload[0],
                    p.payload[1],
                ]))
            }
            kind::GET_URCONTROL_VERSION => {
                expect_len(p, 0, "0")?;
                ClientPackage::GetUrcontrolVersion
            }
            kind::SETUP_OUTPUTS => {
                let Some((frequency, list)) = p.payload.split_first_chunk::<8>() else {
                    return Err(RtdeError::PayloadSize {
                        kind: p.kind,
                        got: p.payload.len(),
                        expected: "at least 8",
                    });
                };
                let frequency_hz = f64::from_be_bytes(*frequency);
                if !(frequency_hz.is_finite() && frequency_hz > 0.0) {
                    return Err(RtdeError::Frequency(frequency_hz));
                }
                ClientPackage::SetupOutputs {
                    frequency_hz,
                    variables: names(p.kind, list)?,
                }
            }
            kind::SETUP_INPUTS => ClientPackage::SetupInputs {
                variables: names(p.kind, &p.payload)?,
            },
            kind::START => {
                expect_len(p, 0, "0")?;
                ClientPackage::Start
            }
            kind::PAUSE => {
                expect_len(p, 0, "0")?;
                ClientPackage::Pause
            }
            kind::DATA_PACKAGE => {
                let (id, body) = recipe_reply_raw(p)?;
                ClientPackage::Data {
                    recipe_id: id,
                    body,
                }
            }
            kind::TEXT_MESSAGE => {
                return Err(RtdeError::WrongDirection {
                    kind: p.kind,
                    sender: "this client",
                })
            }
            other => return Err(RtdeError::UnknownType(other)),
        })
    }

    pub fn encode(&self) -> Result<RawPackage, RtdeError> {
        let (kind, payload) = match self {
            ClientPackage::RequestProtocolVersion(v) => {
                (kind::REQUEST_PROTOCOL_VERSION, v.to_be_bytes().to_vec())
            }
            ClientPackage::GetUrcontrolVersion => (kind::GET_URCONTROL_VERSION, Vec::new()),
            ClientPackage::SetupOutputs {
                frequency_hz,
                variables,
            } => {
                if !(frequency_hz.is_finite() && *frequency_hz > 0.0) {
                    return Err(RtdeError::Frequency(*frequency_hz));
                }
                let mut payload = frequency_hz.to_be_bytes().to_vec();
                payload.extend(join(variables)?);
                (kind::SETUP_OUTPUTS, payload)
            }
            ClientPackage::SetupInputs { variables } => (kind::SETUP_INPUTS, join(variables)?),
            ClientPackage::Start => (kind::START, Vec::new()),
            ClientPackage::Pause => (kind::PAUSE, Vec::new()),
            ClientPackage::Data { recipe_id, body } => {
                let mut payload = vec![*recipe_id];
                payload.extend_from_slice(body);
                (kind::DATA_PACKAGE, payload)
            }
        };
        Ok(RawPackage { kind, payload })
    }
}

fn recipe_reply_raw(p: &RawPackage) -> Result<(u8, Vec<u8>), RtdeError> {
    match p.payload.split_first() {
        Some((&id, body)) => Ok((id, body.to_vec())),
        None => Err(RtdeError::PayloadSize {
            kind: p.kind,
            got: 0,
            expected: "at least 1",
        }),
    }
}

/// Takes a length-prefixed (u8) string from the front of `bytes`.
fn short_string(kind: u8, bytes: &[u8]) -> Result<(String, &[u8]), RtdeError> {
    let Some((&len, rest)) = bytes.split_first() else {
        return Err(RtdeError::PayloadSize {
            kind,
            got: 0,
            expected: "a length byte",
        });
    };
    if rest.len() < len as usize {
        return Err(RtdeError::PayloadSize {
            kind,
            got: rest.len(),
            expected: "the announced text length",
        });
    }
    let (s, rest) = rest.split_at(len as usize);
    Ok((text(kind, s)?, rest))
}

fn put_short_string(out: &mut Vec<u8>, s: &str) {
    // Longer text is cut at a character boundary to fit the u8 length.
    let mut end = s.len().min(255);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    out.push(end as u8);
    out.extend_from_slice(&s.as_bytes()[..end]);
}

impl ControllerPackage {
    pub fn decode(p: &RawPackage) -> Result<ControllerPackage, RtdeError> {
        Ok(match p.kind {
            kind::REQUEST_PROTOCOL_VERSION => {
                ControllerPackage::ProtocolVersionAccepted(success(p)?)
            }
            kind::GET_URCONTROL_VERSION => {
                expect_len(p, 16, "16")?;
                let word = |i: usize| {
                    u32::from_be_bytes([
                        p.payload[i],
                        p.payload[i + 1],
                        p.payload[i + 2],
                        p.payload[i + 3],
                    ])
                };
                ControllerPackage::UrcontrolVersion(UrcontrolVersion {
                    major: word(0),
                    minor: word(4),
                    bugfix: word(8),
                    build: word(12),
                })
            }
            kind::TEXT_MESSAGE => {
                let (message, rest) = short_string(p.kind, &p.payload)?;
                let (source, rest) = short_string(p.kind, rest)?;
                let [level] = rest else {
                    return Err(RtdeError::PayloadSize {
                        kind: p.kind,
                        got: rest.len(),
                        expected: "one level byte after the source",
                    });
                };
                ControllerPackage::Text {
                    message,
                    source,
                    level: *level,
                }
            }
            kind::SETUP_OUTPUTS => {
                let (recipe_id, types) = recipe_reply(p)?;
                ControllerPackage::SetupOutputs { recipe_id, types }
            }
            kind::SETUP_INPUTS => {
                let (recipe_id, types) = recipe_reply(p)?;
                ControllerPackage::SetupInputs { recipe_id, types }
            }
            kind::START => ControllerPackage::Started(success(p)?),
            kind::PAUSE => ControllerPackage::Paused(success(p)?),
            kind::DATA_PACKAGE => {
                let (recipe_id, body) = recipe_reply_raw(p)?;
                ControllerPackage::Data { recipe_id, body }
            }
            other => return Err(RtdeError::UnknownType(other)),
        })
    }

    pub fn encode(&self) -> Result<RawPackage, RtdeError> {
        let (kind, payload) = match self {
            ControllerPackage::ProtocolVersionAccepted(ok) => {
                (kind::REQUEST_PROTOCOL_VERSION, vec![u8::from(*ok)])
            }
            ControllerPackage::UrcontrolVersion(v) => {
                let mut payload = Vec::with_capacity(16);
                for word in [v.major, v.minor, v.bugfix, v.build] {
                    payload.extend_from_slice(&word.to_be_bytes());
                }
                (kind::GET_URCONTROL_VERSION, payload)
            }
            ControllerPackage::Text {
                message,
                source,
                level,
            } => {
                let mut payload = Vec::new();
                put_short_string(&mut payload, message);
                put_short_string(&mut payload, source);
                payload.push(*level);
                (kind::TEXT_MESSAGE, payload)
            }
            ControllerPackage::SetupOutputs { recipe_id, types } => {
                let mut payload = vec![*recipe_id];
                payload.extend(join(types)?);
                (kind::SETUP_OUTPUTS, payload)
            }
            ControllerPackage::SetupInputs { recipe_id, types } => {
                let mut payload = vec![*recipe_id];
                payload.extend(join(types)?);
                (kind::SETUP_INPUTS, payload)
            }
            ControllerPackage::Started(ok) => (kind::START, vec![u8::from(*ok)]),
            ControllerPackage::Paused(ok) => (kind::PAUSE, vec![u8::from(*ok)]),
            ControllerPackage::Data { recipe_id, body } => {
                let mut payload = vec![*recipe_id];
                payload.extend_from_slice(body);
                (kind::DATA_PACKAGE, payload)
            }
        };
        Ok(RawPackage { kind, payload })
    }
}

/// Splits `bytes` into every complete package it holds (for tests and the fuzz target); stops
/// at the first framing error.
pub fn split_all(bytes: &[u8]) -> (Vec<RawPackage>, Option<RtdeError>) {
    let mut buf = BytesMut::from(bytes);
    let mut out = Vec::new();
    loop {
        match RtdeCodec.decode(&mut buf) {
            Ok(Some(p)) => out.push(p),
            Ok(None) => return (out, None),
            Err(e) => return (out, Some(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_protocol_version_request_is_five_bytes() {
        let raw = ClientPackage::RequestProtocolVersion(2).encode().unwrap();
        assert_eq!(raw.to_bytes().unwrap(), [0x00, 0x05, b'V', 0x00, 0x02]);
    }

    #[test]
    fn partial_input_waits_and_a_tiny_size_is_an_error() {
        let (done, err) = split_all(&[0x00, 0x05, b'V', 0x00]);
        assert!(done.is_empty() && err.is_none());
        let (_, err) = split_all(&[0x00, 0x02, b'V']);
        assert!(matches!(err, Some(RtdeError::SizeBelowHeader(2))));
    }

    #[test]
    fn text_messages_round_trip_and_cut_at_255_bytes() {
        let long = "é".repeat(200);
        let p = ControllerPackage::Text {
            message: long,
            source: "src".into(),
            level: 2,
        };
        match ControllerPackage::decode(&p.encode().unwrap()).unwrap() {
            ControllerPackage::Text { message, level, .. } => {
                assert_eq!(message.len(), 254);
                assert_eq!(level, 2);
            }
            other => panic!("{other:?}"),
        }
    }
}
