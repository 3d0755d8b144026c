//! The README's "Try the daemon by hand" walkthrough, run line by line as child processes:
//! the two servers (`&` lines) in the background, every other line to completion with its
//! exit status checked. The only changes to the lines: `scpcal` is this build's binary, the
//! fixed ports become free ones (so the test cannot collide with anything on the machine),
//! the operator address `mock-cell` writes into `cell.toml` is moved to a free port too, and
//! each `scpcal ctl` line gets `--connect` to it.

use std::io::{BufRead, BufReader, Read};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The commands of the walkthrough's ```sh block.
fn walkthrough() -> Vec<String> {
    let readme = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md"));
    let start = readme
        .find("## Try the daemon by hand")
        .expect("the README has the walkthrough");
    let section = &readme[start..];
    let open = section.find("```sh\n").expect("its sh block") + "```sh\n".len();
    let close = open + section[open..].find("```").expect("block end");
    section[open..close]
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(str::to_owned)
        .collect()
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Background servers, killed (by their own id) when the test ends, whatever happened.
struct Servers(Vec<Child>);

impl Drop for Servers {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Waits (bounded) until `addr` accepts a connection.
fn wait_for_port(addr: &str, what: &str) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while TcpStream::connect(addr).is_err() {
        assert!(Instant::now() < deadline, "{what} never listened on {addr}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Reads a pipe to its end on a thread of its own.
fn drain(mut pipe: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = pipe.read_to_end(&mut bytes);
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

/// Runs one foreground line with a generous bound; returns its stdout.
fn run_line(dir: &Path, program: &str, args: &[String], line: &str) -> String {
    let mut child = Command::new(program)
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{line}: {e}"));
    // Read both pipes while the child runs: a child whose output outgrows the pipe buffer
    // would otherwise block, and the line look like a hang.
    let stdout = drain(child.stdout.take().unwrap());
    let stderr = drain(child.stderr.take().unwrap());
    let deadline = Instant::now() + Duration::from_secs(240);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{line}: still running after 240 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let stdout = stdout.join().expect("stdout reader");
    let stderr = stderr.join().expect("stderr reader");
    assert!(
        status.success(),
        "{line}: {status}\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    stdout
}

#[test]
fn the_readme_walkthrough_runs() {
    let lines = walkthrough();
    assert!(lines.len() >= 10, "{lines:?}");
    let dir = tempfile::tempdir().unwrap();
    let ports: Vec<(String, String)> = ["7400", "7500", "7600"]
        .into_iter()
        .map(|p| (p.to_owned(), free_port().to_string()))
        .collect();
    let operator = format!("127.0.0.1:{}", free_port());
    let exe = env!("CARGO_BIN_EXE_scpcal");
    let mut servers = Servers(Vec::new());
    let mut outputs: Vec<(String, String)> = Vec::new();
    for line in &lines {
        let mut text = line.clone();
        for (from, to) in &ports {
            text = text.replace(from.as_str(), to.as_str());
        }
        let background = text.trim_end().ends_with('&');
        let text = text.trim_end().trim_end_matches('&').trim().to_owned();
        let (program, mut args): (String, Vec<String>) =
            if let Some(rest) = text.strip_prefix("scpcal ") {
                (
                    exe.to_owned(),
                    rest.split_whitespace().map(str::to_owned).collect(),
                )
            } else {
                (
                    "bash".to_owned(),
                    vec![
                        "-c".to_owned(),
                        text.strip_prefix("bash -c ")
                            .map_or(text.clone(), |q| q.trim_matches('\'').to_owned()),
                    ],
                )
            };
        if args.first().map(String::as_str) == Some("ctl") {
            args.extend(["--connect".to_owned(), operator.clone()]);
        }
        if !background {
            let out = run_line(dir.path(), &program, &args, line);
            outputs.push((line.clone(), out));
            continue;
        }
        let mut child = Command::new(&program)
            .args(&args)
            .current_dir(dir.path())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("{line}: {e}"));
        match args.first().map(String::as_str) {
            Some("mock-cell") => {
                // Its one JSON line comes once cell.toml is written.
                let mut first = String::new();
                let mut stdout = BufReader::new(child.stdout.take().unwrap());
                stdout.read_line(&mut first).unwrap();
                // Keep both pipes drained for as long as it runs (a full pipe blocks it).
                drain(stdout);
                drain(child.stderr.take().unwrap());
                let endpoints: serde_json::Value = serde_json::from_str(&first)
                    .unwrap_or_else(|e| panic!("{line}: {e}: {first:?}"));
                assert!(endpoints["config"].is_string(), "{first}");
                let config = dir.path().join("cell.toml");
                let written = std::fs::read_to_string(&config).unwrap();
                assert!(written.contains("\"127.0.0.1:7411\""), "{written}");
                std::fs::write(
                    &config,
                    written.replace("\"127.0.0.1:7411\"", &format!("{operator:?}")),
                )
                .unwrap();
            }
            Some("serve") => {
                wait_for_port(&operator, "serve");
                // The start line on stderr (read in the background; checked at the end).
                let stderr = child.stderr.take().unwrap();
                let (tx, rx) = std::sync::mpsc::channel();
                drain(child.stdout.take().unwrap());
                std::thread::spawn(move || {
                    let mut first = String::new();
                    let mut stderr = BufReader::new(stderr);
                    let _ = stderr.read_line(&mut first);
                    let _ = tx.send(first);
                    // Then the rest of its log, so that a full pipe never blocks it.
                    let _ = std::io::copy(&mut stderr, &mut std::io::sink());
                });
                servers.0.push(child);
                let first = rx
                    .recv_timeout(Duration::from_secs(30))
                    .expect("serve logs a line at start");
                for needle in [
                    "starting: config cell.toml",
                    &operator,
                    "cell-state",
                    "robot ",
                    "sensor tcp 127.0.0.1:",
                ] {
                    assert!(first.contains(needle), "{needle} not in {first}");
                }
                continue;
            }
            _ => {}
        }
        servers.0.push(child);
    }
    let output = |prefix: &str| -> &str {
        outputs
            .iter()
            .rev()
            .find(|(l, _)| l.starts_with(prefix))
            .map(|(_, o)| o.as_str())
            .unwrap_or_else(|| panic!("no line {prefix}"))
    };
    assert!(
        output("scpcal ctl check").contains("check: ok"),
        "{}",
        output("scpcal ctl check")
    );
    assert!(
        output("bash").contains("ok placement 2 C"),
        "{}",
        output("bash")
    );
    let result = output("scpcal ctl result");
    assert!(result.contains("verdict: pass"), "{result}");
    assert!(output("scpcal ctl accept").contains("accept: ok"));
    let history = output("scpcal ctl history");
    assert!(
        history.lines().nth(1).is_some_and(|l| l.starts_with('*')),
        "{history}"
    );
    assert!(
        output("scpcal export").contains("set_tcp(p["),
        "{}",
        output("scpcal export")
    );
}
