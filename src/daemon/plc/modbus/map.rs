//! The register map of `protocol/modbus.md`, pure: the input registers as a function of the
//! job, and the command handshake on the holding registers as a small state machine. No
//! socket, no engine: the server (`server.rs`) feeds it and carries out what it decides.
//!
//! Poses in the registers are `trans-rz-ry-rx` (`T = Trans(x,y,z)·Rz(rz)·Ry(ry)·Rx(rx)`),
//! mm and degrees, as IEEE 754 single floats over two registers, high word first.

use crate::core::verify::DriftVerdict;
use crate::daemon::api::{EngineError, Status};
use crate::daemon::job::{Job, JobCommand, Step};
use crate::report::verdict::Outcome;

/// The map's version (input register 0); a change of layout changes it.
pub const MAP_VERSION: u16 = 1;

/// Holding registers: command, sequence, campaign name.
pub const HR_COMMAND: u16 = 0;
pub const HR_SEQUENCE: u16 = 1;
pub const HR_CAMPAIGN: u16 = 2;
/// Registers of the campaign name (2 ASCII characters each).
pub const CAMPAIGN_REGISTERS: u16 = 16;
pub const HOLDING_COUNT: u16 = HR_CAMPAIGN + CAMPAIGN_REGISTERS;
/// The input registers again, read-only, as holding registers from this address on (for
/// PLC clients that can read only holding registers).
pub const INPUT_MIRROR: u16 = 1000;

/// Input register addresses.
pub mod ir {
    pub const MAP_VERSION: u16 = 0;
    pub const HEARTBEAT: u16 = 1;
    pub const STATE: u16 = 2;
    pub const RESULT_CODE: u16 = 3;
    pub const COMMAND_ACK: u16 = 4;
    pub const COMMAND_STATUS: u16 = 5;
    pub const COMMAND_CODE: u16 = 6;
    pub const FLAGS: u16 = 7;
    pub const STEP: u16 = 8;
    pub const PLACEMENT: u16 = 9;
    pub const PLACEMENTS: u16 = 10;
    pub const POSES_DONE: u16 = 11;
    pub const POSES_PLANNED: u16 = 12;
    pub const PROGRESS_PERMILLE: u16 = 13;
    pub const VERDICT: u16 = 14;
    pub const RESERVED_15: u16 = 15;
    /// x, y, z, rx, ry, rz: 6 floats, 12 registers.
    pub const SCP: u16 = 16;
    pub const SCP_STD: u16 = 28;
    pub const VERIFY_DEVIATION_MM: u16 = 40;
    pub const VERIFY_VERDICT: u16 = 42;
    /// The last `verify`'s statistical test: 0 none, 1 ok, 2 drift, 3 recalibrate.
    pub const VERIFY_TEST_VERDICT: u16 = 43;
    /// The last `verify`'s estimated change of the sensor origin, mm (f32; NaN: no test).
    pub const ESTIMATED_CHANGE_MM: u16 = 44;
    /// Age of the active calibration, s, u32 high word first.
    pub const CALIBRATION_AGE_S: u16 = 46;
    pub const JOB_ID: u16 = 48;
    pub const CALIBRATION_ID: u16 = 64;
    pub const RESULT_JOB_ID: u16 = 72;
    pub const COUNT: u16 = 88;
}

/// Flag bits of input register `flags`.
pub mod flag {
    pub const JIG_MOVE_REQUESTED: u16 = 1 << 0;
    pub const RESULT_READY: u16 = 1 << 1;
    pub const RESUMABLE: u16 = 1 << 2;
    pub const ROBOT_READY: u16 = 1 << 3;
    pub const SENSOR_READY: u16 = 1 << 4;
    pub const CALIBRATION_ACTIVE: u16 = 1 << 5;
    pub const VERIFYING: u16 = 1 << 6;
    /// Scheduled checks may move the robot unattended (`[verify] unattended` or command 9).
    pub const UNATTENDED_VERIFICATION: u16 = 1 << 7;
}

