//! Link benchmark (issue 5 targets): 200-item upload + verify to the MAVSDK autopilot peer over
//! loopback (target <= 0.2 s), round trips per item in the loss-free case (target <= 1), and
//! MAVProxy's `wp load` of the same 200 waypoints to the same kind of peer as the baseline.
//!
//! Run: `TERRAPLAN_PYTHON=/work/venv/bin/python cargo bench --bench link`.
//! Needs the peers venv (tests/peers/requirements.txt); prints a skip line without it.
//!
//! `cargo bench --bench link -- lossy [--uploads 100] [--rates 10,30,50] [--items 50]
//! [--workers 5] [--seed 1] [--restarts 2]` runs the issue-14 loss campaign instead: per loss rate, that many
//! connect + upload + verify runs (each a fresh link and a different mission, as separate
//! `terraplan upload` runs would be) through the seeded lossy proxy of tests/link_lossy.rs
//! (the rate dropped each way, 5% duplicates, 0-20 ms delay so reordering) to MAVSDK's
//! MissionRawServer, `--workers` peers at once. Each outcome is classified against what MAVSDK
//! itself reports holding: verified (our verify said yes and MAVSDK holds exactly that mission),
//! failed cleanly (a documented non-zero exit), or FALSE SUCCESS (we said verified but MAVSDK
//! holds something else). Prints counts and median/p95 wall time. `LOSSY_TRACE_DIR=D` also writes
//! MAVSDK's mission-transfer log per peer (D/peer-R-W.log) and the proxy's trace of every run that
//! did not verify (D/fail-R-K.txt: one line per datagram, direction, message and seq, fate).

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use terraplan::link::driver::{Link, LinkOptions};
use terraplan::link::url::LinkUrl;
use terraplan::link::{self, TransferOptions};
use terraplan::mission::{cmd, frame, Mission, MissionItem};

#[path = "../tests/link_lossy.rs"]
#[allow(dead_code)]
mod lossy;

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
    /// The peer's JSON reports (one per mission MAVSDK received).
    reports: std::sync::mpsc::Receiver<String>,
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
    start_peer_logged(py, None)
}

