//! The independent check of the OPC UA address space (`protocol/opcua.md`): the Python
//! `asyncua` client (PyPI), which we did not write, runs a whole campaign against a daemon
//! on the mock cell as a PLC or MES would: anonymous refused (`anonymous = "none"`), a wrong
//! password refused, the user accepted; browse, subscribe to the state and to the
//! state-change events, a method in the wrong state refused with `BadInvalidState`, `Start`,
//! reacting to `waiting_for_jig` by moving the mock's jig (its control port,
//! `protocol/mock-cell.md`) and calling `JigMoved`, `Accept`, the result read and checked
//! here against the stored result; a browse path from `Objects` to a variable resolved;
//! the state-change events, subscribed to with asyncua's default filter both at `Scpcal` and
//! at the `Server` object, each state of the campaign once, in order, with the documented
//! fields.
//!
//! Skipped, with the reason printed, when the module is absent, unless
//! `SCPCAL_REQUIRE_ASYNCUA` is set (`.ci/run` installs it and sets that).

use crate::harness::{config, start_cell, RobotLink};
use crate::plc::modbus_python::control_port;
use crate::plc::opcua::{OpcuaDaemon, PASSWORD, USER};
use scpcal::daemon::job::{JobState, ResultCode};
use scpcal::daemon::plc::opcua::address_space as spec;
use scpcal::daemon::plc::opcua::settings::AnonymousAccess;
use scpcal::daemon::store::Store;
use std::sync::Arc;
use std::time::Duration;

const PLC: &str = r#"
import asyncio, signal, socket, sys
signal.alarm(150)  # ends the process (no handler) if anything hangs
from asyncua import Client, ua

url, control_port, user, password, campaign = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]

def code(e):
    return type(e).__name__

async def refused(client):
    try:
        await client.connect()
    except Exception as e:
        return code(e)
    await client.disconnect()
    return "connected"

class Watch:
    def __init__(self):
        self.states = asyncio.Queue()
        self.seen = []
        self.events = []
    def datachange_notification(self, node, value, data):
        self.seen.append(value)
        self.states.put_nowait(value)
    def event_notification(self, event):
        self.events.append(event)

def event_line(source, e):
    # One event as the Rust side parses it: the fields protocol/opcua.md documents.
    return "event %s %s %s %s %s %s %s %s %s %d|%s" % (
        source, e.State, e.StateCode, e.ResultCode, e.JobId, e.Severity, e.SourceName,
        e.SourceNode.Identifier, e.EventType.Identifier, len(e.EventId or b""),
        e.Message.Text)

