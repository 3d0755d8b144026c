//! Load bench: the daemon under 200 progress subscribers, and the time it adds per pose.
//!
//! ```sh
//! cargo bench --bench load                      # 5 runs of each scenario
//! SCPCAL_LOAD_RUNS=3 SCPCAL_LOAD_CLIENTS=100 cargo bench --bench load
//! SCPCAL_LOAD_SCENARIOS=sizes SCPCAL_LOAD_POSES=21,90,1000 cargo bench --bench load
//! ```
//!
//! Everything runs in this process, as `scpcal demo` does: a mock cell with zero motion time
//! (very high joint speed, settling error inside the tolerance, one settle poll, 1 ms poll
//! interval) on a thread and runtime of its own, as the devices it stands for are; the real
//! daemon (`service::run_on`, whose engine has its own thread) against it over real sockets;
//! the subscribers on a runtime of their own, as operator stations on other machines would
//! be (all of it sharing the machine's cores); and the operator running the default campaign
//! (3 placements x 7 poses) through the operator port. Scenarios:
//!
//! - **0 / 200 clients**: the campaign with no subscriber and with 200 raw subscribers that
//!   read every progress line (they count lines and do not parse them, so the figure is the
//!   daemon's cost, not the clients'). Wall time: `start` to `awaiting_decision`.
//! - **direct**: the same poses with the same device clients and no daemon: per pose STATE,
//!   move-and-settle, JOINTS, trigger, exactly the device calls the engine makes. The daemon's
//!   overhead per pose is (daemon time on the poses - direct time) / poses: extraction, the
//!   quality gate, writing the dataset durably, events and status.
//! - **persist**: what writing the dataset durably costs alone (serialise + `write_atomic`
//!   with its two fsyncs), at the size of the last sample.
//! - **campaign sizes** (`SCPCAL_LOAD_POSES`, default 21, 90 and 1,000 poses; the default
//!   campaign's poses repeated in turn, `live_daemon::Options::poses`): zero motion, state on
//!   disk, no subscriber, `SCPCAL_LOAD_SIZE_RUNS` runs (default 3). The overhead per pose as
//!   above, and what saving the last sample costs alone at that size: rewriting the whole
//!   dataset (what the daemon did before the journal) and appending one journal line (what it
//!   does now).
//!   `SCPCAL_LOAD_SCENARIOS=sizes` runs only these, `=clients` only the table above.
//!
//! Peak memory is the process's VmHWM (`/proc/self/status`), reset before each scenario via
//! `/proc/self/clear_refs`; it includes the mock cell and the clients, so it bounds the
//! daemon's. A bench, not a test: it reports, it asserts only that every run completed.

#[allow(dead_code)]
#[path = "../tests/it/harness/live.rs"]
mod live_daemon;

use live_daemon::{raw_config, run_campaign, start_cell, LiveDaemon, Options, Outcome};
use scpcal::daemon::api::Phase;
use scpcal::daemon::atomic::write_atomic;
use scpcal::daemon::config::{PoseSource, Settings};
use scpcal::devices::robot::{MotionLimits, MoveTarget, RobotClient, RobotController};
use scpcal::devices::sensor::{LineSensor, TcpLineSensor};
use scpcal::format::dataset::Dataset;
use std::net::SocketAddr;
use std::sync::atomic::AtomicUsize;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::runtime::Handle;
use tokio::sync::mpsc;