/// [`start_peer`], with MAVSDK's mission-transfer debugging on and its log in `log` if given.
fn start_peer_logged(py: &PathBuf, log: Option<&std::path::Path>) -> Peer {
    let tmp = tempfile::tempdir().expect("peer temp dir");
    let stderr = match log {
        Some(p) => Stdio::from(std::fs::File::create(p).expect("peer log file")),
        None => Stdio::null(),
    };
    let mut child = Command::new(py)
        .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/peers/mavsdk_autopilot.py"))
        .env("TMPDIR", tmp.path())
        .env(
            "MAVSDK_MISSION_TRANSFER_DEBUGGING",
            if log.is_some() { "1" } else { "0" },
        )
        .args(["--lifetime", "7200"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(stderr)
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
    let (tx, reports) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for l in lines.map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    Peer {
        child,
        port,
        reports,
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
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "lossy") {
        campaign::run(&py, &args);
        return;
    }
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

/// The issue-14 loss campaign (see the file's header).
mod campaign {
    use super::*;
    use std::rc::Rc;
    use terraplan::link::LinkError;

    fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .map(|v| {
                v.parse()
                    .unwrap_or_else(|_| panic!("{name} {v}: not a valid value"))
            })
            .unwrap_or(default)
    }

    /// Mission number `k` of `n` items: a takeoff, a speed change and waypoints whose positions
    /// and altitudes depend on `k`, so a mission left over from an earlier run never passes for
    /// this one.
    pub fn mission(k: usize, n: usize) -> Mission {
        let mut items = vec![MissionItem::nav(
            cmd::NAV_TAKEOFF,
            frame::GLOBAL_RELATIVE_ALT,
            40.25 + k as f64 * 1e-5,
            -105.61,
            60.0,
        )];
        items.push(MissionItem {
            command: cmd::DO_CHANGE_SPEED,
            frame: frame::MISSION,
            params: [1.0, 10.0 + (k % 7) as f64, -1.0, 0.0, 0.0, 0.0, 0.0],
            autocontinue: true,
        });
        while items.len() < n {
            let i = items.len() as f64;
            let mut w = MissionItem::nav(
                cmd::NAV_WAYPOINT,
                frame::GLOBAL_RELATIVE_ALT,
                40.25 + 1e-4 * i + k as f64 * 1e-6,
                -105.61 + 1e-4 * (i * 0.7 + k as f64).sin(),
                100.0 + (k % 50) as f64 + i * 0.25,
            );
            w.params[1] = 2.0;
            items.push(w);
        }
        items.truncate(n);
        Mission {
            items,
            ..Mission::default()
        }
    }

    /// Does MAVSDK's report (its received mission) equal `m`, item by item?
    fn peer_holds(report: &serde_json::Value, m: &Mission) -> bool {
        let Some(items) = report["items"].as_array() else {
            return false;
        };
        if report["result"] != "SUCCESS" || items.len() != m.items.len() {
            return false;
        }
        items.iter().zip(&m.items).all(|(v, w)| {
            let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
            let global = w.frame != frame::MISSION;
            let scale = if global { 1e7 } else { 1.0 };
            v["command"].as_u64() == Some(w.command as u64)
                && (f("x") / scale - w.params[4]).abs() <= 1e-7
                && (f("y") / scale - w.params[5]).abs() <= 1e-7
                && (f("z") - w.params[6]).abs() <= 0.01
                && (f("param1") - w.params[0]).abs() <= 1e-5
                && (f("param2") - w.params[1]).abs() <= 1e-5
        })
    }

    #[derive(Debug, Clone)]
    enum Outcome {
        Verified,
        Clean { exit: i32, what: String },
        FalseSuccess(String),
    }

    /// One connect + upload + verify of mission `k` through `port`, classified against what
    /// the MAVSDK `peer` reports holding.
    async fn once(
        port: u16,
        peer: &Peer,
        k: usize,
        items: usize,
        t: TransferOptions,
    ) -> (Outcome, f64) {
        let m = mission(k, items);
        // Earlier reports are about earlier missions.
        while peer.reports.try_recv().is_ok() {}
        let t0 = Instant::now();
        let url = LinkUrl::parse(&format!("udpout:127.0.0.1:{port}")).unwrap();
        // The CLI's defaults (heartbeat timeout 5 s, spec timeouts, 5 retries, 2 restarts).
        let opts = LinkOptions::default();
        let r: Result<_, LinkError> = async {
            let mut link = Link::connect(&url, &opts).await?;
            link::upload_and_verify(&mut link, &m, &t, opts.config, &mut |_, _, _| {}).await
        }
        .await;
        let dt = t0.elapsed().as_secs_f64();
        let outcome = match r {
            Ok(_) => {
                // MAVSDK prints its report when the upload completes, before our read-back.
                let mut last = None;
                let until = Instant::now() + Duration::from_secs(3);
                while Instant::now() < until {
                    match peer.reports.try_recv() {
                        Ok(l) => last = serde_json::from_str::<serde_json::Value>(&l).ok(),
                        Err(_) if last.is_some() => break,
                        Err(_) => tokio::time::sleep(Duration::from_millis(20)).await,
                    }
                }
                match last {
                    Some(rep) if peer_holds(&rep, &m) => Outcome::Verified,
                    Some(rep) => Outcome::FalseSuccess(format!(
                        "MAVSDK reports {} with {} items",
                        rep["result"],
                        rep["items"].as_array().map_or(0, |a| a.len())
                    )),
                    None => Outcome::FalseSuccess("MAVSDK reports no mission received".into()),
                }
            }
            Err(e) => {
                let exit = e.exit() as i32;
                let what = e.to_string();
                if exit == 70 || exit == 0 {
                    Outcome::FalseSuccess(format!("exit {exit}: {what}"))
                } else {
                    Outcome::Clean { exit, what }
                }
            }
        };
        (outcome, dt)
    }

    fn pct(v: &mut [f64], p: f64) -> f64 {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(|a, b| a.total_cmp(b));
        v[((v.len() as f64 - 1.0) * p).round() as usize]
    }

    /// A short class of an error message for the summary.
    fn class(what: &str) -> String {
        let w = what.to_lowercase();
        for key in [
            "no autopilot heartbeat",
            "read-back for verification",
            "timeout waiting for mission_count",
            "verification failed",
        ] {
            if w.contains(key) {
                return key.to_string();
            }
        }
        what.chars().take(70).collect()
    }

    pub fn run(py: &PathBuf, args: &[String]) {
        let uploads: usize = arg(args, "--uploads", 100);
        let items: usize = arg(args, "--items", 50);
        let workers: usize = arg(args, "--workers", 5);
        let seed: u64 = arg(args, "--seed", 1);
        let rates: String = arg(args, "--rates", "10,30,50".to_string());
        // Whole-transfer restarts (the CLI's --link-restarts; default 2).
        let t = TransferOptions {
            restarts: arg(args, "--restarts", TransferOptions::default().restarts),
            ..TransferOptions::default()
        };
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        println!(
            "link/lossy: {uploads} connect+upload+verify runs of a {items}-item mission per loss \
             rate, {workers} MAVSDK 4 peers at once, proxy seed {seed}, 5% duplicates, 0-20 ms delay, \
             {} restarts", t.restarts
        );
        for rate in rates
            .split(',')
            .map(|r| r.trim().parse::<u64>().expect("--rates"))
        {
            // LOSSY_TRACE_DIR=D: MAVSDK's transfer log per peer (D/peer-R-W.log) and, for every
            // run that did not verify, the proxy's trace of that run (D/fail-R-K.txt).
            let trace_dir = std::env::var_os("LOSSY_TRACE_DIR").map(PathBuf::from);
            if let Some(d) = &trace_dir {
                std::fs::create_dir_all(d).expect("LOSSY_TRACE_DIR");
            }
            let peers: Vec<Rc<Peer>> = (0..workers)
                .map(|w| {
                    let log = trace_dir
                        .as_ref()
                        .map(|d| d.join(format!("peer-{rate}-{w}.log")));
                    Rc::new(start_peer_logged(py, log.as_deref()))
                })
                .collect();
            let t0 = Instant::now();
            let local = tokio::task::LocalSet::new();
            let results = local.block_on(&rt, async {
                let mut tasks = Vec::new();
                for (w, peer) in peers.iter().enumerate() {
                    let peer = peer.clone();
                    let imp = lossy::Impair {
                        drop: rate as f64 / 100.0,
                        dup: 0.05,
                        max_delay_ms: 20,
                    };
                    let pseed = seed
                        .wrapping_mul(1_000_003)
                        .wrapping_add(rate * 1000 + w as u64);
                    let trace_dir = trace_dir.clone();
                    tasks.push(tokio::task::spawn_local(async move {
                        let trace = trace_dir.as_ref().map(|_| lossy::Trace::default());
                        let port = lossy::lossy_proxy_traced(
                            peer.port,
                            pseed,
                            imp,
                            Default::default(),
                            trace.clone(),
                        )
                        .await;
                        let mut out = Vec::new();
                        for k in (w..uploads).step_by(workers) {
                            if let Some(t) = &trace {
                                t.lock().unwrap().clear();
                            }
                            let start = std::time::SystemTime::now();
                            let (o, dt) = once(port, &peer, k, items, t).await;
                            if let (Some(d), Some(tr)) = (&trace_dir, &trace) {
                                if !matches!(o, Outcome::Verified) {
                                    let mut text = format!(
                                        "upload {k} worker {w} started {:?} (unix), {dt:.2} s: {o:?}\n",
                                        start
                                            .duration_since(std::time::UNIX_EPOCH)
                                            .unwrap_or_default()
                                    );
                                    for l in tr.lock().unwrap().iter() {
                                        text += l;
                                        text.push('\n');
                                    }
                                    let _ = std::fs::write(d.join(format!("fail-{rate}-{k}.txt")), text);
                                }
                            }
                            out.push((k, o, dt));
                        }
                        out
                    }));
                }
                let mut all = Vec::new();
                for t in tasks {
                    all.extend(t.await.expect("worker"));
                }
                all
            });
            let wall = t0.elapsed().as_secs_f64();
            let mut verified = 0;
            let mut clean = 0;
            let mut false_success = 0;
            let mut t_ok = Vec::new();
            let mut t_all = Vec::new();
            let mut classes: std::collections::BTreeMap<String, usize> = Default::default();
            for (k, o, dt) in &results {
                t_all.push(*dt);
                match o {
                    Outcome::Verified => {
                        verified += 1;
                        t_ok.push(*dt);
                    }
                    Outcome::Clean { exit, what } => {
                        clean += 1;
                        *classes
                            .entry(format!("exit {exit}: {}", class(what)))
                            .or_default() += 1;
                    }
                    Outcome::FalseSuccess(why) => {
                        false_success += 1;
                        println!("  FALSE SUCCESS upload {k}: {why}");
                    }
                }
            }
            println!(
                "{rate}% loss each way: verified {verified}/{n}, failed cleanly {clean}, false \
                 success {false_success}; time per run median {:.2} s p95 {:.2} s (verified runs: \
                 median {:.2} s p95 {:.2} s); campaign wall {wall:.0} s",
                pct(&mut t_all.clone(), 0.5),
                pct(&mut t_all, 0.95),
                pct(&mut t_ok.clone(), 0.5),
                pct(&mut t_ok, 0.95),
                n = results.len(),
            );
            for (c, n) in classes {
                println!("    {n} x {c}");
            }
        }
    }
}