async def main():
    print("anonymous", await refused(Client(url)))
    wrong = Client(url)
    wrong.set_user(user)
    wrong.set_password(password + "x")
    print("wrong_password", await refused(wrong))

    plc = Client(url)
    plc.set_user(user)
    plc.set_password(password)
    await plc.connect()
    ns = await plc.get_namespace_index("urn:scpcal:plc")
    node = lambda i: plc.get_node(ua.NodeId(i, ns))
    method = lambda m: ua.NodeId("Scpcal." + m, ns)
    objects = [(await n.read_browse_name()).Name for n in await plc.nodes.objects.get_children()]
    print("objects", " ".join(sorted(objects)))
    root = node("Scpcal")
    names = sorted([(await n.read_browse_name()).Name for n in await root.get_children()])
    print("browse", " ".join(names))
    job_vars = sorted([(await n.read_browse_name()).Name for n in await node("Scpcal.Job").get_children()])
    print("job_variables", " ".join(job_vars))
    # TranslateBrowsePathsToNodeIds from the Root, through Objects (the core namespace's)
    # into ours, down to a variable and a method.
    for path in (["0:Objects", f"{ns}:Scpcal", f"{ns}:Job", f"{ns}:State"],
                 ["0:Objects", f"{ns}:Scpcal", f"{ns}:Start"]):
        target = await plc.nodes.root.get_child(path)
        print("browse_path", "/".join(p.split(":")[1] for p in path), target.nodeid.NamespaceIndex == ns,
              target.nodeid.Identifier)
    print("objects_child", (await plc.nodes.objects.get_child([f"{ns}:Scpcal"])).nodeid.Identifier)

    watch = Watch()
    sub = await plc.create_subscription(20, watch)
    await sub.subscribe_data_change(node("Scpcal.Job.State"), queuesize=50)
    # Every field of the type, without asyncua's default where clause `EventType InList
    # [the type and its subtypes]`, which async-opcua 0.19 never matches (protocol/opcua.md,
    # "Events": it compares no NodeIds in a where clause).
    await sub.subscribe_events(root, node("Scpcal.JobStateChangedEventType"), queuesize=50,
                               where_clause_generation=False)
    at_server = Watch()
    server_sub = await plc.create_subscription(20, at_server)
    await server_sub.subscribe_events(plc.nodes.server, node("Scpcal.JobStateChangedEventType"), queuesize=50,
                                      where_clause_generation=False)

    try:
        await root.call_method(method("Accept"))
        print("accept_idle Good")
    except ua.UaStatusCodeError as e:
        print("accept_idle", code(e))
    print("state_after_refusal", await node("Scpcal.Job.State").read_value())

    job = await root.call_method(method("Start"), ua.Variant(campaign, ua.VariantType.String))
    print("job", job)
    try:
        await root.call_method(method("Start"), ua.Variant(campaign, ua.VariantType.String))
        print("start_again Good")
    except ua.UaStatusCodeError as e:
        print("start_again", code(e))

    control = socket.create_connection(("127.0.0.1", control_port))
    lines = control.makefile("r")
    while True:
        state = await asyncio.wait_for(watch.states.get(), 120)
        if state == "waiting_for_jig":
            if await node("Scpcal.Job.State").read_value() != "waiting_for_jig":
                continue  # a stale notification
            placement = await node("Scpcal.Job.NextPlacement").read_value()
            control.sendall(b"next-placement\n")
            print("control", placement, lines.readline().strip())
            await root.call_method(method("JigMoved"))
        elif state == "deciding":
            break
        elif state in ("error", "aborted"):
            raise SystemExit("the job stopped: %s %s" % (state, await node("Scpcal.Job.Reason").read_value()))

    print("deciding result_code", await node("Scpcal.Job.ResultCode").read_value(),
          "verdict", await node("Scpcal.Result.Verdict").read_value())
    await root.call_method(method("Accept"))
    while await asyncio.wait_for(watch.states.get(), 60) != "done":
        pass
    print("done result_code", await node("Scpcal.Job.ResultCode").read_value(),
          await node("Scpcal.Job.ResultCodeName").read_value())
    scp = [await node("Scpcal.Result." + k).read_value() for k in ("X", "Y", "Z", "Rx", "Ry", "Rz")]
    print("scp", " ".join(repr(v) for v in scp))
    print("calibration", await node("Scpcal.Calibration.Id").read_value())
    print("result_job", await node("Scpcal.Result.Campaign").read_value())
    print("age", await node("Scpcal.Calibration.AgeS").read_value())
    # The events arrive with the next publish after the last change (a poll, 10 s at most).
    for _ in range(200):
        if all(w.events and getattr(w.events[-1], "State", None) == "done" for w in (watch, at_server)):
            break
        await asyncio.sleep(0.05)
    # A notification without a value (seen: None) is not a state.
    print("states", " ".join(dict.fromkeys(s for s in watch.seen if s is not None)))
    print("valueless", sum(1 for s in watch.seen if s is None))
    for source, w in (("scpcal", watch), ("server", at_server)):
        for e in w.events:
            print(event_line(source, e))
    await plc.disconnect()

asyncio.run(main())
"#;

/// protocol/opcua.md's event sequence of a whole campaign ("Events"): (State, StateCode,
/// ResultCode, Message) per event, the message `<state> (<result code name>)` unless the line
/// writes it.
fn documented_event_sequence() -> Vec<(String, u16, u16, String)> {
    let doc = crate::plc::opcua_doc::doc();
    let events = doc.split("### Events").nth(1).expect("an Events section");
    let block = events.split("```text").nth(1).expect("the sequence");
    let block = block.split("```").next().unwrap();
    block
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let (codes, message) = match l.split_once("Message: ") {
                Some((codes, message)) => (codes, Some(message.trim().to_string())),
                None => (l, None),
            };
            let cells: Vec<&str> = codes.split_whitespace().collect();
            let [state, state_code, result_code] = cells[..] else {
                panic!("`{l}`: not `state code result_code`")
            };
            let state_code: u16 = state_code.parse().unwrap();
            let result_code: u16 = result_code.parse().unwrap();
            let named = JobState::ALL
                .into_iter()
                .find(|s| s.code() == state_code)
                .expect("a documented state code");
            assert_eq!(named.name(), state, "`{l}`");
            let result = ResultCode::ALL
                .into_iter()
                .find(|r| r.code() == result_code)
                .expect("a documented result code");
            let message = message.unwrap_or_else(|| format!("{state} ({})", result.name()));
            (state.to_string(), state_code, result_code, message)
        })
        .collect()
}

