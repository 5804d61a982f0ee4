//! Link benchmark (issue 5 targets): 200-item upload + verify to the MAVSDK autopilot peer over
//! loopback (target <= 0.2 s), round trips per item in the loss-free case (target <= 1), and
//! MAVProxy's `wp load` of the same 200 waypoints to the same kind of peer as the baseline.
//!
//! Run: `TERRAPLAN_PYTHON=/work/venv/bin/python cargo bench --bench link`.
//! Needs the peers venv (tests/peers/requirements.txt); prints a skip line without it.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use terraplan::link::driver::{Link, LinkOptions};
use terraplan::link::url::LinkUrl;
use terraplan::link::{self, TransferOptions};
use terraplan::mission::{cmd, frame, Mission, MissionItem};

const N: usize = 200;
const RUNS: usize = 7;

fn python() -> Option<PathBuf> {
    let p = std::env::var("TERRAPLAN_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"));
    p.exists().then_some(p)
}

fn mission() -> Mission {
    Mission {
        items: (1..=N)
            .map(|i| {
                let mut w = MissionItem::nav(
                    cmd::NAV_WAYPOINT,
                    frame::GLOBAL_RELATIVE_ALT,
                    40.25 + i as f64 * 1e-4,
                    -105.61 + i as f64 * 1e-4,
                    100.0 + i as f64,
                );
                w.params[1] = 2.0;
                w
            })
            .collect(),
        ..Mission::default()
    }
}

/// The same waypoints as QGC WPL 110 (line 0 = home, as MAVProxy expects).
fn wpl(m: &Mission) -> String {
    let mut s = String::from("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40.25\t-105.61\t3050\t1\n");
    for (i, w) in m.items.iter().enumerate() {
        s += &format!(
            "{}\t0\t{}\t{}\t0\t2\t0\t0\t{:.7}\t{:.7}\t{}\t1\n",
            i + 1,
            w.frame,
            w.command,
            w.lat(),
            w.lon(),
            w.alt()
        );
    }
    s
}

struct Peer {
    child: Child,
    port: u16,
    /// The peer's TMPDIR (mavsdk_server leaves a component-metadata folder there).
    _tmp: tempfile::TempDir,
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_peer(py: &PathBuf) -> Peer {
    let tmp = tempfile::tempdir().expect("peer temp dir");
    let mut child = Command::new(py)
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/peers/mavsdk_autopilot.py"))
        .env("TMPDIR", tmp.path())
        .args(["--lifetime", "600"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("start MAVSDK peer");
    let out = child.stdout.take().unwrap();
    let mut lines = BufReader::new(out).lines();
    let first = lines.next().expect("peer output").expect("peer line");
    let port = first
        .strip_prefix("PORT ")
        .and_then(|p| p.trim().parse().ok())
        .expect("PORT line");
    // keep draining the peer's reports so its pipe never fills
    std::thread::spawn(move || for _ in lines.by_ref() {});
    Peer {
        child,
        port,
        _tmp: tmp,
    }
}

fn stats(v: &mut [f64]) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    (v[0], v[v.len() / 2], v[v.len() - 1])
}

/// One MAVProxy `wp load` to a fresh peer; returns MAVProxy's own "Loaded N waypoints in X s".
fn mavproxy_once(py: &PathBuf, file: &std::path::Path, dir: &std::path::Path) -> Option<f64> {
    let peer = start_peer(py);
    let mp = PathBuf::from(py).parent()?.join("mavproxy.py");
    let mut child = Command::new(py)
        .arg("-u")
        .arg(&mp)
        .arg(format!("--master=udpout:127.0.0.1:{}", peer.port))
        .arg(format!("--state-basedir={}", dir.display()))
        .current_dir(dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .ok()?;
    let mut stdin = child.stdin.take()?;
    let (tx, rx) = std::sync::mpsc::channel();
    let out = child.stdout.take()?;
    std::thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut sent = false;
    let mut result = None;
    while Instant::now() < deadline {
        let Ok(l) = rx.recv_timeout(Duration::from_secs(1)) else {
            continue;
        };
        if l.contains("online system") && !sent {
            // let MAVProxy finish its own initial mission fetch first
            std::thread::sleep(Duration::from_secs(3));
            writeln!(stdin, "wp load {}", file.display()).ok()?;
            stdin.flush().ok()?;
            sent = true;
        }
        if let Some(rest) = l.split("waypoints in ").nth(1) {
            result = rest.trim().trim_end_matches('s').parse().ok();
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    result
}

fn main() {
    let Some(py) = python() else {
        println!("SKIPPED link bench: no Python peers venv (set TERRAPLAN_PYTHON)");
        return;
    };
    let m = mission();
    let peer = start_peer(&py);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let url = LinkUrl::parse(&format!("udpout:127.0.0.1:{}", peer.port)).unwrap();
    let opts = LinkOptions::default();
    let mut times = Vec::new();
    let mut per_item = Vec::new();
    rt.block_on(async {
        let mut link = Link::connect(&url, &opts).await.expect("connect to MAVSDK");
        for run in 0..=RUNS {
            let t0 = Instant::now();
            let r = link::upload_and_verify(
                &mut link,
                &m,
                &TransferOptions::default(),
                opts.config,
                &mut |_, _, _| {},
            )
            .await
            .expect("upload + verify");
            let dt = t0.elapsed().as_secs_f64();
            if run > 0 {
                // run 0 is a warm-up
                times.push(dt);
                per_item.push(r.stats.items_sent as f64 / N as f64);
            }
        }
    });
    let (min, med, max) = stats(&mut times);
    let rt_per_item = per_item.iter().cloned().fold(0.0, f64::max);
    println!("link/upload+verify {N} items to MAVSDK 4.1.0 over loopback UDP ({RUNS} runs after 1 warm-up):");
    println!(
        "  min {:.3} s  median {:.3} s  max {:.3} s   (target <= 0.200 s)",
        min, med, max
    );
    println!("  item messages per item (request/response round trips per item): {rt_per_item:.3} (target <= 1)");

    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("wp200.waypoints");
    std::fs::write(&file, wpl(&m)).unwrap();
    let mut mp: Vec<f64> = (0..3)
        .filter_map(|_| mavproxy_once(&py, &file, dir.path()))
        .collect();
    if mp.is_empty() {
        println!("  MAVProxy baseline: could not measure (mavproxy.py did not report a load time)");
        return;
    }
    let (mmin, mmed, _) = stats(&mut mp);
    println!(
        "MAVProxy 1.8.75 `wp load` of the same {} rows (upload only, no verify; its own timer), {} runs: min {:.3} s median {:.3} s",
        N + 1,
        mp.len(),
        mmin,
        mmed
    );
    println!(
        "  ratio terraplan upload+verify / MAVProxy upload = {:.2} (median)",
        med / mmed
    );
}