fn zero_motion() -> Options {
    let mut options = Options {
        seed: 2,
        joint_speed_deg_s: 1.0e9,
        // The default 0.002 deg stays inside the settle tolerance (no extra poll), and with
        // it every view of this cell passes the quality gate.
        consecutive_reads: 1,
        poll_interval_ms: 1,
        ..Options::default()
    };
    // Room for the subscribers plus the operator's own connections.
    options.operator.max_connections = 512;
    options
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

// ---------------------------------------------------------------------------------------------
// Memory.

/// VmHWM and VmRSS of this process, kB.
fn memory_kb() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// Resets VmHWM to the current RSS (Linux: `5` to `clear_refs`); false where unsupported.
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

// ---------------------------------------------------------------------------------------------
// Subscribers.

/// A subscriber that reads every line the daemon streams until the campaign awaits its
/// decision; returns the number of `sample` lines it saw. Says `ready` once subscribed.
async fn subscriber(addr: SocketAddr, ready: mpsc::Sender<()>) -> usize {
    let Ok(mut stream) = tokio::net::TcpStream::connect(addr).await else {
        return 0;
    };
    if stream
        .write_all(b"{\"cmd\":\"subscribe\"}\n")
        .await
        .is_err()
    {
        return 0;
    }
    let mut ready = Some(ready);
    let mut pending: Vec<u8> = Vec::new();
    let mut chunk = vec![0u8; 16 * 1024];
    let mut samples = 0;
    loop {
        let n = match stream.read(&mut chunk).await {
            Ok(0) | Err(_) => return samples,
            Ok(n) => n,
        };
        pending.extend_from_slice(&chunk[..n]);
        while let Some(end) = pending.iter().position(|&b| b == b'\n') {
            let line: Vec<u8> = pending.drain(..=end).collect();
            let has = |needle: &[u8]| line.windows(needle.len()).any(|w| w == needle);
            if let Some(ready) = ready.take() {
                // The first line is the acknowledgement: subscribed from here on.
                assert!(
                    has(b"\"subscribed\":true"),
                    "not subscribed: {}",
                    String::from_utf8_lossy(&line)
                );
                let _ = ready.send(()).await;
            } else if has(b"\"event\":\"sample\"") {
                samples += 1;
            } else if has(b"\"event\":\"phase\"") && has(b"\"awaiting_decision\"") {
                return samples;
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Scenarios.

struct CampaignRun {
    outcome: Outcome,
    /// Requests the mock controller received (settle polls included).
    robot_requests: u64,
    /// The dataset file the campaign wrote.
    dataset_text: String,
    /// Fewest sample lines any subscriber saw.
    least_seen: Option<usize>,
    peak_kb: u64,
}

async fn campaign(options: &Options, clients: usize, client_runtime: &Handle) -> CampaignRun {
    reset_peak();
    let daemon = LiveDaemon::start(options).await;
    let mut subscribers = Vec::new();
    let (ready_tx, mut ready) = mpsc::channel(clients.max(1));
    for _ in 0..clients {
        subscribers.push(client_runtime.spawn(subscriber(daemon.addr, ready_tx.clone())));
    }
    drop(ready_tx);
    // Every subscriber acknowledged before the campaign starts.
    for _ in 0..clients {
        ready
            .recv()
            .await
            .expect("a subscriber failed to subscribe");
    }
    let progress = AtomicUsize::new(0);
    let outcome = run_campaign(&daemon, &progress).await;
    let mut least_seen = None;
    for s in subscribers {
        let seen = tokio::time::timeout(Duration::from_secs(30), s)
            .await
            .ok()
            .and_then(Result::ok)
            .unwrap_or(0);
        least_seen = Some(least_seen.map_or(seen, |l: usize| l.min(seen)));
    }
    let (peak_kb, _) = memory_kb();
    let robot_requests = daemon.cell.robot.counters().requests;
    let dataset_text = outcome
        .result
        .as_ref()
        .and_then(|r| r["result"]["report"]["dataset"].as_str())
        .and_then(|path| std::fs::read_to_string(path).ok())
        .unwrap_or_default();
    daemon.stop().await;
    CampaignRun {
        outcome,
        robot_requests,
        dataset_text,
        least_seen,
        peak_kb,
    }
}

/// The poses of the default campaign with the engine's device calls and no daemon; returns
/// the time spent on the poses of each placement, and the requests the controller received.
async fn direct(options: &Options) -> (Vec<Duration>, u64) {
    let cell = start_cell(options).await;
    let dir = tempfile::tempdir().expect("tempdir");
    let raw = raw_config(&cell, options, dir.path());
    let settings = Settings::from_raw(raw).unwrap_or_else(|(p, m)| panic!("{p}: {m}"));
    let limits = MotionLimits {
        joint_min_deg: settings.limits.joint_min_deg.clone(),
        joint_max_deg: settings.limits.joint_max_deg.clone(),
        max_speed_pct: settings.limits.max_speed_pct,
    };
    let mut robot = RobotClient::from_config(&settings.links.robot, limits).expect("robot link");
    let mut sensor = TcpLineSensor::new(settings.links.sensor.clone()).expect("sensor link");
    robot.identify().await.expect("identify");
    robot.state().await.expect("state");
    sensor.ping().await.expect("ping");
    let mut per_placement = Vec::new();
    for (p, placement) in settings.campaigns["default"].iter().enumerate() {
        let PoseSource::Explicit(poses) = &placement.poses else {
            panic!("the default campaign lists its poses");
        };
        if p > 0 {
            cell.next_placement().expect("next placement");
        }
        let started = Instant::now();
        for q in poses {
            let target = MoveTarget {
                joints_deg: q.clone(),
                speed_pct: settings.speed_percent,
            };
            robot.state().await.expect("state");
            robot.move_and_settle(&target).await.expect("move");
            robot.read_joints().await.expect("joints");
            sensor.trigger().await.expect("trigger");
        }
        per_placement.push(started.elapsed());
    }
    (per_placement, cell.robot.counters().requests)
}

/// Appending a sample of `dataset_text` to a campaign journal in `parent` (encode one line,
/// append, `fdatasync`), per sample, after `n` samples are already in the journal: what the
/// daemon now pays per sample, whatever the campaign's size.
fn persist_journal(dataset_text: &str, n: usize, parent: &std::path::Path) -> Duration {
    use scpcal::format::dataset::DatasetFile;
    let dataset = Dataset::from_json_str(dataset_text).expect("the daemon's dataset");
    let samples = DatasetFile::from_dataset(&dataset).samples;
    let dir = tempfile::tempdir_in(parent).expect("tempdir");
    let store = scpcal::daemon::store::Store::open(dir.path()).expect("store");
    let id = store
        .create_campaign("bench", "", Vec::new())
        .expect("campaign")
        .id;
    let lines: Vec<String> = samples
        .iter()
        .map(|s| scpcal::format::journal::encode_sample(s).expect("encode"))
        .collect();
    for line in lines.iter().cycle().take(n) {
        store.append_sample(&id, line).expect("append");
    }
    let started = Instant::now();
    let timed = 50;
    for s in samples.iter().cycle().take(timed) {
        let line = scpcal::format::journal::encode_sample(s).expect("encode");
        store.append_sample(&id, &line).expect("append");
    }
    started.elapsed() / timed as u32
}

/// Serialising and durably writing a dataset like `dataset_text` in `parent`, per write.
fn persist(dataset_text: &str, n: usize, parent: &std::path::Path) -> Duration {
    let dataset = Dataset::from_json_str(dataset_text).expect("the daemon's dataset");
    let dir = tempfile::tempdir_in(parent).expect("tempdir");
    let path = dir.path().join("dataset.json");
    let started = Instant::now();
    for _ in 0..n {
        let text = dataset.to_json_string().expect("serialise");
        write_atomic(&path, text.as_bytes()).expect("write");
    }
    started.elapsed() / n as u32
}

// ---------------------------------------------------------------------------------------------
// Reporting.

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    // `cargo bench` passes `--bench`; run as a test (`cargo test --benches`) it is a smoke
    // run: one small round, to show the bench still works.
    let benching = std::env::args().any(|a| a == "--bench");
    let runs = env_usize("SCPCAL_LOAD_RUNS", if benching { 5 } else { 1 }).max(1);
    let clients = env_usize("SCPCAL_LOAD_CLIENTS", if benching { 200 } else { 10 });
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .expect("runtime");
    // The subscribers stand for operator stations on other machines: a runtime (and thread)
    // of their own, sharing the cores with the daemon but not its task queues.
    let clients_runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("client runtime");
    let client_handle = clients_runtime.handle().clone();
    let (stop_clients, clients_stopped) = tokio::sync::oneshot::channel::<()>();
    let client_thread = std::thread::spawn(move || {
        clients_runtime.block_on(async {
            let _ = clients_stopped.await;
        })
    });
    // On a worker thread like every task of the daemon: the thread that calls `block_on` is
    // woken differently, which would make the direct loop slower than the daemon.
    let scenarios = std::env::var("SCPCAL_LOAD_SCENARIOS").unwrap_or_default();
    let sizes: Vec<usize> = std::env::var("SCPCAL_LOAD_POSES")
        .unwrap_or_else(|_| if benching { "21,90,1000" } else { "21" }.into())
        .split(',')
        .filter_map(|n| n.trim().parse().ok())
        .collect();
    let size_runs = env_usize("SCPCAL_LOAD_SIZE_RUNS", if benching { 3 } else { 1 }).max(1);
    runtime
        .block_on(async {
            tokio::spawn(async move {
                if scenarios != "sizes" {
                    bench(runs, clients, client_handle.clone()).await;
                }
                if scenarios != "clients" {
                    bench_sizes(&sizes, size_runs, client_handle).await;
                }
            })
            .await
        })
        .expect("the bench panicked");
    let _ = stop_clients.send(());
    let _ = client_thread.join();
}

/// A cell and state directory, run with no client and with the subscribers.
struct Pair {
    name: &'static str,
    options: Options,
    alone: Vec<CampaignRun>,
    loaded: Vec<CampaignRun>,
    /// Time on the poses of the direct device loop with the same cell, ms.
    direct_ms: Vec<f64>,
    direct_requests: u64,
}

fn wall_ms(runs: &[CampaignRun]) -> Vec<f64> {
    runs.iter().map(|r| ms(r.outcome.total)).collect()
}

/// Time on the poses alone (placement by placement, no operator in the loop).
fn poses_ms(runs: &[CampaignRun]) -> Vec<f64> {
    runs.iter()
        .map(|r| r.outcome.placement_measuring.iter().copied().map(ms).sum())
        .collect()
}

fn identify_ms(runs: &[CampaignRun]) -> Vec<f64> {
    runs.iter().map(|r| ms(r.outcome.identifying)).collect()
}

fn peak_mib(runs: &[CampaignRun]) -> f64 {
    runs.iter().map(|r| r.peak_kb).max().unwrap_or(0) as f64 / 1024.0
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

async fn bench(runs: usize, clients: usize, client_runtime: Handle) {
    let tmpfs = std::path::Path::new("/dev/shm");
    let mut pairs = vec![
        Pair {
            name: "zero motion, state on disk",
            options: zero_motion(),
            alone: Vec::new(),
            loaded: Vec::new(),
            direct_ms: Vec::new(),
            direct_requests: 0,
        },
        Pair {
            name: "zero motion, state on tmpfs",
            options: Options {
                state_parent: Some(tmpfs.into()),
                ..zero_motion()
            },
            alone: Vec::new(),
            loaded: Vec::new(),
            direct_ms: Vec::new(),
            direct_requests: 0,
        },
        Pair {
            name: "demo motion (3000 deg/s), disk",
            options: Options {
                seed: 2,
                joint_speed_deg_s: 3000.0,
                ..zero_motion()
            },
            alone: Vec::new(),
            loaded: Vec::new(),
            direct_ms: Vec::new(),
            direct_requests: 0,
        },
    ];
    if !tmpfs.is_dir() {
        pairs.remove(1);
    }
    let (_, rss_start) = memory_kb();
    println!(
        "load bench: {runs} runs per scenario, {clients} subscribers, {} cores",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    // One unmeasured campaign: page cache, allocator and sockets warm.
    let warm = campaign(&pairs[0].options, 0, &client_runtime).await;
    assert_eq!(warm.outcome.phase, Phase::AwaitingDecision);
    for _ in 0..runs {
        // Interleaved, so that drift in the machine's load hits every scenario alike.
        for pair in pairs.iter_mut() {
            pair.alone
                .push(campaign(&pair.options, 0, &client_runtime).await);
            pair.loaded
                .push(campaign(&pair.options, clients, &client_runtime).await);
            let (times, requests) = direct(&pair.options).await;
            pair.direct_ms.push(times.iter().copied().map(ms).sum());
            pair.direct_requests = requests;
        }
    }
    for r in pairs.iter().flat_map(|p| p.alone.iter().chain(&p.loaded)) {
        let o = &r.outcome;
        assert_eq!(
            o.phase,
            Phase::AwaitingDecision,
            "a campaign did not finish"
        );
        assert_eq!(
            o.samples, o.planned,
            "a campaign skipped poses: {:?}",
            o.skipped
        );
    }
    let first = &pairs[0].alone[0];
    let poses = first.outcome.planned as f64;

    println!();
    println!(
        "| scenario | clients | wall time, median (min) | on the poses | overhead per pose \
         | identification | peak RSS |"
    );
    println!("|---|---|---|---|---|---|---|");
    for pair in &pairs {
        let direct = median(pair.direct_ms.clone());
        for (n, runs) in [(0, &pair.alone), (clients, &pair.loaded)] {
            let wall = wall_ms(runs);
            let on_poses = median(poses_ms(runs));
            println!(
                "| {} | {n} | {:.1} ms ({:.1}) | {:.1} ms | {:.2} ms | {:.1} ms | {:.1} MiB |",
                pair.name,
                median(wall.clone()),
                min(&wall),
                on_poses,
                (on_poses - direct) / poses,
                median(identify_ms(runs)),
                peak_mib(runs)
            );
        }
        println!(
            "| {} | direct device loop, no daemon | | {direct:.1} ms | | | |",
            pair.name
        );
    }
    println!(
        "(medians of {runs} runs; overhead per pose = (on the poses - direct loop) / {poses})"
    );
    println!();
    for pair in &pairs {
        let (alone, loaded) = (wall_ms(&pair.alone), wall_ms(&pair.loaded));
        println!(
            "{}: wall time with {clients} subscribers / without: x{:.3} median, x{:.3} best \
             (target <= x1.05); on the poses x{:.3}",
            pair.name,
            median(loaded.clone()) / median(alone.clone()),
            min(&loaded) / min(&alone),
            median(poses_ms(&pair.loaded)) / median(poses_ms(&pair.alone)),
        );
    }
    println!(
        "device calls per pose (direct loop, zero motion): {:.2} ms; robot requests per pose: \
         daemon {:.1}, direct {:.1} (settle polls included)",
        median(pairs[0].direct_ms.clone()) / poses,
        first.robot_requests as f64 / poses,
        pairs[0].direct_requests as f64 / poses
    );
    if !first.dataset_text.is_empty() {
        let d = persist(&first.dataset_text, 50, &std::env::temp_dir());
        println!(
            "persisting the full dataset once ({} bytes: serialise + write_atomic, 2 fsyncs) \
             on disk: {:.2} ms",
            first.dataset_text.len(),
            ms(d)
        );
        if tmpfs.is_dir() {
            let d = persist(&first.dataset_text, 50, tmpfs);
            println!("the same on tmpfs (fsync free): {:.2} ms", ms(d));
        }
    }
    let least_seen = pairs
        .iter()
        .flat_map(|p| &p.loaded)
        .filter_map(|r| r.least_seen)
        .min();
    if let Some(seen) = least_seen {
        println!("every subscriber saw at least {seen} of {poses} sample lines");
    }
    let peak = pairs
        .iter()
        .map(|p| peak_mib(&p.alone).max(peak_mib(&p.loaded)))
        .fold(0.0, f64::max);
    println!(
        "peak RSS of the process (daemon + mock cell + clients): {peak:.1} MiB; RSS at start \
         {:.1} MiB{}",
        rss_start as f64 / 1024.0,
        if reset_peak() {
            ""
        } else {
            " [VmHWM could not be reset: peaks are cumulative]"
        }
    );
}

/// The overhead per pose in campaigns of each of `sizes` poses (zero motion, state on disk, no
/// subscriber), and what saving a sample costs alone at that size.
async fn bench_sizes(sizes: &[usize], runs: usize, client_runtime: Handle) {
    println!();
    println!("campaign sizes: zero motion, state on disk, no subscriber, {runs} runs each");
    let options = |n: usize| Options {
        poses: Some(n),
        ..zero_motion()
    };
    // Unmeasured: page cache, allocator and sockets warm.
    let warm = campaign(
        &options(sizes.first().copied().unwrap_or(21)),
        0,
        &client_runtime,
    )
    .await;
    assert_eq!(warm.outcome.phase, Phase::AwaitingDecision);
    let mut on_poses: Vec<Vec<f64>> = vec![Vec::new(); sizes.len()];
    let mut direct_ms: Vec<Vec<f64>> = vec![Vec::new(); sizes.len()];
    let mut last: Vec<Option<CampaignRun>> = sizes.iter().map(|_| None).collect();
    let (mut skipped, mut gate_pauses) = (vec![0; sizes.len()], vec![0; sizes.len()]);
    for _ in 0..runs {
        // Interleaved, so that drift in the machine's load hits every size alike.
        for (i, &n) in sizes.iter().enumerate() {
            let run = campaign(&options(n), 0, &client_runtime).await;
            assert_eq!(run.outcome.phase, Phase::AwaitingDecision, "{n} poses");
            assert_eq!(run.outcome.planned, n, "{n} poses planned");
            skipped[i] += run.outcome.skipped.len();
            gate_pauses[i] += run.outcome.gate_pauses;
            on_poses[i].extend(poses_ms(std::slice::from_ref(&run)));
            let (times, _) = direct(&options(n)).await;
            direct_ms[i].push(times.iter().copied().map(ms).sum());
            last[i] = Some(run);
        }
    }
    println!();
    println!(
        "| poses | on the poses, median | direct device loop | overhead per pose | skipped, \
         gate pauses (all runs) | saving the last sample alone | appending it to the journal |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (i, &n) in sizes.iter().enumerate() {
        let (daemon, direct) = (median(on_poses[i].clone()), median(direct_ms[i].clone()));
        let text = last[i]
            .as_ref()
            .map(|r| r.dataset_text.as_str())
            .unwrap_or("");
        let (save, append) = if text.is_empty() {
            ("n/a".to_string(), "n/a".to_string())
        } else {
            (
                format!(
                    "{:.2} ms (rewrite the whole dataset, {} bytes)",
                    ms(persist(text, 20, &std::env::temp_dir())),
                    text.len()
                ),
                format!(
                    "{:.2} ms",
                    ms(persist_journal(text, n, &std::env::temp_dir()))
                ),
            )
        };
        println!(
            "| {n} | {daemon:.1} ms | {direct:.1} ms | {:.3} ms | {}, {} | {save} | {append} |",
            (daemon - direct) / n as f64,
            skipped[i],
            gate_pauses[i]
        );
    }
    println!(
        "(overhead per pose = (on the poses - direct loop) / poses, medians of {runs} runs; a \
         skipped pose's retakes and a gate pause's preflight count as overhead)"
    );
}
