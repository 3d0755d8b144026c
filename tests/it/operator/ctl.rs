//! `scpcal ctl` against the operator server and the test engine: output for people and JSON
//! for scripts, the token file, following and watching a campaign, a port that is not the
//! daemon's.

use crate::harness::fake_engine::*;
use scpcal::cli::ctl::{self, CtlArgs, CtlCommand, CtlError, Output};
use scpcal::daemon::api::{CampaignStatus, Event, Phase};
use scpcal::daemon::operator::protocol::Reply;
use std::net::SocketAddr;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, AsyncWriteExt, BufReader};
use tokio::net::TcpListener;
use tokio::time::timeout;

// ---------------------------------------------------------------------------------------------
// `scpcal ctl`.

fn ctl_args(addr: SocketAddr, command: CtlCommand) -> CtlArgs {
    CtlArgs {
        connect: addr.to_string(),
        token_file: None,
        json: false,
        command,
    }
}

async fn run_ctl(args: CtlArgs) -> (Result<(), CtlError>, String) {
    let mut out = Output::new(Vec::new(), false);
    let result = timeout(
        PATIENCE,
        ctl::run_with(args, &mut out, std::future::pending::<()>()),
    )
    .await
    .expect("ctl finishes");
    let text = String::from_utf8(out.into_inner()).expect("utf-8 output");
    (result, text)
}

#[tokio::test]
async fn ctl_prints_status_and_results_for_people_and_json_for_scripts() {
    let server = start_server(ANSWERS, |_| {}).await;
    let (result, text) = run_ctl(ctl_args(server.addr, CtlCommand::Status)).await;
    result.expect("status");
    assert!(text.contains("calibration  cal-0002"), "{text}");
    assert!(text.contains("campaign     none"), "{text}");

    let (result, text) =
        run_ctl(ctl_args(server.addr, CtlCommand::Result { campaign: None })).await;
    result.expect("result");
    assert!(
        text.lines()
            .any(|l| l.starts_with("sensor") && l.contains("150.0400")),
        "{text}"
    );
    assert!(text.contains("± std"), "{text}");

    let mut args = ctl_args(
        server.addr,
        CtlCommand::History {
            verifications: false,
            svg: None,
        },
    );
    args.json = true;
    let (result, text) = run_ctl(args).await;
    result.expect("history");
    let reply: Reply = serde_json::from_str(text.trim()).expect("one JSON reply");
    assert!(reply.ok);
    assert_eq!(
        reply.result.expect("result")["calibrations"][0]["id"],
        "cal-0002"
    );

    // A refusal: printed as JSON with --json, and exit code 1 either way.
    let mut args = ctl_args(server.addr, CtlCommand::Continue { follow: false });
    args.json = true;
    let (result, text) = run_ctl(args).await;
    let error = result.expect_err("wrong phase");
    assert_eq!(error.exit_code(), 1);
    assert!(error.to_string().contains("wrong_phase"), "{error}");
    let reply: Reply = serde_json::from_str(text.trim()).expect("one JSON reply");
    assert!(!reply.ok);

    // Nobody listening: exit code 3.
    let closed = {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        listener.local_addr().expect("addr")
    };
    let (result, _) = run_ctl(ctl_args(closed, CtlCommand::Status)).await;
    assert_eq!(result.expect_err("no daemon").exit_code(), 3);
}

#[tokio::test]
async fn ctl_sends_the_token_from_its_file() {
    let server = start_server(ANSWERS, with_token).await;
    let (result, _) = run_ctl(ctl_args(server.addr, CtlCommand::Verify)).await;
    let error = result.expect_err("no token");
    assert!(error.to_string().contains("unauthorized"), "{error}");

    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("operator.token");
    std::fs::write(&path, format!("{TOKEN}\n")).expect("write");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    }
    let mut args = ctl_args(server.addr, CtlCommand::Verify);
    args.token_file = Some(path.clone());
    let (result, text) = run_ctl(args).await;
    result.expect("verify with token");
    assert!(text.starts_with("verify       pass\n"), "{text}");

    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        let mut args = ctl_args(server.addr, CtlCommand::Verify);
        args.token_file = Some(path);
        let (result, _) = run_ctl(args).await;
        assert_eq!(result.expect_err("readable token file").exit_code(), 2);
    }
}