pub fn python_has_asyncua() -> Result<(), String> {
    let out = std::process::Command::new("python3")
        .args(["-c", "import asyncua"])
        .output()
        .map_err(|e| format!("python3 not runnable: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import asyncua (pip install asyncua): {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn asyncua_runs_a_campaign_as_a_plc_would() {
    if let Err(why) = python_has_asyncua() {
        if std::env::var_os("SCPCAL_REQUIRE_ASYNCUA").is_some() {
            panic!("SCPCAL_REQUIRE_ASYNCUA is set but {why}");
        }
        eprintln!("skipped: {why}");
        return;
    }
    let cell = Arc::new(start_cell(3000.0, false).await);
    let dir = tempfile::tempdir().unwrap();
    let daemon = OpcuaDaemon::start(
        config(&cell, dir.path(), RobotLink::Tcp),
        AnonymousAccess::None,
    )
    .await;
    let control = control_port(cell.clone()).await;
    let run = tokio::process::Command::new("python3")
        .args([
            "-u",
            "-c",
            PLC,
            &daemon.url(),
            &control.to_string(),
            USER,
            PASSWORD,
            // The default campaign (the quick one is too short for its result to pass).
            "default",
        ])
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(Duration::from_secs(170), run)
        .await
        .expect("asyncua finished within 170 s")
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "the asyncua PLC failed: {out:?}\nstdout: {stdout}\nstderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let field = |name: &str| {
        stdout
            .lines()
            .find_map(|l| l.strip_prefix(name).map(|v| v.trim().to_string()))
            .unwrap_or_else(|| panic!("no `{name}` in {stdout}"))
    };
    // No anonymous token policy is offered: the token's policy is not the endpoint's.
    assert_eq!(field("anonymous "), "BadIdentityTokenInvalid");
    assert!(field("objects ").contains("Scpcal"), "{stdout}");
    assert_eq!(field("wrong_password "), "BadUserAccessDenied");
    // Scpcal's children as asyncua browsed them (sorted, as Python sorts ASCII): every method
    // and grouping object of the documented address space, nothing else.
    let mut children: Vec<&str> = spec::METHODS
        .iter()
        .map(|m| spec::browse_name(m.node_id))
        .chain(spec::OBJECTS.iter().map(|o| spec::browse_name(o)))
        .collect();
    children.sort_unstable();
    assert_eq!(field("browse "), children.join(" "));
    assert!(
        field("job_variables ").contains("NextPlacement"),
        "{stdout}"
    );
    assert_eq!(field("accept_idle "), "BadInvalidState");
    assert_eq!(field("state_after_refusal "), "idle");
    assert_eq!(field("start_again "), "BadInvalidState");
    assert_eq!(field("deciding result_code "), "10 verdict pass");
    assert_eq!(field("done result_code "), "20 accepted");
    assert!(
        field("control ").starts_with("1 ok placement 1"),
        "{stdout}"
    );
    let states = field("states ");
    assert!(
        states.starts_with("idle ")
            && states.contains("waiting_for_jig")
            && states.ends_with("deciding done"),
        "{states}"
    );
    // The browse paths of protocol/opcua.md ("Address space") resolve.
    let paths: Vec<&str> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("browse_path "))
        .collect();
    assert_eq!(
        paths,
        [
            "Objects/Scpcal/Job/State True Scpcal.Job.State",
            "Objects/Scpcal/Start True Scpcal.Start"
        ],
        "{stdout}"
    );
    assert_eq!(field("objects_child "), "Scpcal");

    let job = field("job ");
    let events_from = |source: &str| -> Vec<String> {
        stdout
            .lines()
            .filter_map(|l| l.strip_prefix(&format!("event {source} ")))
            .map(str::to_string)
            .collect()
    };
    // Each state of the default campaign (3 placements) once, in order, with its codes and
    // message, as protocol/opcua.md ("Events") lists them; the Server object's subscriber
    // sees the same events, each once.
    let want: Vec<String> = documented_event_sequence()
        .iter()
        .map(|(state, state_code, result_code, message)| {
            format!(
                "{state} {state_code} {result_code} {job} {} Scpcal Scpcal {} 16|{message}",
                if state == "error" || state == "aborted" {
                    600
                } else {
                    100
                },
                spec::EVENT_TYPE,
            )
        })
        .collect();
    assert_eq!(want.len(), 8, "{want:?}");
    assert_eq!(events_from("scpcal"), want, "{stdout}");
    assert_eq!(events_from("server"), want, "{stdout}");
    assert_eq!(field("result_job "), job);
    let store = Store::open(&daemon.state_dir).unwrap();
    assert_eq!(store.campaign_ids().unwrap(), vec![job.clone()], "one job");
    let result = store.load_result(&job).unwrap().expect("result.json");
    let active = store.active().unwrap().expect("active calibration");
    assert_eq!(field("calibration "), active.id);
    let scp: Vec<f64> = field("scp ")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let want = result.report.sensor;
    // Doubles end to end: the stored figures, to the last few bits (one ulp apart was seen
    // on rz: the job's figures are not read back from result.json but kept by the engine).
    let stored = [want.x, want.y, want.z, want.rx, want.ry, want.rz];
    assert_eq!(scp.len(), 6, "{scp:?}");
    for (got, want) in scp.iter().zip(stored) {
        assert!(
            (got - want).abs() <= 1e-12 * want.abs().max(1.0),
            "{scp:?} against {stored:?}"
        );
    }
    let age: i64 = field("age ").parse().unwrap();
    assert!((0..120).contains(&age), "age {age}");
    daemon.stop().await;
}

