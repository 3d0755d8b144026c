//! The independent check of the Modbus register map: `pymodbus` (PyPI), a client we did not
//! write, runs a whole campaign against a daemon on the mock cell as a PLC program would:
//! baseline, start, a repeated write, refused writes with their exception codes, moving the
//! mock's jig (over the mock cell's control port, `protocol/mock-cell.md`) when the job asks
//! and answering `jig_moved`, accept, and reading the result's key figures, which are
//! checked here against the stored result. Floats are decoded in Python with `struct`,
//! independently of our decoder.
//!
//! Skipped, with the reason printed, when the module is absent, unless
//! `SCPCAL_REQUIRE_PYMODBUS` is set (`.ci/run` installs it and sets that).

use crate::harness::{config, start_cell, RobotLink};
use crate::plc::modbus::PlcDaemon;
use scpcal::daemon::store::Store;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};

const PLC: &str = r#"
import signal, socket, struct, sys, time
signal.alarm(120)  # ends the process (no handler) if anything hangs
from pymodbus.client import ModbusTcpClient

host, port, control_port, campaign = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
plc = ModbusTcpClient(host, port=port)
assert plc.connect(), "connect"
control = socket.create_connection((host, control_port))
control_lines = control.makefile("r")

def inputs():
    r = plc.read_input_registers(0, count=88)
    assert not r.isError(), r
    return r.registers

def write(addr, values):
    r = plc.write_registers(addr, values)
    return r.exception_code if r.isError() else 0

def f32(regs, at):
    return struct.unpack(">f", struct.pack(">HH", regs[at], regs[at + 1]))[0]

def text(regs, at, n):
    raw = b"".join(struct.pack(">H", w) for w in regs[at:at + n])
    return raw.split(b"\0")[0].decode()

seq = 0
def command(code):
    global seq
    seq += 1
    exc = write(0, [code, seq])
    if exc:
        return exc
    deadline = time.time() + 30
    while True:
        r = inputs()
        if r[4] == seq and r[5] != 2:
            assert r[5] == 3, ("command", code, "status", r[5])
            return 0
        assert time.time() < deadline, ("no answer to", code)
        time.sleep(0.02)

assert write(1, [0]) == 0  # the baseline, on every connection
print("exception accept_idle", command(3))
print("exception bad_address", write(500, [1]))
print("exception unknown_command", command(77))
name = campaign.encode().ljust(32, b"\0")
assert write(2, list(struct.unpack(">16H", name))) == 0
assert command(1) == 0
print("repeat", write(0, [1, seq]))  # the same block again: no second job
job = text(inputs(), 48, 16)
print("job", job)
states = []
while True:
    r = inputs()
    if not states or states[-1] != r[2]:
        states.append(r[2])
    if r[2] == 3:
        control.sendall(b"next-placement\n")
        print("control", control_lines.readline().strip())
        assert command(2) == 0
    elif r[2] == 4:
        break
    elif r[2] in (6, 7):
        raise SystemExit("the job stopped: state %d result code %d" % (r[2], r[3]))
    else:
        time.sleep(0.02)
print("deciding result_code", r[3], "verdict", r[14])
assert command(3) == 0
r = inputs()
print("states", " ".join(str(s) for s in states + [r[2]]))
print("done result_code", r[3])
print("scp", " ".join(repr(f32(r, 16 + 2 * i)) for i in range(6)))
print("calibration", text(r, 64, 8))
print("result_job", text(r, 72, 16))
print("age", (r[46] << 16) | r[47])
plc.close()
"#;

fn python_has_pymodbus() -> Result<(), String> {
    let out = std::process::Command::new("python3")
        .args(["-c", "import pymodbus.client"])
        .output()
        .map_err(|e| format!("python3 not runnable: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import pymodbus (pip install pymodbus): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// The mock cell's control port (`protocol/mock-cell.md`) on a free loopback port.
pub async fn control_port(cell: Arc<scpcal::mock::cell::MockCell>) -> u16 {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        while let Ok((stream, _)) = listener.accept().await {
            let cell = cell.clone();
            tokio::spawn(async move {
                let (read, mut write) = stream.into_split();
                let mut lines = BufReader::new(read).lines();
                while let Ok(Some(line)) = lines.next_line().await {
                    let reply = scpcal::cli::mock_cell::control_command(&line, &cell);
                    if write
                        .write_all(format!("{reply}\n").as_bytes())
                        .await
                        .is_err()
                    {
                        return;
                    }
                }
            });
        }
    });
    port
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pymodbus_runs_a_campaign_as_a_plc_would() {
    if let Err(why) = python_has_pymodbus() {
        if std::env::var_os("SCPCAL_REQUIRE_PYMODBUS").is_some() {
            panic!("SCPCAL_REQUIRE_PYMODBUS is set but {why}");
        }
        eprintln!("skipped: {why}");
        return;
    }
    let cell = Arc::new(start_cell(3000.0, false).await);
    let dir = tempfile::tempdir().unwrap();
    let daemon = PlcDaemon::start(config(&cell, dir.path(), RobotLink::Tcp)).await;
    let control = control_port(cell.clone()).await;
    let run = tokio::process::Command::new("python3")
        .args([
            "-u",
            "-c",
            PLC,
            "127.0.0.1",
            &daemon.modbus.port().to_string(),
            &control.to_string(),
            // The default campaign, named (the quick one is too short for its result to pass).
            "default",
        ])
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(Duration::from_secs(150), run)
        .await
        .expect("pymodbus finished within 150 s")
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "the pymodbus PLC failed: {out:?}\nstdout: {stdout}\nstderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let field = |name: &str| {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(name).map(|v| v.trim().to_string()))
            .unwrap_or_else(|| panic!("no `{name}` in {stdout}"))
    };
    assert_eq!(field("exception accept_idle"), "6");
    assert_eq!(field("exception bad_address"), "2");
    assert_eq!(field("exception unknown_command"), "3");
    assert_eq!(field("repeat"), "0");
    assert_eq!(field("deciding result_code"), "10 verdict 1");
    assert_eq!(field("done result_code"), "20");
    // Idle 0 → (preparing 1, running 2, waiting 3)* → deciding 4 → done 5.
    let states: Vec<u16> = field("states")
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(states.last(), Some(&5), "{states:?}");
    assert!(states.contains(&3) && states.contains(&4), "{states:?}");
    assert_eq!(field("control"), "ok placement 1 B");
    let job = field("job");
    assert_eq!(field("result_job"), job);
    let store = Store::open(&daemon.state_dir).unwrap();
    assert_eq!(store.campaign_ids().unwrap(), vec![job.clone()], "one job");
    let result = store.load_result(&job).unwrap().expect("result.json");
    let active = store.active().unwrap().expect("active calibration");
    assert_eq!(field("calibration"), active.id);
    let scp: Vec<f64> = field("scp")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let want = result.report.sensor;
    for (got, want) in scp
        .iter()
        .zip([want.x, want.y, want.z, want.rx, want.ry, want.rz])
    {
        assert_eq!(*got as f32, want as f32, "{scp:?}");
    }
    let age: u64 = field("age").parse().unwrap();
    assert!(age < 120, "age {age}");
    daemon.stop().await;
}
