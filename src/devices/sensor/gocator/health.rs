//! The Gocator health channel (TCP 3194): health messages (type 0), whose indicators carry
//! the sensor's temperatures among others, as a pure decoder and encoder over the framing of
//! [`super::gdp`].
//!
//! Sources (layouts, not code): GoSdk 4.2.5.17 (MIT) in beta-robots/gocator_3100 @a1992f4 —
//! `Messages/GoHealth.c` (`GoHealthMsg_ReadV0` l. 139), `GoHealth.h` (indicator ids
//! l. 80-147); master-800 manual p. 500 (health), Gocator 2300 manual p. 339 (temperatures in
//! centidegrees Celsius).

use super::gdp::{encode_message, kind, BodyError};
use super::le::Reader;

/// One health indicator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Indicator {
    pub id: u32,
    pub instance: u32,
    pub value: i64,
}

/// Indicator ids scpcal records (`GoHealth.h`; manual 2300 p. 339).
pub mod indicator {
    /// Internal temperature, centidegrees Celsius.
    pub const TEMPERATURE: u32 = 2002;
    /// Projector module temperature (projector devices), centidegrees Celsius.
    pub const PROJECTOR_TEMPERATURE: u32 = 2404;
    /// Laser / control module temperature (3B-class devices), centidegrees Celsius.
    pub const LASER_TEMPERATURE: u32 = 2028;
    /// Uptime, seconds.
    pub const UPTIME: u32 = 2017;
    /// Sensor state (-1 conflict, 0 ready, 1 running).
    pub const STATE: u32 = 20000;
    /// Dropped triggers.
    pub const TRIGGER_DROPS: u32 = 21010;

    /// The name of a temperature indicator, `None` for the others.
    pub fn temperature_name(id: u32) -> Option<&'static str> {
        match id {
            TEMPERATURE => Some("internal"),
            PROJECTOR_TEMPERATURE => Some("projector"),
            LASER_TEMPERATURE => Some("laser"),
            _ => None,
        }
    }
}

/// A health message: `u32 count | u8 source | 3 reserved | count × {u32 id, u32 instance,
/// i64 value}`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HealthMsg {
    pub source: u8,
    pub indicators: Vec<Indicator>,
}

/// One temperature from a health message, in degrees Celsius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Temperature {
    pub name: &'static str,
    pub instance: u32,
    pub celsius: f64,
}

impl HealthMsg {
    /// The temperature indicators, converted from centidegrees.
    pub fn temperatures(&self) -> Vec<Temperature> {
        self.indicators
            .iter()
            .filter_map(|i| {
                indicator::temperature_name(i.id).map(|name| Temperature {
                    name,
                    instance: i.instance,
                    celsius: i.value as f64 / 100.0,
                })
            })
            .collect()
    }

    pub fn encode(&self, last: bool) -> Vec<u8> {
        let mut body = Vec::with_capacity(8 + 16 * self.indicators.len());
        body.extend_from_slice(&(self.indicators.len() as u32).to_le_bytes());
        body.extend_from_slice(&[self.source, 0, 0, 0]);
        for i in &self.indicators {
            body.extend_from_slice(&i.id.to_le_bytes());
            body.extend_from_slice(&i.instance.to_le_bytes());
            body.extend_from_slice(&i.value.to_le_bytes());
        }
        encode_message(kind::HEALTH, last, &body)
    }
}
pub(super) fn decode_health(body: &[u8]) -> Result<HealthMsg, BodyError> {
    let mut r = Reader::new(body);
    let truncated = || BodyError::Truncated {
        kind: "health",
        len: body.len(),
    };
    let count = r.u32().ok_or_else(truncated)?;
    let source = r.u8().ok_or_else(truncated)?;
    r.bytes(3).ok_or_else(truncated)?;
    let need = u64::from(count) * 16;
    if need > r.remaining() as u64 {
        return Err(BodyError::Short {
            kind: "health",
            count,
            width: 1,
            need,
            got: r.remaining(),
        });
    }
    let mut indicators = Vec::with_capacity(count as usize);
    for _ in 0..count {
        match (r.u32(), r.u32(), r.i64()) {
            (Some(id), Some(instance), Some(value)) => indicators.push(Indicator {
                id,
                instance,
                value,
            }),
            _ => return Err(truncated()),
        }
    }
    Ok(HealthMsg { source, indicators })
}