/// A command's number in holding register `command`.
pub fn command_of(code: u16) -> Option<JobCommand> {
    Some(match code {
        1 => JobCommand::Start,
        2 => JobCommand::JigMoved,
        3 => JobCommand::Accept,
        4 => JobCommand::Reject,
        5 => JobCommand::Abort,
        6 => JobCommand::Stop,
        7 => JobCommand::Resume,
        8 => JobCommand::Verify,
        9 => JobCommand::AllowUnattended,
        10 => JobCommand::RevokeUnattended,
        _ => return None,
    })
}

pub fn code_of(command: JobCommand) -> u16 {
    match command {
        JobCommand::Start => 1,
        JobCommand::JigMoved => 2,
        JobCommand::Accept => 3,
        JobCommand::Reject => 4,
        JobCommand::Abort => 5,
        JobCommand::Stop => 6,
        JobCommand::Resume => 7,
        JobCommand::Verify => 8,
        JobCommand::AllowUnattended => 9,
        JobCommand::RevokeUnattended => 10,
    }
}

/// What became of the last command (input register `command_status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandStatus {
    /// No command since the daemon started.
    None = 0,
    /// The first sequence number written after the daemon started: taken as the baseline,
    /// not executed (a register left set before a restart must not move the robot).
    Baseline = 1,
    /// Handed to the engine; its answer is awaited.
    Pending = 2,
    /// The engine carried it out.
    Done = 3,
    /// Refused at once: the job state does not allow it (exception 06 to the write).
    RefusedState = 4,
    /// Refused at once: unknown command number or unreadable campaign name (exception 03).
    RefusedValue = 5,
    /// The engine refused it: it does not fit the campaign's phase.
    WrongPhase = 6,
    /// The engine refused it: no such campaign (or calibration).
    NotFound = 7,
    /// The engine refused it: not acceptable (e.g. a failing result to accept).
    Invalid = 8,
    /// A device failed while carrying it out.
    Device = 9,
    /// Saving failed.
    Storage = 10,
    /// The daemon is shutting down.
    ShuttingDown = 11,
    /// The engine did not answer within `command_timeout_ms`; it may still act on it.
    Timeout = 12,
}

impl CommandStatus {
    pub fn of_engine(result: &Result<(), EngineError>) -> Self {
        match result {
            Ok(()) => CommandStatus::Done,
            Err(EngineError::WrongPhase(_)) => CommandStatus::WrongPhase,
            Err(EngineError::NotFound(_)) => CommandStatus::NotFound,
            Err(EngineError::Invalid(_)) => CommandStatus::Invalid,
            Err(EngineError::Device(_)) => CommandStatus::Device,
            Err(EngineError::Storage(_)) => CommandStatus::Storage,
            Err(EngineError::ShuttingDown) => CommandStatus::ShuttingDown,
        }
    }
}

/// Why a request is answered with an exception (its Modbus code in brackets).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// (01) A function the map does not serve.
    IllegalFunction,
    /// (02) Registers outside the map, or a write to a read-only register.
    IllegalAddress,
    /// (03) A quantity out of range, an unknown command, an unreadable campaign name.
    IllegalValue,
    /// (06) The job state does not allow the command now.
    Busy,
}

impl Refusal {
    pub fn code(self) -> u8 {
        match self {
            Refusal::IllegalFunction => 0x01,
            Refusal::IllegalAddress => 0x02,
            Refusal::IllegalValue => 0x03,
            Refusal::Busy => 0x06,
        }
    }
}

/// A command the handshake accepted, for the server to hand to the engine.
#[derive(Debug, Clone, PartialEq)]
pub struct Accepted {
    pub sequence: u16,
    pub command: JobCommand,
    /// `start`'s campaign; `None`: the default one.
    pub campaign: Option<String>,
}

/// The holding registers and the command handshake, shared by every connection.
#[derive(Debug, Clone, Default)]
pub struct Handshake {
    holding: [u16; HOLDING_COUNT as usize],
    /// The last sequence number taken; `None` until the first write after start.
    last_sequence: Option<u16>,
    ack: u16,
    command_code: u16,
    status: Option<CommandStatus>,
}