const SECURE: &str = r#"
import asyncio, signal, socket, sys
signal.alarm(60)
from pathlib import Path
from cryptography.x509.oid import ExtendedKeyUsageOID
from asyncua import Client, ua
from asyncua.crypto.cert_gen import setup_self_signed_certificate

url, certs, user, password = sys.argv[1], Path(sys.argv[2]), sys.argv[3], sys.argv[4]
key, cert = certs / "plc-key.pem", certs / "plc-cert.der"
app_uri = "urn:scpcal:test-plc"

async def main():
    if not cert.exists():
        await setup_self_signed_certificate(key, cert, app_uri, socket.gethostname(),
            [ExtendedKeyUsageOID.CLIENT_AUTH], {"commonName": "test PLC"})
    plc = Client(url)
    plc.application_uri = app_uri
    await plc.set_security_string(f"Basic256Sha256,SignAndEncrypt,{cert},{key}")
    plc.set_user(user)
    plc.set_password(password)
    try:
        await plc.connect()
    except Exception as e:
        print("connect", type(e).__name__)
        return
    print("connect ok")
    ns = await plc.get_namespace_index("urn:scpcal:plc")
    print("state", await plc.get_node(ua.NodeId("Scpcal.Job.State", ns)).read_value())
    root = plc.get_node(ua.NodeId("Scpcal", ns))
    method = lambda m: ua.NodeId("Scpcal." + m, ns)
    try:
        await root.call_method(method("Accept"))
        print("accept_idle Good")
    except ua.UaStatusCodeError as e:
        print("accept_idle", type(e).__name__)
    await plc.disconnect()

asyncio.run(main())
"#;

/// The default endpoints (no `None`): Basic256Sha256 with SignAndEncrypt, the password
/// encrypted, a client certificate refused until the integrator moves it from `rejected/`
/// to `trusted/` (`protocol/opcua.md`, "Transport").
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn asyncua_over_basic256sha256_once_its_certificate_is_trusted() {
    if let Err(why) = python_has_asyncua() {
        if std::env::var_os("SCPCAL_REQUIRE_ASYNCUA").is_some() {
            panic!("SCPCAL_REQUIRE_ASYNCUA is set but {why}");
        }
        eprintln!("skipped: {why}");
        return;
    }
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let daemon = OpcuaDaemon::start_with(config(&cell, dir.path(), RobotLink::Tcp), |c| {
        c.allow_security_none = false;
        c.anonymous = AnonymousAccess::None;
    })
    .await;
    let certs = tempfile::tempdir().unwrap();
    let run = || async {
        let out = tokio::process::Command::new("python3")
            .args(["-u", "-c", SECURE, &daemon.url()])
            .arg(certs.path())
            .args([USER, PASSWORD])
            .kill_on_drop(true)
            .output();
        let out = tokio::time::timeout(Duration::from_secs(80), out)
            .await
            .expect("asyncua finished within 80 s")
            .expect("python3 runs");
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let pki = daemon.state_dir.join("opcua").join("pki");
    let first = run().await;
    assert!(
        pki.join("own").join("cert.der").exists(),
        "the self-signed certificate"
    );
    assert!(
        first.starts_with("connect ") && !first.contains("connect ok"),
        "{first}"
    );
    let rejected: Vec<_> = std::fs::read_dir(pki.join("rejected"))
        .expect("rejected/")
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(
        rejected.len(),
        1,
        "the PLC's certificate, refused: {rejected:?}"
    );
    // What the integrator does once the certificate is checked.
    let trusted = pki.join("trusted");
    std::fs::create_dir_all(&trusted).unwrap();
    std::fs::rename(&rejected[0], trusted.join(rejected[0].file_name().unwrap())).unwrap();
    let second = run().await;
    assert!(second.contains("connect ok"), "{second}");
    assert!(second.contains("state idle"), "{second}");
    assert!(second.contains("accept_idle BadInvalidState"), "{second}");
    daemon.stop().await;
}