#[tokio::test]
async fn ctl_follows_a_campaign_until_it_needs_the_operator() {
    let server = start_server(RUNS_CAMPAIGNS, |_| {}).await;
    let args = ctl_args(
        server.addr,
        CtlCommand::Start {
            name: None,
            follow: true,
        },
    );
    let (result, text) = run_ctl(args).await;
    result.expect("start --follow");
    assert!(text.starts_with("start: ok"), "{text}");
    assert!(text.contains("samples 2/4"), "{text}");
    assert!(text.contains("move the jig"), "{text}");
    assert_eq!(
        server.engine.campaign().map(|c| c.phase),
        Some(Phase::WaitingForJig)
    );

    let args = ctl_args(server.addr, CtlCommand::Continue { follow: true });
    let (result, text) = run_ctl(args).await;
    result.expect("continue --follow");
    assert!(text.contains("samples 4/4"), "{text}");
    assert!(text.contains("result ready"), "{text}");
    let campaign = server.engine.campaign().expect("campaign");
    assert_eq!(campaign.phase, Phase::AwaitingDecision);
    assert_eq!(campaign.placement, 1);
}

#[tokio::test]
async fn ctl_watch_shows_progress_until_the_stream_ends() {
    let server = start_server(ANSWERS, |_| {}).await;
    let engine = server.engine.clone();
    let addr = server.addr;
    let emitter = tokio::spawn(async move {
        // Wait until the watcher is subscribed, show it something, then stop the server: the
        // server sends what was published before its `shutdown` line.
        while engine.events.receiver_count() == 0 {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        engine.status.send_modify(|s| {
            s.campaign = Some(CampaignStatus {
                id: "c-0007".into(),
                name: "default".into(),
                phase: Phase::Measuring,
                placement: 0,
                placement_name: "P1".into(),
                placements: 3,
                samples: 5,
                planned: 21,
                reason: None,
                prediction: None,
            })
        });
        engine.emit(Event::Skipped {
            campaign: "c-0007".into(),
            pose: "P1-6".into(),
            reason: "string C outside the field of view".into(),
        });
        server.shutdown().await
    });
    let mut out = Output::new(Vec::new(), false);
    let watched = timeout(
        PATIENCE,
        ctl::run_with(
            ctl_args(addr, CtlCommand::Watch),
            &mut out,
            std::future::pending::<()>(),
        ),
    )
    .await
    .expect("watch ends with the stream");
    assert!(matches!(watched, Err(CtlError::StreamEnded)), "{watched:?}");
    emitter.await.expect("emitter").expect("clean shutdown");
    let text = String::from_utf8(out.into_inner()).expect("utf-8");
    assert!(
        text.lines()
            .next()
            .is_some_and(|l| l.starts_with("no campaign")),
        "{text}"
    );
    assert!(
        text.contains("default c-0007 | measuring | placement 1/3 P1 | samples 5/21"),
        "{text}"
    );
    assert!(text.contains("skipped pose P1-6"), "{text}");
    assert!(text.contains("the daemon is shutting down"), "{text}");
}

/// `ctl --connect` to something that is not the daemon: a listener that accepts and says
/// nothing, one that answers garbage, one that hangs up. Each fails with a message naming the
/// address as not the daemon's operator port, well within the bound (the handshake waits 5 s;
/// a command's own reply timeout is 45 s).
#[tokio::test]
async fn ctl_to_something_that_is_not_the_daemon_says_so() {
    async fn impostor(answer: Option<&'static [u8]>) -> SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let addr = listener.local_addr().expect("addr");
        tokio::spawn(async move {
            let mut held = Vec::new();
            while let Ok((mut stream, _)) = listener.accept().await {
                match answer {
                    Some(bytes) => {
                        let mut line = Vec::new();
                        let mut reader = BufReader::new(&mut stream);
                        let _ = reader.read_until(b'\n', &mut line).await;
                        let _ = stream.write_all(bytes).await;
                        held.push(stream);
                    }
                    // Accept and say nothing, keeping the connection open.
                    None => held.push(stream),
                }
            }
        });
        addr
    }
    let silent = impostor(None).await;
    let garbage = impostor(Some(b"SSH-2.0-OpenSSH_9.2\r\n")).await;
    let json_but_not_ours = impostor(Some(b"{\"hello\": \"world\"}\n")).await;
    for (what, addr) in [
        ("silent", silent),
        ("garbage", garbage),
        ("other JSON", json_but_not_ours),
    ] {
        let started = std::time::Instant::now();
        let (result, _) = run_ctl(ctl_args(addr, CtlCommand::Status)).await;
        let error = result.expect_err(what);
        let message = error.to_string();
        assert!(
            message.contains(&addr.to_string())
                && message.contains("is not the scpcal daemon's operator port"),
            "{what}: {message}"
        );
        assert_eq!(error.exit_code(), 3, "{what}");
        // A bound, not a timing figure: far below the 45 s reply timeout of a command.
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "{what}: took {:?}",
            started.elapsed()
        );
    }
}
