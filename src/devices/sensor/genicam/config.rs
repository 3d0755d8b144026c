//! The `[links.sensor.genicam]` section: what the link sets on the device and how it reads
//! the profiles. Pure data with its checks; `protocol/genicam.md` documents every field.

use super::payload::{ChunkField, Endianness, PixelFormat};
use super::profile::AxisMapping;
use serde::{Deserialize, Serialize};
use std::net::Ipv4Addr;

/// Which device `links.sensor.address` names, for `kind = "genicam"`:
/// `serial:<serial number>`, `user-id:<DeviceUserID>` or `ip:<a.b.c.d>`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceSelector {
    Serial(String),
    UserId(String),
    Ip(Ipv4Addr),
}

impl DeviceSelector {
    pub fn parse(address: &str) -> Result<Self, &'static str> {
        let (kind, value) = address.split_once(':').ok_or(
            "for kind = \"genicam\" must be serial:<serial>, user-id:<id> or ip:<a.b.c.d>",
        )?;
        let value = value.trim();
        if value.is_empty() || value.len() > 64 || value.chars().any(|c| c.is_control()) {
            return Err(
                "names no device: the part after the colon must be 1..=64 printable characters",
            );
        }
        match kind.trim() {
            "serial" => Ok(DeviceSelector::Serial(value.to_string())),
            "user-id" => Ok(DeviceSelector::UserId(value.to_string())),
            "ip" => value
                .parse()
                .map(DeviceSelector::Ip)
                .map_err(|_| "ip:<a.b.c.d> needs an IPv4 address"),
            _ => Err("for kind = \"genicam\" must start with serial:, user-id: or ip:"),
        }
    }

    /// What aravis is asked to open: it matches a name against the device id, user id,
    /// serial number and MAC (`AravisProject/aravis:src/arvgvinterface.c`), or takes an IP
    /// address; the link checks the opened device against the selector afterwards.
    pub fn aravis_name(&self) -> String {
        match self {
            DeviceSelector::Serial(s) | DeviceSelector::UserId(s) => s.clone(),
            DeviceSelector::Ip(ip) => ip.to_string(),
        }
    }
}

impl std::fmt::Display for DeviceSelector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeviceSelector::Serial(s) => write!(f, "serial {s}"),
            DeviceSelector::UserId(s) => write!(f, "user id {s}"),
            DeviceSelector::Ip(ip) => write!(f, "IP {ip}"),
        }
    }
}

/// How one new profile is obtained per trigger call.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Acquisition {
    /// `TriggerMode = On`, `TriggerSource = Software`, one `TriggerSoftware` per call.
    #[default]
    SoftwareTrigger,
    /// The device runs freely; a call takes only buffers acquired after it started.
    FreeRun,
}

/// Where the frame counter and timestamp sit in the buffer's chunk data, when the device
/// sends chunks (the leader's frame id and timestamp are used otherwise).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChunkFieldConfig {
    pub chunk_id: u32,
    pub offset: usize,
    /// 4 or 8.
    pub bytes: usize,
    /// `"big"` (GigE Vision's order) or `"little"`.
    #[serde(default = "big")]
    pub order: String,
}

fn big() -> String {
    "big".into()
}

impl ChunkFieldConfig {
    pub fn field(&self) -> Result<ChunkField, &'static str> {
        let order = match self.order.as_str() {
            "big" => Endianness::Big,
            "little" => Endianness::Little,
            _ => return Err("chunks: order must be \"big\" or \"little\""),
        };
        if !matches!(self.bytes, 4 | 8) || self.offset > 4096 {
            return Err("chunks: bytes must be 4 or 8 and offset at most 4096");
        }
        Ok(ChunkField {
            chunk_id: self.chunk_id,
            offset: self.offset,
            bytes: self.bytes,
            order,
        })
    }
}

/// Chunk fields the link reads (each optional).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChunkConfig {
    pub frame_counter: Option<ChunkFieldConfig>,
    /// In device ticks of `timestamp_tick_ns` nanoseconds.
    pub timestamp: Option<ChunkFieldConfig>,
    pub timestamp_tick_ns: u64,
}

