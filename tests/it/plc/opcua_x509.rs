//! X.509 user tokens (`protocol/opcua.md`, "Security"): a certificate listed in
//! `[opcua] user_certificates` is a user who may call the methods; an unlisted one is refused
//! at `ActivateSession` with `BadUserAccessDenied`, and nothing changes. The client is
//! Python's `asyncua` over `Basic256Sha256`/`SignAndEncrypt` (an X.509 token's signature
//! needs the server's certificate, so never on `None`), its application certificate trusted
//! as the integrator does it (moved from `rejected/` to `trusted/`).
//!
//! Skipped, with the reason printed, when the module is absent, unless
//! `SCPCAL_REQUIRE_ASYNCUA` is set (`.ci/run` installs it and sets that).

use crate::harness::{config, start_cell, RobotLink};
use crate::plc::opcua::OpcuaDaemon;
use scpcal::daemon::plc::opcua::settings::AnonymousAccess;
use scpcal::daemon::store::Store;
use std::path::Path;
use std::time::Duration;

/// Creates the PLC's application certificate and two user certificates, `line-cell`
/// (to be listed) and `intruder` (not), each a self-signed DER certificate with a PEM key.
const CERTIFICATES: &str = r#"
import asyncio, socket, sys
from pathlib import Path
from cryptography.x509.oid import ExtendedKeyUsageOID
from asyncua.crypto.cert_gen import setup_self_signed_certificate

certs = Path(sys.argv[1])

async def main():
    for name, uri in (("plc-app", "urn:scpcal:test-plc"), ("line-cell", "urn:scpcal:line-cell"),
                      ("intruder", "urn:scpcal:intruder")):
        await setup_self_signed_certificate(certs / f"{name}-key.pem", certs / f"{name}.der", uri,
            socket.gethostname(), [ExtendedKeyUsageOID.CLIENT_AUTH], {"commonName": name})

asyncio.run(main())
"#;

/// One session with the user certificate `argv[3]`: what `ActivateSession` answered and, once
/// connected, a method refused by the state (so it passed the user gate) and one carried out.
const SESSION: &str = r##"
import asyncio, signal, sys
signal.alarm(60)
from pathlib import Path
from asyncua import Client, ua

url, certs, user = sys.argv[1], Path(sys.argv[2]), sys.argv[3]

async def main():
    if user == "endpoints":
        for e in sorted((e.SecurityPolicyUri.split("#")[1], e.SecurityMode.name, sorted(t.TokenType.name for t in e.UserIdentityTokens))
                        for e in await Client(url).connect_and_get_server_endpoints()):
            print("endpoint", e[0], e[1], " ".join(e[2]))
        return
    plc = Client(url)
    plc.application_uri = "urn:scpcal:test-plc"
    await plc.set_security_string(
        f"Basic256Sha256,SignAndEncrypt,{certs / 'plc-app.der'},{certs / 'plc-app-key.pem'}")
    await plc.load_client_certificate(str(certs / f"{user}.der"))
    await plc.load_private_key(certs / f"{user}-key.pem")
    try:
        await plc.connect()
    except Exception as e:
        print("connect", type(e).__name__)
        return
    print("connect ok")
    ns = await plc.get_namespace_index("urn:scpcal:plc")
    root = plc.get_node(ua.NodeId("Scpcal", ns))
    for m, args in (("Accept", []), ("Start", [ua.Variant(5, ua.VariantType.Int32)]), ("Stop", [])):
        try:
            await root.call_method(ua.NodeId("Scpcal." + m, ns), *args)
            print(m, "Good")
        except ua.UaStatusCodeError as e:
            print(m, type(e).__name__)
    await plc.disconnect()

asyncio.run(main())
"##;