/// The most registers one read may ask for (Modbus: 125).
pub const MAX_READ: u16 = 125;
/// The most registers one write may carry (Modbus: 123).
pub const MAX_WRITE: u16 = 123;

fn range_in(addr: u16, count: u16, limit: u16) -> bool {
    (addr as u32) + (count as u32) <= limit as u32
}

impl Handshake {
    /// Reads holding registers (the command block, or the input mirror from `inputs`).
    pub fn read_holding(&self, addr: u16, count: u16, inputs: &[u16]) -> Result<Vec<u16>, Refusal> {
        if count == 0 || count > MAX_READ {
            return Err(Refusal::IllegalValue);
        }
        if range_in(addr, count, HOLDING_COUNT) {
            return Ok(self.holding[addr as usize..(addr + count) as usize].to_vec());
        }
        if addr >= INPUT_MIRROR {
            return read_slice(inputs, addr - INPUT_MIRROR, count);
        }
        Err(Refusal::IllegalAddress)
    }

    /// A write of `values` from `addr` on, judged against the job as it is now. The values
    /// are stored only when the whole range is in the map. A write that brings a new
    /// sequence number consumes it whatever follows, so that a refused command left in the
    /// registers never runs later; a write repeating the last number does nothing.
    pub fn write(
        &mut self,
        addr: u16,
        values: &[u16],
        job: &Job,
    ) -> Result<Option<Accepted>, Refusal> {
        let count = values.len() as u16;
        if values.is_empty() || values.len() > MAX_WRITE as usize {
            return Err(Refusal::IllegalValue);
        }
        if !range_in(addr, count, HOLDING_COUNT) {
            return Err(Refusal::IllegalAddress);
        }
        self.holding[addr as usize..(addr + count) as usize].copy_from_slice(values);
        let covers_sequence = addr <= HR_SEQUENCE && HR_SEQUENCE < addr + count;
        if !covers_sequence {
            return Ok(None);
        }
        let sequence = self.holding[HR_SEQUENCE as usize];
        let previous = self.last_sequence.replace(sequence);
        if sequence == 0 {
            // 0 is never a command: the PLC's way to set the baseline on connecting.
            self.ack = 0;
            self.status = None;
            return Ok(None);
        }
        match previous {
            None => {
                self.ack = sequence;
                self.status = Some(CommandStatus::Baseline);
                return Ok(None);
            }
            Some(p) if p == sequence => return Ok(None),
            Some(_) => {}
        }
        self.ack = sequence;
        self.command_code = self.holding[HR_COMMAND as usize];
        let refuse = |me: &mut Self, status, refusal| {
            me.status = Some(status);
            Err(refusal)
        };
        let Some(command) = command_of(self.command_code) else {
            return refuse(self, CommandStatus::RefusedValue, Refusal::IllegalValue);
        };
        let campaign = match command {
            JobCommand::Start => match self.campaign_name() {
                Ok(name) => name,
                Err(()) => return refuse(self, CommandStatus::RefusedValue, Refusal::IllegalValue),
            },
            _ => None,
        };
        if !job.allows(command) {
            return refuse(self, CommandStatus::RefusedState, Refusal::Busy);
        }
        self.status = Some(CommandStatus::Pending);
        Ok(Some(Accepted {
            sequence,
            command,
            campaign,
        }))
    }

    /// The engine's answer to the command of `sequence` (ignored when a newer one was taken
    /// meanwhile: the registers show the newest command).
    pub fn finished(&mut self, sequence: u16, status: CommandStatus) {
        if self.ack == sequence && self.status == Some(CommandStatus::Pending) {
            self.status = Some(status);
        }
    }