impl Default for ChunkConfig {
    fn default() -> Self {
        ChunkConfig {
            frame_counter: None,
            timestamp: None,
            timestamp_tick_ns: 1,
        }
    }
}

/// `[links.sensor.genicam]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GenicamConfig {
    /// The `PixelFormat` to set: Coord3D_C16, Coord3D_AC16, Coord3D_AC16_Planar,
    /// Coord3D_C32f or Coord3D_ABC32f.
    pub pixel_format: String,
    /// `Height`: profiles per buffer (1 where the device allows it).
    pub profiles_per_buffer: u32,
    /// `Scan3dOutputMode` to set, or `None` to take the device's (read back and checked
    /// either way: uncalibrated modes are refused).
    pub output_mode: Option<String>,
    /// `TriggerSelector` for the software trigger (`FrameStart`; `LineStart` on devices that
    /// trigger per profile).
    pub trigger_selector: String,
    pub acquisition: Acquisition,
    /// Free-run only: the median of this many consecutive new profiles is the measurement.
    pub median_of: u32,
    /// GVSP packet size in bytes, or `None` to let aravis negotiate the largest that passes.
    pub packet_size: Option<u32>,
    /// Ask the device to resend lost GVSP packets.
    pub packet_resend: bool,
    pub axes: AxisMapping,
    pub chunks: ChunkConfig,
}

impl Default for GenicamConfig {
    fn default() -> Self {
        GenicamConfig {
            pixel_format: PixelFormat::Coord3dC16.name().into(),
            profiles_per_buffer: 1,
            output_mode: None,
            trigger_selector: "FrameStart".into(),
            acquisition: Acquisition::SoftwareTrigger,
            median_of: 1,
            packet_size: None,
            packet_resend: true,
            axes: AxisMapping::default(),
            chunks: ChunkConfig::default(),
        }
    }
}

/// A GenICam setting that cannot be used; names the field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("sensor link config: `genicam.{field}` {reason}")]
pub struct GenicamConfigError {
    pub field: &'static str,
    pub reason: String,
}

/// `Scan3dOutputMode` values that give calibrated lengths (SFNC; SICK Ruler3000 manual).
pub const CALIBRATED_OUTPUT_MODES: [&str; 8] = [
    "CalibratedABC_Grid",
    "CalibratedABC_PointCloud",
    "CalibratedAC",
    "CalibratedAC_Linescan",
    "CalibratedC",
    "CalibratedC_Linescan",
    "RectifiedC",
    "RectifiedC_Linescan",
];

impl GenicamConfig {
    pub fn format(&self) -> Result<PixelFormat, GenicamConfigError> {
        PixelFormat::from_name(&self.pixel_format).ok_or_else(|| GenicamConfigError {
            field: "pixel_format",
            reason: format!(
                "is {:?}: supported are Coord3D_C16, Coord3D_AC16, Coord3D_AC16_Planar, Coord3D_C32f, Coord3D_ABC32f",
                truncate(&self.pixel_format)
            ),
        })
    }