async fn python(script: &str, args: &[&str]) -> String {
    let out = tokio::process::Command::new("python3")
        .args(["-u", "-c", script])
        .args(args)
        .kill_on_drop(true)
        .output();
    let out = tokio::time::timeout(Duration::from_secs(80), out)
        .await
        .expect("asyncua finished within 80 s")
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{out:?}\nstderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

fn rejected(pki: &Path) -> Vec<std::path::PathBuf> {
    std::fs::read_dir(pki.join("rejected"))
        .map(|d| d.map(|e| e.unwrap().path()).collect())
        .unwrap_or_default()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_listed_user_certificate_may_call_methods_and_an_unlisted_one_is_refused() {
    if let Err(why) = crate::plc::opcua_python::python_has_asyncua() {
        if std::env::var_os("SCPCAL_REQUIRE_ASYNCUA").is_some() {
            panic!("SCPCAL_REQUIRE_ASYNCUA is set but {why}");
        }
        eprintln!("skipped: {why}");
        return;
    }
    let certs = tempfile::tempdir().unwrap();
    let certs_dir = certs.path().to_str().unwrap().to_string();
    python(CERTIFICATES, &[&certs_dir]).await;
    let cell = start_cell(3000.0, false).await;
    let dir = tempfile::tempdir().unwrap();
    let listed = certs.path().join("line-cell.der");
    let daemon = OpcuaDaemon::start_with(config(&cell, dir.path(), RobotLink::Tcp), |c| {
        c.allow_security_none = false;
        c.anonymous = AnonymousAccess::None;
        c.user_certificates = vec![listed.clone()];
    })
    .await;
    let url = daemon.url();
    let pki = daemon.state_dir.join("opcua").join("pki");
    let session = |user: &'static str| {
        let (url, certs_dir) = (url.clone(), certs_dir.clone());
        async move { python(SESSION, &[&url, &certs_dir, user]).await }
    };

    // The documented endpoints (`protocol/opcua.md`, "Transport": no `None` unless allowed),
    // each offering the user name and the X.509 token (anonymous is `"none"` here).
    let endpoints = session("endpoints").await;
    let mut want = Vec::new();
    for policy in [
        "Aes128_Sha256_RsaOaep",
        "Aes256_Sha256_RsaPss",
        "Basic256Sha256",
    ] {
        for mode in ["Sign", "SignAndEncrypt"] {
            want.push(format!("endpoint {policy} {mode} Certificate UserName"));
        }
    }
    assert_eq!(endpoints.lines().collect::<Vec<_>>(), want, "{endpoints}");

    // The PLC's application certificate is not trusted yet: refused, kept in rejected/.
    let first = session("line-cell").await;
    assert!(
        first.starts_with("connect ") && !first.contains("connect ok"),
        "{first}"
    );
    let refused = rejected(&pki);
    assert_eq!(refused.len(), 1, "the PLC's certificate: {refused:?}");
    let trusted = pki.join("trusted");
    std::fs::create_dir_all(&trusted).unwrap();
    std::fs::rename(&refused[0], trusted.join(refused[0].file_name().unwrap())).unwrap();

    // The listed certificate: a user; the methods pass the user gate (an anonymous session
    // gets BadUserAccessDenied there): Accept is refused by the state, Start with a number for
    // `Campaign` by its type, Stop is carried out.
    let stops_before = cell.robot.counters().stops;
    let listed_session = session("line-cell").await;
    assert_eq!(
        listed_session.lines().collect::<Vec<_>>(),
        [
            "connect ok",
            "Accept BadInvalidState",
            "Start BadTypeMismatch",
            "Stop Good"
        ],
        "{listed_session}"
    );
    assert!(cell.robot.counters().stops > stops_before, "the STOP sent");

    // An unlisted certificate: refused at ActivateSession, with the code the document
    // gives; nothing started, nothing moved, no certificate added to rejected/.
    let moves_before = cell.robot.counters().moves_received;
    let unlisted = session("intruder").await;
    assert_eq!(unlisted, "connect BadUserAccessDenied");
    assert!(daemon.status().await.campaign.is_none(), "nothing started");
    assert_eq!(cell.robot.counters().moves_received, moves_before);
    assert!(Store::open(&daemon.state_dir)
        .unwrap()
        .campaign_ids()
        .unwrap()
        .is_empty());
    assert!(rejected(&pki).is_empty(), "{:?}", rejected(&pki));
    daemon.stop().await;
}