    /// The campaign name of holding registers 2..17: ASCII, two characters per register,
    /// high byte first, NUL-padded; all NUL is the default campaign.
    fn campaign_name(&self) -> Result<Option<String>, ()> {
        let start = HR_CAMPAIGN as usize;
        let bytes: Vec<u8> = self.holding[start..start + CAMPAIGN_REGISTERS as usize]
            .iter()
            .flat_map(|w| w.to_be_bytes())
            .collect();
        let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
        // Nothing but NUL may follow the end of the name.
        if bytes[end..].iter().any(|b| *b != 0) {
            return Err(());
        }
        let name = &bytes[..end];
        if name.is_empty() {
            return Ok(None);
        }
        if !name
            .iter()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
        {
            return Err(());
        }
        Ok(Some(String::from_utf8_lossy(name).into_owned()))
    }

    /// The input registers for `job` (`status` for the devices), with the engine's
    /// `heartbeat` and the time `now_unix_s`.
    pub fn input_registers(
        &self,
        job: &Job,
        status: &Status,
        heartbeat: u64,
        now_unix_s: u64,
    ) -> Vec<u16> {
        let mut r = vec![0u16; ir::COUNT as usize];
        let mut set = |at: u16, v: u16| r[at as usize] = v;
        set(ir::MAP_VERSION, MAP_VERSION);
        set(ir::HEARTBEAT, heartbeat as u16);
        set(ir::STATE, job.state_code);
        set(ir::RESULT_CODE, job.result_code_number);
        set(ir::COMMAND_ACK, self.ack);
        set(ir::COMMAND_STATUS, self.status.map_or(0, |s| s as u16));
        set(ir::COMMAND_CODE, self.command_code);
        let mut flags = 0;
        let mut flag_if = |on: bool, bit: u16| {
            if on {
                flags |= bit
            }
        };
        flag_if(job.jig_move_requested, flag::JIG_MOVE_REQUESTED);
        flag_if(
            job.state == crate::daemon::job::JobState::Deciding,
            flag::RESULT_READY,
        );
        flag_if(job.resumable, flag::RESUMABLE);
        flag_if(status.robot == "connected", flag::ROBOT_READY);
        flag_if(status.sensor == "connected", flag::SENSOR_READY);
        flag_if(job.calibration.is_some(), flag::CALIBRATION_ACTIVE);
        flag_if(job.step == Some(Step::Verifying), flag::VERIFYING);
        flag_if(
            job.unattended_verification.allowed,
            flag::UNATTENDED_VERIFICATION,
        );
        set(ir::FLAGS, flags);
        set(
            ir::STEP,
            match job.step {
                None => 0,
                Some(Step::Measuring) => 1,
                Some(Step::Identifying) => 2,
                Some(Step::Verifying) => 3,
            },
        );
        set(ir::PLACEMENT, job.placement.map_or(0xFFFF, saturate));
        set(ir::PLACEMENTS, saturate(job.placements));
        set(ir::POSES_DONE, saturate(job.poses_done));
        set(ir::POSES_PLANNED, saturate(job.poses_planned));
        set(ir::PROGRESS_PERMILLE, job.progress_permille);
        let result = job.result.as_ref();
        set(ir::VERDICT, verdict_code(result.and_then(|r| r.verdict)));
        let pose = |p: Option<crate::core::pose::Pose6>| match p {
            Some(p) => [p.x, p.y, p.z, p.rx, p.ry, p.rz],
            None => [f64::NAN; 6],
        };
        put_floats(&mut r, ir::SCP, &pose(result.map(|r| r.t_flange_sensor)));
        put_floats(
            &mut r,
            ir::SCP_STD,
            &pose(result.and_then(|r| r.t_flange_sensor_std)),
        );
        let verify = job.verify.as_ref();
        put_floats(
            &mut r,
            ir::VERIFY_DEVIATION_MM,
            &[verify.map_or(f64::NAN, |v| v.max_deviation_mm)],
        );
        r[ir::VERIFY_VERDICT as usize] = verdict_code(verify.map(|v| v.verdict));
        let test = verify.and_then(|v| v.test.as_ref());
        r[ir::VERIFY_TEST_VERDICT as usize] = test.map_or(0, |t| match t.verdict {
            DriftVerdict::Ok => 1,
            DriftVerdict::Drift => 2,
            DriftVerdict::Recalibrate => 3,
        });
        put_floats(
            &mut r,
            ir::ESTIMATED_CHANGE_MM,
            &[test.map_or(f64::NAN, |t| t.translation_change_mm)],
        );
        let age = job
            .calibration
            .as_ref()
            .and_then(|c| c.accepted_unix_s)
            .map_or(u32::MAX, |t| {
                now_unix_s.saturating_sub(t).min(u32::MAX as u64 - 1) as u32
            });
        r[ir::CALIBRATION_AGE_S as usize] = (age >> 16) as u16;
        r[ir::CALIBRATION_AGE_S as usize + 1] = age as u16;
        put_ascii(&mut r, ir::JOB_ID, 16, job.job_id.as_deref());
        put_ascii(
            &mut r,
            ir::CALIBRATION_ID,
            8,
            job.calibration.as_ref().map(|c| c.id.as_str()),
        );
        put_ascii(
            &mut r,
            ir::RESULT_JOB_ID,
            16,
            result.map(|r| r.campaign.as_str()),
        );
        r
    }
}