    pub fn validate(&self) -> Result<(), GenicamConfigError> {
        let err = |field, reason: &str| {
            Err(GenicamConfigError {
                field,
                reason: reason.to_string(),
            })
        };
        self.format()?;
        if !(1..=4096).contains(&self.profiles_per_buffer) {
            return err("profiles_per_buffer", "must be between 1 and 4096");
        }
        if let Some(mode) = &self.output_mode {
            if !CALIBRATED_OUTPUT_MODES.contains(&mode.as_str()) {
                return Err(GenicamConfigError {
                    field: "output_mode",
                    reason: format!(
                        "is {:?}: only calibrated or rectified modes give lengths ({})",
                        truncate(mode),
                        CALIBRATED_OUTPUT_MODES.join(", ")
                    ),
                });
            }
        }
        if !matches!(
            self.trigger_selector.as_str(),
            "FrameStart" | "LineStart" | "FrameBurstStart" | "AcquisitionStart"
        ) {
            return err(
                "trigger_selector",
                "must be FrameStart, LineStart, FrameBurstStart or AcquisitionStart",
            );
        }
        if !(1..=64).contains(&self.median_of) {
            return err("median_of", "must be between 1 and 64");
        }
        if self.median_of > 1 && self.acquisition == Acquisition::SoftwareTrigger {
            return err("median_of", "applies to acquisition = \"free-run\" only");
        }
        if let Some(size) = self.packet_size {
            if !(576..=16_384).contains(&size) {
                return err("packet_size", "must be between 576 and 16384 bytes");
            }
        }
        if let Err(reason) = self.axes.validate() {
            return err("axes", reason);
        }
        for field in [&self.chunks.frame_counter, &self.chunks.timestamp]
            .into_iter()
            .flatten()
        {
            if let Err(reason) = field.field() {
                return err("chunks", reason);
            }
        }
        if self.chunks.timestamp.is_some()
            && !(1..=1_000_000_000).contains(&self.chunks.timestamp_tick_ns)
        {
            return err("chunks.timestamp_tick_ns", "must be between 1 and 1e9 ns");
        }
        Ok(())
    }
}

/// At most 64 characters of an operator's string, for error texts.
pub(crate) fn truncate(s: &str) -> String {
    s.chars().take(64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selectors_parse_and_bad_ones_are_refused() {
        assert_eq!(
            DeviceSelector::parse("serial:AT-1234").unwrap(),
            DeviceSelector::Serial("AT-1234".into())
        );
        assert_eq!(
            DeviceSelector::parse("user-id:cell 3").unwrap(),
            DeviceSelector::UserId("cell 3".into())
        );
        assert_eq!(
            DeviceSelector::parse("ip:192.168.10.30").unwrap(),
            DeviceSelector::Ip(Ipv4Addr::new(192, 168, 10, 30))
        );
        for bad in [
            "192.168.10.30:7500",
            "ip:300.1.1.1",
            "serial:",
            "mac:00:11",
            "",
            "serial:a\u{0}b",
        ] {
            assert!(DeviceSelector::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn defaults_are_valid_and_bad_fields_are_named() {
        GenicamConfig::default().validate().unwrap();
        let bad = |f: fn(&mut GenicamConfig)| {
            let mut c = GenicamConfig::default();
            f(&mut c);
            c.validate().unwrap_err().field
        };
        assert_eq!(bad(|c| c.pixel_format = "Mono8".into()), "pixel_format");
        assert_eq!(bad(|c| c.profiles_per_buffer = 0), "profiles_per_buffer");
        assert_eq!(
            bad(|c| c.output_mode = Some("UncalibratedC".into())),
            "output_mode"
        );
        assert_eq!(bad(|c| c.median_of = 3), "median_of");
        assert_eq!(bad(|c| c.packet_size = Some(100)), "packet_size");
        assert_eq!(
            bad(|c| c.trigger_selector = "Line0".into()),
            "trigger_selector"
        );
        assert_eq!(bad(|c| c.axes.y.sign = 2), "axes");
    }

    #[test]
    fn toml_section_parses_with_defaults() {
        let c: GenicamConfig = toml::from_str(
            "pixel_format = \"Coord3D_AC16\"\nacquisition = \"free-run\"\nmedian_of = 3\n\
             [axes]\ny = { axis = \"A\", sign = -1 }\nz = { axis = \"C\", offset_mm = 12.5 }\n\
             [chunks]\ntimestamp = { chunk_id = 0x66, offset = 0, bytes = 8 }\ntimestamp_tick_ns = 1\n",
        )
        .unwrap();
        c.validate().unwrap();
        assert_eq!(c.format().unwrap(), PixelFormat::Coord3dAc16);
        assert_eq!(c.axes.y.sign, -1);
        assert_eq!(c.axes.z.offset_mm, 12.5);
        assert_eq!(
            c.chunks.timestamp.as_ref().unwrap().field().unwrap().order,
            Endianness::Big
        );
        assert!(toml::from_str::<GenicamConfig>("pixelformat = \"x\"\n").is_err());
    }
}