/// Reads `count` registers of `from` at `addr`.
pub fn read_slice(from: &[u16], addr: u16, count: u16) -> Result<Vec<u16>, Refusal> {
    if count == 0 || count > MAX_READ {
        return Err(Refusal::IllegalValue);
    }
    if (addr as usize) + (count as usize) > from.len() {
        return Err(Refusal::IllegalAddress);
    }
    Ok(from[addr as usize..(addr + count) as usize].to_vec())
}

fn saturate(n: usize) -> u16 {
    n.min(0xFFFE) as u16
}

fn verdict_code(v: Option<Outcome>) -> u16 {
    match v {
        None => 0,
        Some(Outcome::Pass) => 1,
        Some(Outcome::Fail) => 2,
    }
}

/// Floats as IEEE 754 singles, two registers each, high word first.
fn put_floats(r: &mut [u16], at: u16, values: &[f64]) {
    for (i, v) in values.iter().enumerate() {
        let bits = (*v as f32).to_bits();
        r[at as usize + 2 * i] = (bits >> 16) as u16;
        r[at as usize + 2 * i + 1] = bits as u16;
    }
}

/// The float at `at` (the inverse of the encoding above).
pub fn float_at(r: &[u16], at: u16) -> f32 {
    f32::from_bits(((r[at as usize] as u32) << 16) | r[at as usize + 1] as u32)
}

/// ASCII in `registers` registers, two characters each, high byte first, NUL-padded; cut at
/// the capacity (ids are shorter).
fn put_ascii(r: &mut [u16], at: u16, registers: u16, text: Option<&str>) {
    let bytes: Vec<u8> = text
        .unwrap_or("")
        .bytes()
        .map(|b| if b.is_ascii() { b } else { b'?' })
        .take(2 * registers as usize)
        .collect();
    for (i, pair) in bytes.chunks(2).enumerate() {
        let hi = pair[0] as u16;
        let lo = pair.get(1).copied().unwrap_or(0) as u16;
        r[at as usize + i] = (hi << 8) | lo;
    }
}

/// The text of `registers` registers at `at` (the inverse of the encoding above).
pub fn ascii_at(r: &[u16], at: u16, registers: u16) -> String {
    let bytes: Vec<u8> = r[at as usize..(at + registers) as usize]
        .iter()
        .flat_map(|w| w.to_be_bytes())
        .take_while(|b| *b != 0)
        .collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// The campaign name as holding registers 2..17 take it (for clients: the demo, tests).
pub fn campaign_registers(name: &str) -> Option<Vec<u16>> {
    if name.len() > 2 * CAMPAIGN_REGISTERS as usize || !name.is_ascii() {
        return None;
    }
    let mut r = vec![0u16; CAMPAIGN_REGISTERS as usize];
    put_ascii(&mut r, 0, CAMPAIGN_REGISTERS, Some(name));
    Some(r)
}

#[cfg(test)]
#[path = "map_tests.rs"]
mod tests;
