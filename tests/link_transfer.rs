//! MAVLink mission transfer against real peers on 127.0.0.1 (ephemeral ports, deadlines):
//! MAVSDK 4 as the autopilot (tests/peers/mavsdk_autopilot.py), pymavlink as an independent
//! ground station (tests/peers/pymavlink_gcs.py), a seeded lossy UDP proxy (drop, duplicate,
//! reorder, delay, both directions), and a hand-written fake vehicle over the mavlink crate for
//! what the real peers cannot do (legacy requests, NO_SPACE, NACKs, seq 0 home, signing, bogus
//! counts, wrong read-back).

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::*;
use mavlink::{AsyncConnectable, AsyncMavConnection, MavHeader, UdpConfig, UdpMode};
use serde_json::Value;
use terraplan::link::driver::{Link, LinkOptions};
use terraplan::link::proto::{Address, Config, MissionKind, Step, TransferError};
use terraplan::link::url::LinkUrl;
use terraplan::link::{self as tlink, LinkError, TransferOptions};
use terraplan::mission::{cmd, frame, Firmware, GeoPoint, Mission, MissionItem};

use crate::link_lossy::{lossy_proxy, Impair};
use crate::support;

// ------------------------------------------------------------------ helpers

/// A 200-item (or `n`) survey-like mission with varied params, a takeoff and a speed change.
fn survey(n: usize) -> Mission {
    let mut items = vec![MissionItem::nav(
        cmd::NAV_TAKEOFF,
        frame::GLOBAL_RELATIVE_ALT,
        40.2501234,
        -105.6087651,
        60.0,
    )];
    items.push(MissionItem {
        command: cmd::DO_CHANGE_SPEED,
        frame: frame::MISSION,
        params: [1.0, 12.5, -1.0, 0.0, 0.0, 0.0, 0.0],
        autocontinue: true,
    });
    while items.len() < n {
        let i = items.len() as f64;
        let mut w = MissionItem::nav(
            cmd::NAV_WAYPOINT,
            frame::GLOBAL,
            40.25 + 0.000_123_456_7 * i,
            -105.61 + 0.000_098_765_4 * (i * 0.7).sin(),
            3100.0 + 13.37 * (i * 0.3).cos(),
        );
        w.params[1] = 2.0; // acceptance radius
        w.params[3] = f64::NAN; // yaw unset
        items.push(w);
    }
    items.truncate(n);
    Mission {
        firmware: Firmware::Px4,
        home: Some(GeoPoint {
            lat: 40.25,
            lon: -105.61,
            alt: 3050.0,
        }),
        items,
        ..Mission::default()
    }
}

/// MAVSDK's MissionRawServer in a child process (killed on drop).
struct MavsdkPeer {
    child: Child,
    _stdin: ChildStdin,
    lines: std::sync::mpsc::Receiver<String>,
    port: u16,
    /// The peer's TMPDIR: mavsdk_server leaves a component-metadata folder there, removed
    /// with this (after the child is killed).
    _tmp: tempfile::TempDir,
}

impl MavsdkPeer {
    fn start(test: &str) -> Option<MavsdkPeer> {
        Self::start_with(test, &[])
    }

    fn start_with(test: &str, extra: &[&str]) -> Option<MavsdkPeer> {
        let py = support::python_or_skip(test)?;
        let script = support::root().join("tests/peers/mavsdk_autopilot.py");
        let tmp = tempfile::tempdir().expect("peer temp dir");
        let mut child = Command::new(py)
            .arg(script)
            .env("TMPDIR", tmp.path())
            .args(["--lifetime", "300"])
            .args(extra)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start MAVSDK peer");
        let stdin = child.stdin.take().unwrap();
        let out = child.stdout.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(l).is_err() {
                    break;
                }
            }
        });
        let first = lines
            .recv_timeout(Duration::from_secs(30))
            .expect("MAVSDK peer did not start");
        let port = first
            .strip_prefix("PORT ")
            .and_then(|p| p.trim().parse().ok())
            .unwrap_or_else(|| panic!("unexpected first line {first:?}"));
        Some(MavsdkPeer {
            child,
            _stdin: stdin,
            lines,
            port,
            _tmp: tmp,
        })
    }

    fn url(&self) -> String {
        format!("udpout:127.0.0.1:{}", self.port)
    }

    /// The next mission MAVSDK reports as received.
    fn received(&self, within: Duration) -> Option<Value> {
        self.lines
            .recv_timeout(within)
            .ok()
            .map(|l| serde_json::from_str(&l).expect("peer JSON"))
    }

    /// All missions reported so far (non-blocking).
    fn drain_received(&self) -> Vec<Value> {
        std::iter::from_fn(|| self.lines.try_recv().ok())
            .map(|l| serde_json::from_str(&l).expect("peer JSON"))
            .collect()
    }
}

impl Drop for MavsdkPeer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn num(v: &Value) -> f64 {
    match v {
        Value::Number(n) => n.as_f64().unwrap(),
        Value::String(s) if s == "nan" => f64::NAN,
        other => panic!("not a number: {other}"),
    }
}

/// Compare the items a peer reports (MISSION_ITEM_INT fields) with the mission sent.
fn assert_peer_items_match(items: &[Value], mission: &Mission) {
    assert_eq!(items.len(), mission.items.len(), "item count");
    for (i, (v, m)) in items.iter().zip(&mission.items).enumerate() {
        assert_eq!(v["seq"].as_u64().unwrap() as usize, i);
        assert_eq!(
            v["command"].as_u64().unwrap() as u16,
            m.command,
            "item {i} command"
        );
        assert_eq!(
            frame::normalise(v["frame"].as_u64().unwrap() as u8),
            frame::normalise(m.frame),
            "item {i} frame"
        );
        let scale = if m.frame == frame::MISSION { 1.0 } else { 1e7 };
        for (k, p) in [("x", 4), ("y", 5)] {
            let got = num(&v[k]);
            if m.params[p].is_nan() {
                assert_eq!(got as i64, i32::MAX as i64, "item {i} {k} unset");
            } else {
                assert!(
                    (got / scale - m.params[p]).abs() <= 0.5e-7 + 1e-12,
                    "item {i} {k}: {got} vs {}",
                    m.params[p]
                );
            }
        }
        assert!((num(&v["z"]) - m.params[6]).abs() <= 0.01, "item {i} z");
        for (k, p) in [("param1", 0), ("param2", 1), ("param3", 2), ("param4", 3)] {
            let got = num(&v[k]);
            let want = m.params[p];
            assert!(
                (want.is_nan() && got.is_nan()) || (got - want).abs() <= 1e-6 * want.abs().max(1.0),
                "item {i} {k}: {got} vs {want}"
            );
        }
        assert_eq!(v["autocontinue"].as_u64().unwrap() == 1, m.autocontinue);
    }
}

fn opts() -> LinkOptions {
    LinkOptions {
        heartbeat_timeout: Duration::from_secs(10),
        ..LinkOptions::default()
    }
}

async fn connect(url: &str, o: &LinkOptions) -> Result<Link, LinkError> {
    Link::connect(&LinkUrl::parse(url).unwrap(), o).await
}

async fn upload(
    url: &str,
    o: &LinkOptions,
    m: &Mission,
    t: &TransferOptions,
) -> Result<tlink::UploadReport, LinkError> {
    let mut link = connect(url, o).await?;
    tlink::upload_and_verify(&mut link, m, t, o.config, &mut |_, _, _| {}).await
}

/// Upload `m` to `url` (60 s deadline), check that it verified as all of `m`'s items and that
/// the MAVSDK `peer` reports receiving those items; returns the report.
async fn upload_to_peer(url: &str, peer: &MavsdkPeer, m: &Mission) -> tlink::UploadReport {
    let r = tokio::time::timeout(
        Duration::from_secs(60),
        upload(url, &opts(), m, &TransferOptions::default()),
    )
    .await
    .expect("deadline")
    .unwrap_or_else(|e| panic!("upload to {url}: {e}"));
    assert_eq!(r.verified, vec![(MissionKind::Mission, m.items.len())]);
    let got = peer
        .received(Duration::from_secs(5))
        .expect("MAVSDK reported the mission");
    assert_eq!(got["result"], "SUCCESS");
    assert_peer_items_match(got["items"].as_array().unwrap(), m);
    r
}

// ------------------------------------------------------------------ MAVSDK peer tests

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_200_items_to_mavsdk_verifies_and_mavsdk_holds_them() {
    let Some(peer) = MavsdkPeer::start("upload_200_items_to_mavsdk") else {
        return;
    };
    let m = survey(200);
    let r = upload_to_peer(&peer.url(), &peer, &m).await;
    assert_eq!(
        r.vehicle.address,
        Address {
            system: 1,
            component: 1
        }
    );
    assert_eq!(r.vehicle.firmware, Firmware::Generic);
    // Loss-free: exactly one item message per item, no re-sends, one count.
    assert_eq!(r.stats.items_sent, 200);
    assert_eq!(r.stats.resends, 0);
    assert_eq!(r.stats.counts_sent, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_at_10_percent_loss_each_way_succeeds_and_verifies() {
    let Some(peer) = MavsdkPeer::start("upload_at_10_percent_loss") else {
        return;
    };
    let imp = Impair {
        drop: 0.10,
        dup: 0.05,
        max_delay_ms: 8,
    };
    let port = lossy_proxy(peer.port, 0x5eed_0010, imp).await;
    let m = survey(200);
    let r = tokio::time::timeout(
        Duration::from_secs(240),
        upload(
            &format!("udpout:127.0.0.1:{port}"),
            &opts(),
            &m,
            &TransferOptions::default(),
        ),
    )
    .await
    .expect("deadline")
    .expect("upload through 10% loss");
    eprintln!("10% loss: restarts {} stats {:?}", r.restarts, r.stats);
    assert_eq!(r.verified, vec![(MissionKind::Mission, 200)]);
    let all = peer.drain_received();
    let last = all.last().expect("MAVSDK reported a mission");
    assert_eq!(last["result"], "SUCCESS");
    assert_peer_items_match(last["items"].as_array().unwrap(), &m);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_few_uploads_at_10_percent_loss_all_verify_and_mavsdk_holds_each() {
    // The loss campaign's conditions (BENCHMARKS.md "Lossy link"), a few runs: 10% dropped
    // each way, 5% duplicated, 0-20 ms delay (reordering), seeded; each run a fresh link (as
    // separate `terraplan upload` runs) and a different mission, so a mission MAVSDK held from
    // the run before never passes for this one.
    let Some(peer) = MavsdkPeer::start("a_few_uploads_at_10_percent_loss") else {
        return;
    };
    let imp = Impair {
        drop: 0.10,
        dup: 0.05,
        max_delay_ms: 20,
    };
    let port = lossy_proxy(peer.port, 0x5eed_1010, imp).await;
    let url = format!("udpout:127.0.0.1:{port}");
    for k in 0..3 {
        let mut m = survey(30);
        for it in m.items.iter_mut().filter(|i| i.frame != frame::MISSION) {
            it.params[4] += 1e-5 * (k + 1) as f64;
            it.params[6] += k as f64;
        }
        let r = tokio::time::timeout(
            Duration::from_secs(120),
            upload(&url, &opts(), &m, &TransferOptions::default()),
        )
        .await
        .expect("deadline")
        .unwrap_or_else(|e| panic!("upload {k} through 10% loss: {e}"));
        assert_eq!(r.verified, vec![(MissionKind::Mission, 30)]);
        let all = peer.drain_received();
        let last = all.last().expect("MAVSDK reported the mission");
        assert_eq!(last["result"], "SUCCESS");
        assert_peer_items_match(last["items"].as_array().unwrap(), &m);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_at_30_percent_loss_verifies_or_times_out_never_wrong() {
    let Some(peer) = MavsdkPeer::start("upload_at_30_percent_loss") else {
        return;
    };
    let imp = Impair {
        drop: 0.30,
        dup: 0.05,
        max_delay_ms: 8,
    };
    let port = lossy_proxy(peer.port, 0x5eed_0030, imp).await;
    let m = survey(200);
    let t = TransferOptions {
        restarts: 0,
        ..TransferOptions::default()
    };
    let r = tokio::time::timeout(
        Duration::from_secs(240),
        upload(&format!("udpout:127.0.0.1:{port}"), &opts(), &m, &t),
    )
    .await
    .expect("deadline");
    eprintln!(
        "30% loss outcome: {:?}",
        r.as_ref()
            .map(|r| (r.restarts, r.stats))
            .map_err(|e| e.to_string())
    );
    match r {
        Ok(rep) => {
            assert_eq!(rep.verified, vec![(MissionKind::Mission, 200)]);
            let all = peer.drain_received();
            let last = all.last().expect("MAVSDK holds a mission");
            assert_peer_items_match(last["items"].as_array().unwrap(), &m);
        }
        Err(e) => {
            assert_eq!(e.exit(), terraplan::error::Exit::Timeout, "{e}");
            // Whatever MAVSDK completed, it never completed a *different* mission.
            for got in peer.drain_received() {
                if got["result"] == "SUCCESS" {
                    assert_peer_items_match(got["items"].as_array().unwrap(), &m);
                }
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn download_reads_a_mission_written_by_pymavlink() {
    let Some(peer) = MavsdkPeer::start("download_reads_pymavlink_mission") else {
        return;
    };
    let py = support::python_or_skip("download_reads_pymavlink_mission").unwrap();
    let m = survey(25);
    let wire = terraplan::link::proto::wire::mission_to_wire(
        &m,
        MissionKind::Mission,
        Firmware::Px4,
        Address {
            system: 1,
            component: 1,
        },
    )
    .unwrap();
    let items: Vec<Value> = wire
        .iter()
        .map(|w| {
            let f = |v: f32| {
                if v.is_nan() {
                    Value::from(f64::NAN.to_string())
                } else {
                    Value::from(v as f64)
                }
            };
            serde_json::json!({
                "frame": num_traits::ToPrimitive::to_u8(&w.frame).unwrap(),
                "command": num_traits::ToPrimitive::to_u16(&w.command).unwrap(),
                "param1": f(w.param1), "param2": f(w.param2), "param3": f(w.param3),
                "param4": f(w.param4), "x": w.x, "y": w.y, "z": w.z as f64,
                "autocontinue": w.autocontinue,
            })
        })
        .collect();
    let dir = support::tempdir();
    let file = dir.path().join("items.json");
    // Python reads "nan" strings as floats via float(); keep the JSON simple for it.
    std::fs::write(
        &file,
        serde_json::to_string(&items)
            .unwrap()
            .replace("\"NaN\"", "NaN"),
    )
    .unwrap();
    let out = run_with_deadline(
        Command::new(&py)
            .arg(support::root().join("tests/peers/pymavlink_gcs.py"))
            .args(["--url", &peer.url(), "upload"])
            .arg(&file),
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "pymavlink upload failed: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let mut link = connect(&peer.url(), &opts()).await.unwrap();
    let got = tokio::time::timeout(
        Duration::from_secs(30),
        tlink::download(
            &mut link,
            &[MissionKind::Mission],
            Config::default(),
            &TransferOptions::default(),
            &mut |_, _, _| {},
        ),
    )
    .await
    .expect("deadline")
    .expect("download");
    let diffs = terraplan::link::verify::compare(
        MissionKind::Mission,
        Firmware::Generic,
        &m.items,
        &got.items,
    );
    assert!(diffs.is_empty(), "{diffs:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pymavlink_reads_back_what_terraplan_uploaded() {
    let Some(peer) = MavsdkPeer::start("pymavlink_reads_back") else {
        return;
    };
    let py = support::python_or_skip("pymavlink_reads_back").unwrap();
    let m = survey(40);
    upload(&peer.url(), &opts(), &m, &TransferOptions::default())
        .await
        .expect("upload");
    let out = run_with_deadline(
        Command::new(&py)
            .arg(support::root().join("tests/peers/pymavlink_gcs.py"))
            .args(["--url", &peer.url(), "download"]),
        Duration::from_secs(60),
    );
    assert!(out.status.success());
    let v: Value = serde_json::from_slice(&out.stdout).expect("pymavlink JSON");
    assert_peer_items_match(v["items"].as_array().unwrap(), &m);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clear_empties_the_mavsdk_mission() {
    let Some(peer) = MavsdkPeer::start("clear_empties_mavsdk") else {
        return;
    };
    let m = survey(10);
    upload(&peer.url(), &opts(), &m, &TransferOptions::default())
        .await
        .expect("upload");
    let mut link = connect(&peer.url(), &opts()).await.unwrap();
    tlink::clear(&mut link, &[MissionKind::Mission], Config::default())
        .await
        .expect("clear");
    let got = tlink::download(
        &mut link,
        &[MissionKind::Mission],
        Config::default(),
        &TransferOptions::default(),
        &mut |_, _, _| {},
    )
    .await
    .expect("download");
    assert!(got.items.is_empty(), "{} items left", got.items.len());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn udpin_waits_for_mavsdk_pushing_to_us() {
    let port = {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        s.local_addr().unwrap().port()
    };
    let conn = format!("udpout://127.0.0.1:{port}");
    let Some(peer) = MavsdkPeer::start_with("udpin_waits_for_mavsdk", &["--connection", &conn])
    else {
        return;
    };
    upload_to_peer(&format!("udpin:127.0.0.1:{port}"), &peer, &survey(30)).await;
}

/// A valid MAVLink 2 HEARTBEAT frame (correct CRC) with autopilot = 200, which is not a
/// MAV_AUTOPILOT value: the crate reports it as a parse error.
fn bad_enum_heartbeat() -> Vec<u8> {
    let payload = [0u8, 0, 0, 0, 2, 200, 0, 3, 3];
    let mut f = vec![0xFD, payload.len() as u8, 0, 0, 0, 1, 1, 0, 0, 0];
    f.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&f[1..], 50);
    f.extend_from_slice(&crc.to_le_bytes());
    f
}

/// A TCP server that bridges one client to MAVSDK's UDP port, injecting garbage bytes and an
/// unknown message id into the TCP stream (which the client must skip, not die on).
async fn tcp_bridge(udp_port: u16) -> u16 {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    tokio::spawn(async move {
        let (tcp, _) = listener.accept().await.unwrap();
        let (mut rd, mut wr) = tcp.into_split();
        let udp = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
        udp.connect(("127.0.0.1", udp_port)).await.unwrap();
        let u2 = udp.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 4096];
            while let Ok(n) = rd.read(&mut buf).await {
                if n == 0 {
                    break;
                }
                let _ = u2.send(&buf[..n]).await;
            }
        });
        let mut buf = vec![0u8; 4096];
        let mut k = 0u32;
        while let Ok(n) = udp.recv(&mut buf).await {
            k += 1;
            if k % 7 == 0 {
                // noise, a frame with a bad CRC, and a well-formed HEARTBEAT whose
                // autopilot value is not a MAV_AUTOPILOT (a parse error for the reader)
                let _ = wr.write_all(&[0x00, 0x13, 0xFD, 0x01]).await;
                let _ = wr
                    .write_all(&[0xFD, 1, 0, 0, 0, 1, 1, 0xEF, 0xCD, 0xAB, 0x55, 0x12, 0x34])
                    .await;
                let _ = wr.write_all(&bad_enum_heartbeat()).await;
            }
            if wr.write_all(&buf[..n]).await.is_err() {
                break;
            }
        }
    });
    port
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tcpout_upload_survives_garbage_and_unknown_messages() {
    let Some(peer) = MavsdkPeer::start("tcpout_upload") else {
        return;
    };
    let port = tcp_bridge(peer.port).await;
    upload_to_peer(&format!("tcpout:127.0.0.1:{port}"), &peer, &survey(60)).await;
}

fn run_with_deadline(cmd: &mut Command, within: Duration) -> std::process::Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > within {
            let _ = child.kill();
            panic!("{cmd:?} exceeded {within:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

// ------------------------------------------------------------------ CLI against MAVSDK

#[test]
fn cli_clear_against_mavsdk_prints_what_was_cleared() {
    let Some(peer) = MavsdkPeer::start("cli_clear_against_mavsdk") else {
        return;
    };
    let out = run_with_deadline(
        Command::new(support::bin()).args(["clear", "--url", &peer.url()]),
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "{}", support::stderr(&out));
    assert!(support::stdout(&out).contains("cleared mission on system 1"));
}

/// `DIR/m.waypoints`: home, a takeoff and two waypoints (3 mission items for the vehicle).
fn small_waypoints(dir: &Path) -> std::path::PathBuf {
    let file = dir.join("m.waypoints");
    std::fs::write(
        &file,
        "QGC WPL 110\n\
         0\t1\t0\t16\t0\t0\t0\t0\t40.25\t-105.61\t3050\t1\n\
         1\t0\t3\t22\t0\t0\t0\t0\t40.2501\t-105.6101\t60\t1\n\
         2\t0\t3\t16\t0\t0\t0\t0\t40.2502\t-105.6102\t80\t1\n\
         3\t0\t3\t16\t0\t0\t0\t0\t40.2503\t-105.6103\t80\t1\n",
    )
    .unwrap();
    file
}

#[test]
fn cli_upload_of_a_waypoints_file_verifies_and_says_so() {
    let dir = support::tempdir();
    let file = small_waypoints(dir.path());
    if !mission_readers_built(&file) {
        return;
    }
    let Some(peer) = MavsdkPeer::start("cli_upload_waypoints") else {
        return;
    };
    let out = run_with_deadline(
        Command::new(support::bin())
            .arg("upload")
            .arg(&file)
            .args(["--url", &peer.url()]),
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", support::stderr(&out));
    let so = support::stdout(&out);
    assert!(
        so.starts_with("verified: 3 mission items on system 1"),
        "{so}"
    );
    let got = peer
        .received(Duration::from_secs(5))
        .expect("MAVSDK got it");
    assert_eq!(got["items"].as_array().unwrap().len(), 3);
}

/// The mission-file readers (issue 4) must read the test file; fails loudly if they do not.
fn mission_readers_built(file: &Path) -> bool {
    let read = terraplan::mission::io::read_mission(file);
    assert!(read.is_ok(), "the .waypoints test file must read: {read:?}");
    true
}

#[test]
fn cli_upload_refuses_a_bad_url_with_usage_exit() {
    let out = support::run(&["upload", "nonexistent.plan", "--url", "ftp:nowhere"]);
    assert_eq!(out.status.code(), Some(2), "{}", support::stderr(&out));
    assert!(support::stderr(&out).contains("ftp:nowhere"));
}

#[test]
fn cli_clear_without_a_vehicle_times_out_with_exit_7() {
    // A bound but silent UDP port: nobody answers.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let url = format!("udpout:{}", silent.local_addr().unwrap());
    let out = run_with_deadline(
        Command::new(support::bin()).args(["clear", "--url", &url, "--heartbeat-timeout", "1"]),
        Duration::from_secs(20),
    );
    assert_eq!(out.status.code(), Some(7), "{}", support::stderr(&out));
    assert!(support::stderr(&out).contains("no autopilot heartbeat"));
}

// ------------------------------------------------------------------ fake vehicle

/// Behaviour of the hand-written fake vehicle.
#[derive(Clone, Default)]
struct FakeCfg {
    /// Heartbeat and behave as ArduPilot instead of PX4: seq 0 = home, items stored as
    /// `ap_store` / `ap_store_rally` say (refusing what `sanity_check_params` refuses), items
    /// outside a transfer answered with MAV_MISSION_ERROR and out-of-sequence ones with
    /// INVALID_SEQUENCE, requests beyond the list with MAV_MISSION_ERROR.
    ardupilot: bool,
    /// Ask with the legacy MISSION_REQUEST.
    legacy: bool,
    /// Refuse counts with NO_SPACE for this long after start.
    no_space_for: Duration,
    /// Answer every count with this result.
    nack: Option<MavMissionResult>,
    /// Announce this count on download instead of the real one.
    fake_count: Option<u16>,
    /// Report altitudes 1 m higher on download.
    alter_download: bool,
    /// Also send heartbeats, requests and acks from system 42.
    intruder: bool,
    /// MAVLink 2 signing key (outgoing signed, unsigned incoming refused).
    signing: Option<[u8; 32]>,
    /// On the first upload, stop answering after this many items.
    stall_once_after: Option<usize>,
    /// The heartbeat says fixed wing (ArduPlane) instead of a quadrotor.
    plane: bool,
    /// After the final ACCEPTED, also send the ERROR ack a late duplicate item draws.
    late_error_after_accept: bool,
    /// Lose the first final ACCEPTED and send only the ERROR ack of a late duplicate.
    late_error_instead_once: bool,
    /// Refuse counts above this with NO_SPACE and "Only N items are supported" (ArduPilot).
    max_items: Option<u16>,
    /// Before every heartbeat and every reply, send an ardupilotmega-only message (MEMINFO)
    /// whose payload holds 0xFD followed by what reads as a 200-byte MAVLink 2 header.
    fd_noise: bool,
    /// Acknowledge MISSION_CLEAR_ALL but keep the mission.
    keep_on_clear: bool,
    /// Also heartbeat as a camera (component 100, MAV_TYPE_CAMERA, MAV_AUTOPILOT_INVALID), first.
    camera: bool,
    /// Send only the camera's heartbeat (no autopilot).
    camera_only: bool,
    /// Listen on TCP (`tcpout:` URL) instead of UDP.
    tcp: bool,
}

#[derive(Default)]
struct FakeState {
    /// The mission list.
    held: Vec<MISSION_ITEM_INT_DATA>,
    fence: Vec<MISSION_ITEM_INT_DATA>,
    rally: Vec<MISSION_ITEM_INT_DATA>,
    float_items: usize,
    counts: usize,
    completed: usize,
    gcs_heartbeats: usize,
    /// Error acks sent for items (late or refused).
    item_nacks: usize,
    /// Most MISSION_REQUEST_INT received within 2 ms of each other (a download window).
    max_burst: usize,
}

impl FakeState {
    fn list(&mut self, t: MavMissionType) -> &mut Vec<MISSION_ITEM_INT_DATA> {
        match t {
            MavMissionType::MAV_MISSION_TYPE_FENCE => &mut self.fence,
            MavMissionType::MAV_MISSION_TYPE_RALLY => &mut self.rally,
            _ => &mut self.held,
        }
    }
}

/// What ArduPilot stores of one mission item and reads back, written from its source
/// independently of terraplan's table (libraries/AP_Mission/AP_Mission.cpp:
/// `sanity_check_params`, `mavlink_int_to_mission_cmd`, `mission_cmd_to_mavlink_int`;
/// GCS_MAVLink/MissionItemProtocol_Waypoints.cpp `get_item`, which sets autocontinue to 1; the
/// packet starts zeroed in `MissionItemProtocol::handle_mission_request_int`).
#[allow(deprecated)]
fn ap_store(
    p: &MISSION_ITEM_INT_DATA,
    plane: bool,
) -> Result<MISSION_ITEM_INT_DATA, MavMissionResult> {
    use MavMissionResult::*;
    let cmd = p.command as u32;
    // sanity_check_params: NaN allowed in param4 of 16/21/22/84 and params 3-4 of 85.
    let nan_ok =
        |i: usize| (i == 3 && matches!(cmd, 16 | 21 | 22 | 84 | 85)) || (i == 2 && cmd == 85);
    let ps = [p.param1, p.param2, p.param3, p.param4];
    let errs = [
        MAV_MISSION_INVALID_PARAM1,
        MAV_MISSION_INVALID_PARAM2,
        MAV_MISSION_INVALID_PARAM3,
        MAV_MISSION_INVALID_PARAM4,
    ];
    for i in 0..4 {
        if ps[i].is_infinite() || (ps[i].is_nan() && !nan_ok(i)) {
            return Err(errs[i]);
        }
    }
    let mut out = MISSION_ITEM_INT_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x: 0,
        y: 0,
        z: 0.0,
        seq: p.seq,
        command: p.command,
        target_system: 255,
        target_component: 190,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        current: 0,
        autocontinue: 1,
        mission_type: p.mission_type,
    };
    // C's float -> uint16_t / int16_t / uint8_t / int8_t conversions truncate.
    let u16c = |v: f32| v.trunc().clamp(0.0, 65535.0);
    let location = match cmd {
        16 => {
            if plane {
                out.param2 = p.param2.trunc().clamp(0.0, 255.0);
                out.param3 = p.param3.trunc().clamp(0.0, 255.0);
            } else {
                out.param1 = u16c(p.param1);
            }
            true
        }
        20 => false,
        21 => {
            out.param1 = u16c(p.param1);
            // loiter_ccw = is_negative(param4); read back as loiter_ccw ? -1 : 1.
            out.param4 = if p.param4 < 0.0 { -1.0 } else { 1.0 };
            true
        }
        22 | 82 => {
            out.param1 = u16c(p.param1);
            true
        }
        177 => {
            out.param1 = u16c(p.param1);
            out.param2 = p.param2.trunc();
            false
        }
        178 => {
            out.param1 = p.param1.trunc();
            out.param2 = p.param2;
            out.param3 = p.param3.trunc();
            false
        }
        // MAV_CMD_IMAGE_START_CAPTURE: image_start_capture_Command (AP_Mission.h) keeps
        // uint8_t instance, float interval_s, uint16_t total_num_images, uint16_t start_seq;
        // no location (AP_Mission::mavlink_int_to_mission_cmd / mission_cmd_to_mavlink_int).
        2000 => {
            out.param1 = p.param1.trunc().clamp(0.0, 255.0);
            out.param2 = p.param2;
            out.param3 = u16c(p.param3);
            out.param4 = u16c(p.param4);
            false
        }
        _ => return Err(MAV_MISSION_UNSUPPORTED),
    };
    if location {
        if p.x.unsigned_abs() > 900_000_000 {
            return Err(MAV_MISSION_INVALID_PARAM5_X);
        }
        if p.y.unsigned_abs() > 1_800_000_000 {
            return Err(MAV_MISSION_INVALID_PARAM6_Y);
        }
        if p.z.is_nan() || p.z.abs() >= 83000.0 {
            return Err(MAV_MISSION_INVALID_PARAM7);
        }
        out.x = p.x;
        out.y = p.y;
        // location.alt = packet.z * 100.0f (int32 cm); read back as alt / 100.0f.
        let cm = (p.z * 100.0) as i32;
        out.z = cm as f32 / 100.0;
        out.frame = match p.frame {
            MavFrame::MAV_FRAME_MISSION
            | MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT => MavFrame::MAV_FRAME_GLOBAL,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT => {
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            }
            MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT | MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT => {
                MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT
            }
            _ => return Err(MAV_MISSION_UNSUPPORTED_FRAME),
        };
    }
    Ok(out)
}

/// ArduPilot's rally storage (GCS_MAVLink/MissionItemProtocol_Rally.cpp): relative frames only,
/// altitude an int16 of metres, read back with frame GLOBAL_RELATIVE_ALT and nothing else.
#[allow(deprecated)]
fn ap_store_rally(p: &MISSION_ITEM_INT_DATA) -> Result<MISSION_ITEM_INT_DATA, MavMissionResult> {
    use MavMissionResult::*;
    if p.command != MavCmd::MAV_CMD_NAV_RALLY_POINT {
        return Err(MAV_MISSION_UNSUPPORTED);
    }
    if !matches!(
        p.frame,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    ) {
        return Err(MAV_MISSION_UNSUPPORTED_FRAME);
    }
    if p.z < i16::MIN as f32 || p.z > i16::MAX as f32 {
        return Err(MAV_MISSION_INVALID_PARAM7);
    }
    Ok(MISSION_ITEM_INT_DATA {
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x: p.x,
        y: p.y,
        z: (p.z as i16) as f32,
        seq: p.seq,
        command: p.command,
        target_system: 255,
        target_component: 190,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        current: 0,
        autocontinue: 0,
        mission_type: p.mission_type,
    })
}

/// An ardupilotmega-only message (MEMINFO, id 152, not in common) whose payload is
/// `FD C8 00 01`: a parser that does not know the message skips its marker, takes the 0xFD in
/// the payload for a MAVLink 2 frame of 200 bytes and waits for them.
fn fd_noise() -> MavMessage {
    MavMessage::MEMINFO(MEMINFO_DATA {
        brkval: 0xC8FD,
        freemem: 0x0100,
        freemem32: 0,
    })
}

/// Start the fake vehicle on 127.0.0.1:<ephemeral>; returns its `udpout:` (or `tcpout:`) URL
/// and state.
async fn fake_vehicle(cfg: FakeCfg) -> (String, Arc<Mutex<FakeState>>) {
    let state: Arc<Mutex<FakeState>> = Arc::default();
    let (url, conn_fut): (
        String,
        std::pin::Pin<Box<dyn std::future::Future<Output = _> + Send>>,
    ) = if cfg.tcp {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = l.local_addr().unwrap().port();
        let c = mavlink::TcpConfig::from_listener(l).unwrap();
        (
            format!("tcpout:127.0.0.1:{port}"),
            Box::pin(async move { c.connect_async::<MavMessage>().await.unwrap() }),
        )
    } else {
        let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = sock.local_addr().unwrap().port();
        let c = UdpConfig::from_socket(sock, UdpMode::Udpin).unwrap();
        (
            format!("udpout:127.0.0.1:{port}"),
            Box::pin(async move { c.connect_async::<MavMessage>().await.unwrap() }),
        )
    };
    let st = state.clone();
    tokio::spawn(async move {
        let mut conn = conn_fut.await;
        if let Some(k) = cfg.signing {
            conn.setup_signing(Some(mavlink::SigningConfig::new(k, 1, true, false)));
        }
        run_fake(Arc::new(conn), cfg, st).await
    });
    (url, state)
}

async fn run_fake(
    conn: Arc<mavlink::AsyncConnection<MavMessage>>,
    cfg: FakeCfg,
    st: Arc<Mutex<FakeState>>,
) {
    let me = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 0,
    };
    let intruder = MavHeader {
        system_id: 42,
        component_id: 1,
        sequence: 0,
    };
    let camera = MavHeader {
        system_id: 1,
        component_id: 100,
        sequence: 0,
    };
    let hb = |ap, t| {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: t,
            autopilot: ap,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        })
    };
    {
        let (conn, cfg) = (conn.clone(), cfg.clone());
        tokio::spawn(async move {
            loop {
                if cfg.camera || cfg.camera_only {
                    let cam = hb(
                        MavAutopilot::MAV_AUTOPILOT_INVALID,
                        MavType::MAV_TYPE_CAMERA,
                    );
                    let _ = conn.send(&camera, &cam).await;
                }
                if cfg.intruder {
                    let _ = conn
                        .send(
                            &intruder,
                            &hb(MavAutopilot::MAV_AUTOPILOT_PX4, MavType::MAV_TYPE_QUADROTOR),
                        )
                        .await;
                }
                if cfg.fd_noise {
                    let _ = conn.send(&me, &fd_noise()).await;
                }
                let ap = if cfg.ardupilot {
                    MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
                } else {
                    MavAutopilot::MAV_AUTOPILOT_PX4
                };
                let t = if cfg.plane {
                    MavType::MAV_TYPE_FIXED_WING
                } else {
                    MavType::MAV_TYPE_QUADROTOR
                };
                if !cfg.camera_only {
                    let _ = conn.send(&me, &hb(ap, t)).await;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        });
    }
    let start = Instant::now();
    let mut receiving: Option<(MavMissionType, u16, Vec<MISSION_ITEM_INT_DATA>)> = None;
    let mut stalled = false;
    let mut lost_accept = false;
    let ack = |r, mt| {
        MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: 255,
            target_component: 190,
            mavtype: r,
            mission_type: mt,
            opaque_id: 0,
        })
    };
    #[allow(deprecated)]
    let request = |seq: u16, legacy: bool, mt| {
        if legacy {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system: 255,
                target_component: 190,
                mission_type: mt,
            })
        } else {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 255,
                target_component: 190,
                mission_type: mt,
            })
        }
    };
    let ok = MavMissionResult::MAV_MISSION_ACCEPTED;
    let ap_model = cfg.ardupilot;
    let mut last_request_at: Option<Instant> = None;
    let mut burst = 0usize;
    while let Ok((h, msg)) = conn.recv().await {
        let mut reply = vec![];
        match msg {
            MavMessage::HEARTBEAT(_) if h.system_id == 255 => {
                st.lock().unwrap().gcs_heartbeats += 1
            }
            MavMessage::MISSION_COUNT(c) => {
                st.lock().unwrap().counts += 1;
                let mt = c.mission_type;
                if let Some(r) = cfg.nack {
                    reply.push(ack(r, mt));
                } else if cfg.max_items.is_some_and(|m| c.count > m) {
                    // MissionItemProtocol::handle_mission_count: NO_SPACE, then the text.
                    reply.push(ack(MavMissionResult::MAV_MISSION_NO_SPACE, mt));
                    let n = cfg.max_items.unwrap();
                    reply.push(MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                        severity: MavSeverity::MAV_SEVERITY_WARNING,
                        text: format!("Only {n} items are supported").as_str().into(),
                        id: 0,
                        chunk_seq: 0,
                    }));
                } else if start.elapsed() < cfg.no_space_for {
                    reply.push(ack(MavMissionResult::MAV_MISSION_NO_SPACE, mt));
                } else if c.count == 0 {
                    st.lock().unwrap().list(mt).clear();
                    reply.push(ack(ok, mt));
                } else {
                    receiving = Some((mt, c.count, vec![]));
                    reply.push(request(0, cfg.legacy, mt));
                }
            }
            #[allow(deprecated)]
            MavMessage::MISSION_ITEM(_) => st.lock().unwrap().float_items += 1,
            MavMessage::MISSION_ITEM_INT(i) => {
                match &mut receiving {
                    Some((mt, n, v)) if i.mission_type == *mt && i.seq as usize == v.len() => {
                        let mt = *mt;
                        let stored = if !ap_model {
                            Ok(i.clone())
                        } else if mt == MavMissionType::MAV_MISSION_TYPE_RALLY {
                            ap_store_rally(&i)
                        } else if mt == MavMissionType::MAV_MISSION_TYPE_MISSION {
                            ap_store(&i, cfg.plane)
                        } else {
                            Ok(i.clone())
                        };
                        match stored {
                            Err(r) => {
                                // The item is refused: error ack, the transfer ends.
                                st.lock().unwrap().item_nacks += 1;
                                reply.push(ack(r, mt));
                                receiving = None;
                            }
                            Ok(it) => {
                                v.push(it);
                                if cfg.stall_once_after == Some(v.len()) && !stalled {
                                    // The vehicle silently gives up mid-way (once).
                                    stalled = true;
                                    receiving = None;
                                } else if v.len() == *n as usize {
                                    let mut s = st.lock().unwrap();
                                    *s.list(mt) = std::mem::take(v);
                                    s.completed += 1;
                                    if cfg.ardupilot
                                        && mt == MavMissionType::MAV_MISSION_TYPE_MISSION
                                    {
                                        // ArduPilot replaces seq 0 with its own home.
                                        s.held[0].x = 401_000_000;
                                        s.held[0].y = -1_050_000_000;
                                    }
                                    receiving = None;
                                    let err = MavMissionResult::MAV_MISSION_ERROR;
                                    if cfg.late_error_instead_once && !lost_accept {
                                        lost_accept = true;
                                        reply.push(ack(err, mt));
                                    } else {
                                        reply.push(ack(ok, mt));
                                        if cfg.late_error_after_accept {
                                            reply.push(ack(err, mt));
                                        }
                                    }
                                } else {
                                    reply.push(request(v.len() as u16, cfg.legacy, mt));
                                }
                            }
                        }
                    }
                    Some((mt, _, _)) if cfg.ardupilot => {
                        // MissionItemProtocol::handle_mission_item: seq != request_i.
                        let mt = *mt;
                        st.lock().unwrap().item_nacks += 1;
                        reply.push(ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE, mt));
                    }
                    None if cfg.ardupilot => {
                        // GCS_MAVLINK::handle_mission_item: not receiving.
                        st.lock().unwrap().item_nacks += 1;
                        reply.push(ack(MavMissionResult::MAV_MISSION_ERROR, i.mission_type));
                    }
                    _ => {}
                }
                if cfg.intruder {
                    let mt = MavMissionType::MAV_MISSION_TYPE_MISSION;
                    let _ = conn.send(&intruder, &request(0, false, mt)).await;
                    let _ = conn
                        .send(&intruder, &ack(MavMissionResult::MAV_MISSION_DENIED, mt))
                        .await;
                }
            }
            MavMessage::MISSION_REQUEST_LIST(r) => {
                let real = st.lock().unwrap().list(r.mission_type).len() as u16;
                reply.push(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                    count: cfg.fake_count.unwrap_or(real),
                    target_system: 255,
                    target_component: 190,
                    mission_type: r.mission_type,
                    opaque_id: 0,
                }));
            }
            MavMessage::MISSION_REQUEST_INT(r) => {
                // Requests arriving within 2 ms of each other count as one burst (a window).
                let now = Instant::now();
                if last_request_at.is_some_and(|t| now - t < Duration::from_millis(2)) {
                    burst += 1;
                } else {
                    burst = 1;
                }
                last_request_at = Some(now);
                {
                    let mut s = st.lock().unwrap();
                    s.max_burst = s.max_burst.max(burst);
                }
                let it = st
                    .lock()
                    .unwrap()
                    .list(r.mission_type)
                    .get(r.seq as usize)
                    .cloned();
                match it {
                    Some(mut it) => {
                        if cfg.alter_download {
                            it.z += 1.0;
                        }
                        reply.push(MavMessage::MISSION_ITEM_INT(it));
                    }
                    None if cfg.ardupilot => {
                        reply.push(ack(MavMissionResult::MAV_MISSION_ERROR, r.mission_type))
                    }
                    None => {}
                }
            }
            MavMessage::MISSION_CLEAR_ALL(c) => {
                if !cfg.keep_on_clear {
                    let mut s = st.lock().unwrap();
                    let l = s.list(c.mission_type);
                    if cfg.ardupilot && c.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION {
                        // AP_Mission::clear keeps the home row.
                        l.truncate(1);
                    } else {
                        l.clear();
                    }
                }
                reply.push(ack(ok, c.mission_type));
            }
            _ => {}
        }
        for m in reply {
            if cfg.fd_noise {
                let _ = conn.send(&me, &fd_noise()).await;
            }
            let _ = conn.send(&me, &m).await;
        }
    }
}

fn held_as_mission(st: &Arc<Mutex<FakeState>>, fw: Firmware) -> Mission {
    let mut m = Mission::default();
    terraplan::link::proto::wire::wire_into_mission(
        &mut m,
        MissionKind::Mission,
        fw,
        &st.lock().unwrap().held,
    );
    m
}

#[tokio::test]
async fn ardupilot_legacy_requests_get_mission_item_int_and_home_at_seq0() {
    let (url, st) = fake_vehicle(FakeCfg {
        ardupilot: true,
        legacy: true,
        ..FakeCfg::default()
    })
    .await;
    let m = survey(30);
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("upload to ArduPilot-like vehicle");
    assert_eq!(r.vehicle.firmware, Firmware::ArduPilot);
    assert_eq!(r.verified, vec![(MissionKind::Mission, 30)]);
    let s = st.lock().unwrap();
    assert_eq!(s.float_items, 0, "never the float MISSION_ITEM");
    assert_eq!(s.held.len(), 31, "home row + 30 items");
    drop(s);
    let held = held_as_mission(&st, Firmware::ArduPilot);
    assert!(terraplan::link::verify::compare(
        MissionKind::Mission,
        Firmware::ArduPilot,
        &m.items,
        &held.items
    )
    .is_empty());
}

#[tokio::test]
async fn ardupilot_no_space_just_after_boot_is_retried_with_backoff() {
    let (url, st) = fake_vehicle(FakeCfg {
        ardupilot: true,
        legacy: true,
        no_space_for: Duration::from_millis(1200),
        ..FakeCfg::default()
    })
    .await;
    let m = survey(5);
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("upload after NO_SPACE window");
    assert!(st.lock().unwrap().counts >= 2);
    assert!(r.warnings.iter().any(|w| w.contains("NO_SPACE")));
}

#[tokio::test]
async fn a_nack_is_reported_with_its_result_and_exit_6() {
    for (nack, want) in [
        (MavMissionResult::MAV_MISSION_DENIED, TransferError::Denied),
        (
            MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
            TransferError::UnsupportedFrame,
        ),
        (
            MavMissionResult::MAV_MISSION_INVALID_PARAM7,
            TransferError::InvalidParam7,
        ),
    ] {
        let (url, st) = fake_vehicle(FakeCfg {
            nack: Some(nack),
            ..FakeCfg::default()
        })
        .await;
        let e = upload(&url, &opts(), &survey(5), &TransferOptions::default())
            .await
            .unwrap_err();
        assert_eq!(e.exit(), terraplan::error::Exit::VehicleRejected);
        match &e {
            LinkError::Transfer { error, holds, .. } => {
                assert_eq!(error, &want);
                assert!(holds.contains("previous mission"), "{holds}");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(st.lock().unwrap().completed, 0);
    }
}

#[tokio::test]
async fn other_systems_on_the_link_are_ignored() {
    let (url, _st) = fake_vehicle(FakeCfg {
        intruder: true,
        ..FakeCfg::default()
    })
    .await;
    let o = LinkOptions {
        target: Some(Address {
            system: 1,
            component: 1,
        }),
        ..opts()
    };
    let m = survey(20);
    let r = upload(&url, &o, &m, &TransferOptions::default())
        .await
        .expect("upload despite intruder");
    assert_eq!(r.vehicle.address.system, 1);
    assert_eq!(
        r.stats.items_sent, 20,
        "intruder requests were not answered"
    );
}

#[tokio::test]
async fn a_wrong_read_back_fails_verification_with_exit_8() {
    let (url, _st) = fake_vehicle(FakeCfg {
        alter_download: true,
        ..FakeCfg::default()
    })
    .await;
    let e = upload(&url, &opts(), &survey(4), &TransferOptions::default())
        .await
        .unwrap_err();
    assert_eq!(e.exit(), terraplan::error::Exit::VerifyFailed, "{e}");
    let LinkError::Verify { diffs, .. } = &e else {
        panic!("{e:?}")
    };
    assert_eq!(diffs.len(), 4);
    assert!(diffs[0].what.contains("altitude"), "{}", diffs[0]);
}

#[tokio::test]
async fn a_huge_download_count_is_refused() {
    let (url, _st) = fake_vehicle(FakeCfg {
        fake_count: Some(65535),
        ..FakeCfg::default()
    })
    .await;
    let mut link = connect(&url, &opts()).await.unwrap();
    let e = tlink::download(
        &mut link,
        &[MissionKind::Mission],
        Config::default(),
        &TransferOptions::default(),
        &mut |_, _, _| {},
    )
    .await
    .unwrap_err();
    assert!(
        matches!(
            e,
            LinkError::Transfer {
                error: TransferError::TooManyItems { count: 65535, .. },
                ..
            }
        ),
        "{e:?}"
    );
}

#[tokio::test]
async fn signed_link_round_trips_with_the_crates_signing_and_wrong_key_fails() {
    let key = [7u8; 32];
    let (url, st) = fake_vehicle(FakeCfg {
        signing: Some(key),
        ..FakeCfg::default()
    })
    .await;
    let good = LinkOptions {
        signing_key: Some(key),
        ..opts()
    };
    let m = survey(8);
    upload(&url, &good, &m, &TransferOptions::default())
        .await
        .expect("signed upload");
    assert_eq!(st.lock().unwrap().completed, 1);

    let (url, st) = fake_vehicle(FakeCfg {
        signing: Some(key),
        ..FakeCfg::default()
    })
    .await;
    let bad = LinkOptions {
        signing_key: Some([8u8; 32]),
        config: Config {
            timeout: Duration::from_millis(200),
            retries: 2,
            ..Config::default()
        },
        heartbeat_timeout: Duration::from_secs(2),
        ..opts()
    };
    let e = upload(
        &url,
        &bad,
        &m,
        &TransferOptions {
            restarts: 0,
            ..TransferOptions::default()
        },
    )
    .await
    .unwrap_err();
    assert_eq!(e.exit(), terraplan::error::Exit::Timeout, "{e}");
    assert_eq!(st.lock().unwrap().completed, 0);
    let _ = Step::Count;
}

#[test]
fn cli_parse_signing_key_accepts_hex_and_passphrase() {
    let k = terraplan::cli::link::parse_signing_key(&"ab".repeat(32)).unwrap();
    assert_eq!(k, [0xab; 32]);
    let p = terraplan::cli::link::parse_signing_key("correct horse").unwrap();
    assert_ne!(p, [0u8; 32]);
    assert!(terraplan::cli::link::parse_signing_key("").is_err());
    let _ = Path::new("");
}

#[tokio::test]
async fn fence_and_rally_lists_go_with_their_mission_type() {
    let (url, st) = fake_vehicle(FakeCfg::default()).await;
    let mut m = survey(6);
    m.fence = (0..4)
        .map(|i| {
            let mut f = MissionItem::nav(
                cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                frame::GLOBAL,
                40.24 + 0.02 * f64::from(i / 2),
                -105.62 + 0.02 * f64::from((i + 1) % 4 / 2),
                0.0,
            );
            f.params[0] = 4.0; // vertex count
            f
        })
        .collect();
    m.rally = vec![MissionItem::nav(
        cmd::NAV_RALLY_POINT,
        frame::GLOBAL_RELATIVE_ALT,
        40.251,
        -105.611,
        30.0,
    )];
    let r = upload(&url, &opts(), &m, &TransferOptions::default())
        .await
        .expect("upload all lists");
    assert_eq!(
        r.verified,
        vec![
            (MissionKind::Mission, 6),
            (MissionKind::Fence, 4),
            (MissionKind::Rally, 1)
        ]
    );
    {
        let s = st.lock().unwrap();
        assert_eq!((s.held.len(), s.fence.len(), s.rally.len()), (6, 4, 1));
        assert!(s
            .fence
            .iter()
            .all(|f| f.mission_type == MavMissionType::MAV_MISSION_TYPE_FENCE));
        assert!(s
            .rally
            .iter()
            .all(|f| f.mission_type == MavMissionType::MAV_MISSION_TYPE_RALLY));
    }
    let mut link = connect(&url, &opts()).await.unwrap();
    let got = tlink::download(
        &mut link,
        &[MissionKind::Mission, MissionKind::Fence, MissionKind::Rally],
        Config::default(),
        &TransferOptions::default(),
        &mut |_, _, _| {},
    )
    .await
    .unwrap();
    assert_eq!(
        (got.items.len(), got.fence.len(), got.rally.len()),
        (6, 4, 1)
    );
    tlink::clear(&mut link, &[MissionKind::Fence], Config::default())
        .await
        .unwrap();
    assert!(st.lock().unwrap().fence.is_empty());
    assert_eq!(
        st.lock().unwrap().held.len(),
        6,
        "clearing the fence keeps the mission"
    );
}

#[tokio::test]
async fn a_vehicle_giving_up_mid_way_triggers_a_bounded_restart() {
    let (url, st) = fake_vehicle(FakeCfg {
        stall_once_after: Some(7),
        ..FakeCfg::default()
    })
    .await;
    let o = LinkOptions {
        config: Config {
            timeout: Duration::from_millis(150),
            ..Config::default()
        },
        ..opts()
    };
    let m = survey(15);
    let r = upload(&url, &o, &m, &TransferOptions::default())
        .await
        .expect("upload after restart");
    // Restarted in place: the count re-sent after one timeout of silence.
    assert_eq!((r.restarts, r.stats.recounts), (0, 1));
    assert_eq!(st.lock().unwrap().completed, 1);
    assert_eq!(st.lock().unwrap().counts, 2);

    // With restarts disabled (`--link-restarts 0` sets both) the same stall is a timeout
    // (exit 7) naming the item.
    let (url, _st) = fake_vehicle(FakeCfg {
        stall_once_after: Some(7),
        ..FakeCfg::default()
    })
    .await;
    let o = LinkOptions {
        config: Config {
            recounts: 0,
            ..o.config
        },
        ..o
    };
    let e = upload(
        &url,
        &o,
        &m,
        &TransferOptions {
            restarts: 0,
            ..TransferOptions::default()
        },
    )
    .await
    .unwrap_err();
    assert!(
        matches!(
            &e,
            LinkError::Transfer {
                error: TransferError::Timeout {
                    step: Step::Item { seq: 6 },
                    ..
                },
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.exit(), terraplan::error::Exit::Timeout);
}

#[tokio::test]
async fn the_gcs_heartbeat_goes_out_at_1_hz() {
    let (url, st) = fake_vehicle(FakeCfg::default()).await;
    let _link = connect(&url, &opts()).await.unwrap();
    tokio::time::sleep(Duration::from_millis(3300)).await;
    let n = st.lock().unwrap().gcs_heartbeats;
    // t = 0, 1, 2, 3 s (the first may precede the vehicle learning our address)
    assert!((3..=6).contains(&n), "{n} heartbeats in 3.3 s");
}

/// The mission-file writer and reader (issue 4) round-trip a .plan: true only when the mission
/// read back has the same items (commands, frames, params within 1e-7, NaN for NaN).
fn mission_files_built(dir: &Path) -> bool {
    let p = dir.join("probe.plan");
    let m = survey(3);
    if let Err(e) = terraplan::mission::io::write_mission(&p, &m) {
        eprintln!("mission_files_built: writing {}: {e}", p.display());
        return false;
    }
    let back = match terraplan::mission::io::read_mission(&p) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("mission_files_built: reading {} back: {e}", p.display());
            return false;
        }
    };
    let same = |a: f64, b: f64| (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-7;
    back.items.len() == m.items.len()
        && back.items.iter().zip(&m.items).all(|(a, b)| {
            a.command == b.command
                && a.frame == b.frame
                && a.autocontinue == b.autocontinue
                && a.params.iter().zip(&b.params).all(|(&x, &y)| same(x, y))
        })
}

async fn run_cli(args: Vec<String>) -> std::process::Output {
    tokio::task::spawn_blocking(move || {
        run_with_deadline(
            Command::new(support::bin()).args(&args),
            Duration::from_secs(60),
        )
    })
    .await
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cli_exit_codes_for_rejection_and_verify_mismatch() {
    let dir = support::tempdir();
    assert!(
        mission_files_built(dir.path()),
        "a .plan does not round-trip through the mission writer and reader"
    );
    let file = dir.path().join("m.plan");
    terraplan::mission::io::write_mission(&file, &survey(5)).unwrap();
    let f = file.display().to_string();

    let (url, _) = fake_vehicle(FakeCfg {
        nack: Some(MavMissionResult::MAV_MISSION_DENIED),
        ..FakeCfg::default()
    })
    .await;
    let out = run_cli(vec!["upload".into(), f.clone(), "--url".into(), url]).await;
    assert_eq!(out.status.code(), Some(6), "{}", support::stderr(&out));
    assert!(support::stderr(&out).contains("MAV_MISSION_DENIED"));

    let (url, _) = fake_vehicle(FakeCfg {
        alter_download: true,
        ..FakeCfg::default()
    })
    .await;
    let out = run_cli(vec!["upload".into(), f.clone(), "--url".into(), url]).await;
    assert_eq!(out.status.code(), Some(8), "{}", support::stderr(&out));
    assert!(
        support::stdout(&out).is_empty(),
        "no success line on failure"
    );

    // a plan --out directory holding mission.plan is accepted too
    let outdir = dir.path().join("planned");
    std::fs::create_dir(&outdir).unwrap();
    std::fs::copy(&file, outdir.join("mission.plan")).unwrap();
    let (url, st) = fake_vehicle(FakeCfg::default()).await;
    let out = run_cli(vec![
        "upload".into(),
        outdir.display().to_string(),
        "--url".into(),
        url,
    ])
    .await;
    assert!(out.status.success(), "{}", support::stderr(&out));
    assert!(support::stdout(&out).starts_with("verified: 5 mission items"));
    assert_eq!(st.lock().unwrap().held.len(), 5);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cli_download_writes_what_mavsdk_holds() {
    let dir = support::tempdir();
    assert!(
        mission_files_built(dir.path()),
        "a .plan does not round-trip through the mission writer and reader"
    );
    let Some(peer) = MavsdkPeer::start("cli_download_writes") else {
        return;
    };
    let m = survey(12);
    upload(&peer.url(), &opts(), &m, &TransferOptions::default())
        .await
        .expect("upload");
    let out_file = dir.path().join("held.plan");
    let out = run_cli(vec![
        "download".into(),
        "--url".into(),
        peer.url(),
        "--out".into(),
        out_file.display().to_string(),
    ])
    .await;
    assert!(out.status.success(), "{}", support::stderr(&out));
    assert!(support::stdout(&out).starts_with("downloaded 12 mission items from system 1"));
    let back = terraplan::mission::io::read_mission(&out_file).unwrap();
    let diffs = terraplan::link::verify::compare(
        MissionKind::Mission,
        Firmware::Generic,
        &m.items,
        &back.items,
    );
    assert!(diffs.is_empty(), "{diffs:?}");
}

#[test]
fn plan_upload_goes_through_upload_after_plan() {
    use terraplan::cli::link::{upload_after_plan, UploadOpts};
    use terraplan::error::Exit;
    let m = survey(9);
    // without --upload nothing happens
    assert_eq!(
        upload_after_plan(&m, &UploadOpts::default()).unwrap(),
        Exit::Ok
    );
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let (url, st) = rt.block_on(fake_vehicle(FakeCfg::default()));
    let opts = UploadOpts {
        upload: Some(url),
        ..UploadOpts::default()
    };
    assert_eq!(upload_after_plan(&m, &opts).unwrap(), Exit::Ok);
    assert_eq!(st.lock().unwrap().held.len(), 9);
    let bad = UploadOpts {
        upload: Some("udpout:127.0.0.1".into()),
        ..UploadOpts::default()
    };
    assert_eq!(upload_after_plan(&m, &bad).unwrap_err().exit, Exit::Usage);
}

#[test]
fn an_invalid_mission_is_refused_before_any_network_traffic() {
    use terraplan::cli::link::{upload_after_plan, UploadOpts};
    let mut m = survey(3);
    m.items[2].params[4] = 123.0; // waypoint latitude out of range
                                  // a silent port: if we tried to connect we would wait for a heartbeat and exit 7
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let opts = UploadOpts {
        upload: Some(format!("udpout:{}", silent.local_addr().unwrap())),
        ..UploadOpts::default()
    };
    let f = upload_after_plan(&m, &opts).unwrap_err();
    assert_eq!(f.exit, terraplan::error::Exit::BadInput, "{f:?}");
    assert!(format!("{:#}", f.error).contains("latitude 123"), "{f:?}");
    let mut buf = [0u8; 16];
    silent.set_nonblocking(true).unwrap();
    assert!(silent.recv(&mut buf).is_err(), "nothing was sent");
}

// ------------------------------------------------------------------ serial

/// Two linked pseudo-terminals made by `socat` (a null-modem cable in software): bytes written
/// to one come out of the other, through the kernel's tty layer, as over a USB serial adapter.
struct PtyPair {
    child: Child,
    dir: tempfile::TempDir,
}

impl PtyPair {
    /// `None` (after a skip line) when socat is not installed, unless `TERRAPLAN_REQUIRE_PEERS=1`
    /// (set by `.ci/run`, which installs it).
    fn new(test: &str) -> Option<PtyPair> {
        let dir = support::tempdir();
        let spawned = Command::new("socat")
            .arg("-d")
            .arg(format!(
                "pty,raw,echo=0,link={}",
                dir.path().join("gcs").display()
            ))
            .arg(format!(
                "pty,raw,echo=0,link={}",
                dir.path().join("fc").display()
            ))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn();
        let child = match spawned {
            Ok(c) => c,
            Err(e) => {
                if std::env::var("TERRAPLAN_REQUIRE_PEERS").as_deref() == Ok("1") {
                    panic!("{test}: socat is required (TERRAPLAN_REQUIRE_PEERS=1): {e}");
                }
                eprintln!("SKIPPED {test}: socat not found ({e})");
                return None;
            }
        };
        let pair = PtyPair { child, dir };
        let deadline = Instant::now() + Duration::from_secs(10);
        while !(pair.end("gcs").exists() && pair.end("fc").exists()) {
            assert!(Instant::now() < deadline, "socat made no pty pair");
            std::thread::sleep(Duration::from_millis(20));
        }
        Some(pair)
    }

    fn end(&self, name: &str) -> std::path::PathBuf {
        self.dir.path().join(name)
    }
}

impl Drop for PtyPair {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Upload and verify over a serial line: MAVSDK's autopilot on one end of a pty pair (its own
/// serial code), terraplan on the other through the `serial:` address.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_over_a_serial_line_to_mavsdk() {
    let test = "upload_over_a_serial_line_to_mavsdk";
    let Some(pty) = PtyPair::new(test) else {
        return;
    };
    let conn = format!("serial://{}:57600", pty.end("fc").display());
    let Some(peer) = MavsdkPeer::start_with(test, &["--connection", &conn]) else {
        return;
    };
    let url = format!("serial:{}:57600", pty.end("gcs").display());
    upload_to_peer(&url, &peer, &survey(60)).await;
}

/// A serial device that is not there is an error naming it, with a non-zero exit code, and
/// nothing else happens.
#[test]
fn a_missing_serial_device_is_named_in_the_error() {
    let dir = support::tempdir();
    let mission = small_waypoints(dir.path());
    let device = dir.path().join("ttyUSB9");
    let url = format!("serial:{}:57600", device.display());
    let out = support::run(&["upload", mission.to_str().unwrap(), "--url", &url]);
    assert!(!out.status.success());
    let err = support::stderr(&out);
    assert!(
        err.contains("ttyUSB9") && err.contains("no serial device"),
        "{err}"
    );
    let bad = support::run(&[
        "upload",
        mission.to_str().unwrap(),
        "--url",
        "serial:/dev/x",
    ]);
    assert_eq!(bad.status.code(), Some(2), "{}", support::stderr(&bad));
    assert!(support::stderr(&bad).contains("serial:DEVICE:BAUD"));
}

/// A serial line with nothing answering on it (the far end of the pty pair is open, silent):
/// no heartbeat within the timeout, exit 7, and the error says to check the baud rate.
#[test]
fn a_silent_serial_line_asks_about_the_baud_rate() {
    let test = "a_silent_serial_line_asks_about_the_baud_rate";
    let Some(pty) = PtyPair::new(test) else {
        return;
    };
    let dir = support::tempdir();
    let mission = small_waypoints(dir.path());
    let url = format!("serial:{}:57600", pty.end("gcs").display());
    let out = run_with_deadline(
        Command::new(support::bin()).args([
            "upload",
            mission.to_str().unwrap(),
            "--url",
            &url,
            "--heartbeat-timeout",
            "1",
        ]),
        Duration::from_secs(30),
    );
    assert_eq!(out.status.code(), Some(7), "{}", support::stderr(&out));
    let err = support::stderr(&out);
    assert!(
        err.contains("no autopilot heartbeat") && err.contains("baud rate"),
        "{err}"
    );
}

// ------------------------------------------------------------------ ArduPilot as its source says

/// A fake ArduCopter that stores items as `AP_Mission` does (see `ap_store`).
fn ardupilot_store() -> FakeCfg {
    FakeCfg {
        ardupilot: true,
        legacy: true,
        ..FakeCfg::default()
    }
}

fn golden(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name)
        .display()
        .to_string()
}

/// Issue 18.1: what `terraplan plan` writes for a copter (the golden rmnp-seed7 outputs: a
/// takeoff, its waypoints and a NAV_LAND whose yaw is NaN) uploads and verifies, exit 0, on a
/// vehicle that stores it as ArduPilot does (NaN yaw of NAV_LAND read back as +1, dropped
/// params 0, centimetre altitudes), over UDP and TCP, from both file formats.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn planned_copter_missions_verify_on_a_vehicle_that_stores_like_ardupilot() {
    let dir = support::tempdir();
    if !mission_files_built(dir.path()) {
        return;
    }
    for (file, tcp) in [
        ("rmnp-seed7-mission.plan", false),
        ("rmnp-seed7-mission.plan", true),
        ("rmnp-seed7-mission.waypoints", false),
        ("rmnp-seed7-mission.waypoints", true),
    ] {
        let (url, st) = fake_vehicle(FakeCfg {
            tcp,
            ..ardupilot_store()
        })
        .await;
        let out = run_cli(vec![
            "upload".into(),
            golden(file),
            "--url".into(),
            url.clone(),
        ])
        .await;
        assert!(
            out.status.success(),
            "{file} over {url}: {}",
            support::stderr(&out)
        );
        // Every item of the planned file, however many the current planner writes.
        let n = terraplan::mission::io::read_mission(Path::new(&golden(file)))
            .unwrap()
            .items
            .len();
        assert!(n > 100, "{file}: a planned survey, not a stub ({n} items)");
        assert!(
            support::stdout(&out).starts_with(&format!("verified: {n} mission items")),
            "{}",
            support::stdout(&out)
        );
        let s = st.lock().unwrap();
        assert_eq!(s.item_nacks, 0, "ArduPilot refused nothing");
        let land = s.held.last().unwrap();
        assert_eq!(land.command, MavCmd::MAV_CMD_NAV_LAND);
        assert_eq!(land.param4, 1.0, "the vehicle holds yaw +1, not NaN");
    }
}

/// The fake's model really changes what it holds, and a vehicle that keeps something else than
/// ArduPilot would (here: 1 m higher) still fails verification.
#[tokio::test]
async fn the_ardupilot_model_is_not_a_pass_through_and_a_real_change_still_fails() {
    let (url, _st) = fake_vehicle(FakeCfg {
        alter_download: true,
        ..ardupilot_store()
    })
    .await;
    let mut m = survey(5);
    m.items[2].params[0] = 3.7; // hold 3.7 s: ArduCopter keeps 3
    let e = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .unwrap_err();
    assert!(matches!(e, LinkError::Verify { .. }), "{e}");
    assert_eq!(e.exit(), terraplan::error::Exit::VerifyFailed);

    let (url, st) = fake_vehicle(ardupilot_store()).await;
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("hold 3.7 s is held as 3 s, which ArduPilot flies");
    assert_eq!(r.verified, vec![(MissionKind::Mission, 5)]);
    assert_eq!(st.lock().unwrap().held[3].param1, 3.0);
}

/// What ArduPilot would refuse (NaN in a kept param) is refused before anything is sent.
#[tokio::test]
async fn what_ardupilot_would_refuse_is_refused_before_sending() {
    let (url, st) = fake_vehicle(ardupilot_store()).await;
    let mut m = survey(5);
    m.items[1].params[0] = f64::NAN; // NAV_WAYPOINT hold time: sanity_check_params refuses
    let e = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .unwrap_err();
    assert_eq!(e.exit(), terraplan::error::Exit::BadInput, "{e}");
    assert!(e.to_string().contains("param1"), "{e}");
    assert_eq!(st.lock().unwrap().counts, 0, "nothing was sent");
}

/// Rally points: ArduPilot keeps whole metres; the upload verifies.
#[tokio::test]
async fn rally_altitudes_in_whole_metres_verify() {
    let (url, st) = fake_vehicle(ardupilot_store()).await;
    let mut m = survey(3);
    let mut r = MissionItem::nav(
        cmd::NAV_RALLY_POINT,
        frame::GLOBAL_RELATIVE_ALT,
        40.2,
        -105.3,
        45.6,
    );
    r.autocontinue = false;
    m.rally = vec![r];
    let rep = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("rally at whole metres");
    assert!(rep.verified.contains(&(MissionKind::Rally, 1)));
    assert_eq!(st.lock().unwrap().rally[0].z, 45.0);
}

/// Issue 18.3: an error ack after the ACCEPTED (ArduPilot's answer to a late duplicate item)
/// is not a failure.
#[tokio::test]
async fn a_late_error_ack_after_accepted_is_not_a_failure() {
    let (url, _st) = fake_vehicle(FakeCfg {
        late_error_after_accept: true,
        ..ardupilot_store()
    })
    .await;
    let m = survey(20);
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("late error ack ignored");
    assert_eq!(r.verified, vec![(MissionKind::Mission, 20)]);
}

/// Issue 18.3: when the ACCEPTED is lost and only the error ack of a late duplicate arrives,
/// the read-back decides: the vehicle holds the mission, so it verifies (with a warning).
#[tokio::test]
async fn an_error_ack_instead_of_accepted_lets_the_read_back_decide() {
    let (url, _st) = fake_vehicle(FakeCfg {
        late_error_instead_once: true,
        ..ardupilot_store()
    })
    .await;
    let m = survey(20);
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("read-back decides");
    assert_eq!(r.verified, vec![(MissionKind::Mission, 20)]);
    assert!(
        r.warnings.iter().any(|w| w.contains("read-back")),
        "{:?}",
        r.warnings
    );
}

/// ... but an error ack that was a real refusal of the last item stays a failure (exit 6).
#[tokio::test]
async fn a_refused_last_item_is_still_a_failure() {
    let (url, _st) = fake_vehicle(ardupilot_store()).await;
    let mut m = survey(5);
    // A command the fake's ArduPilot does not support, last: it answers UNSUPPORTED to it.
    m.items[4].command = cmd::NAV_LOITER_TIME; // not in the fake's model
    m.items[4].params[3] = 0.0;
    let e = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .unwrap_err();
    assert_eq!(e.exit(), terraplan::error::Exit::VehicleRejected, "{e}");
}

/// Issue 18.5: a mission longer than the vehicle stores is refused at once (one count, no
/// retries), saying the limit.
#[tokio::test]
async fn a_mission_longer_than_the_vehicle_stores_is_refused_at_once() {
    let (url, st) = fake_vehicle(FakeCfg {
        max_items: Some(10),
        ..ardupilot_store()
    })
    .await;
    let m = survey(30);
    let e = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .unwrap_err();
    assert!(
        matches!(
            e,
            LinkError::Transfer {
                error: TransferError::TooLong { max: 10, .. },
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("at most 10 items"), "{e}");
    assert_eq!(st.lock().unwrap().counts, 1, "not retried");
    assert_eq!(e.exit(), terraplan::error::Exit::VehicleRejected);
}

/// Issue 18.2: ardupilotmega-only messages whose payload holds 0xFD (what an unknown-message
/// parser takes for a 200-byte frame) before every heartbeat and reply: download with a 3 s
/// heartbeat timeout works.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ardupilot_only_messages_with_0xfd_do_not_stall_the_link() {
    let dir = support::tempdir();
    if !mission_files_built(dir.path()) {
        return;
    }
    let (url, _st) = fake_vehicle(FakeCfg {
        fd_noise: true,
        ..ardupilot_store()
    })
    .await;
    let m = survey(20);
    tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &m, &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("upload through the noise");
    let out_file = dir.path().join("got.plan");
    let out = run_cli(vec![
        "download".into(),
        "--url".into(),
        url,
        "--heartbeat-timeout".into(),
        "3".into(),
        "--out".into(),
        out_file.display().to_string(),
    ])
    .await;
    assert!(out.status.success(), "{}", support::stderr(&out));
    let back = terraplan::mission::io::read_mission(&out_file).unwrap();
    assert_eq!(back.items.len(), 20);
}

/// The parser on a byte stream: an ardupilotmega message with 0xFD in its payload, a frame with
/// a bad CRC and an unknown message id, then a heartbeat. With the ardupilotmega dialect every
/// message is found in the bytes there are; with the common dialect alone the parser takes the
/// 0xFD in MEMINFO's payload for a 200-byte frame and needs more bytes than the stream holds
/// (the stall of issue 18.2).
#[test]
fn the_parser_resyncs_over_0xfd_payloads_bad_crcs_and_unknown_ids() {
    let h = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: 7,
    };
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    });
    let mut bytes = Vec::new();
    mavlink::write_v2_msg(&mut bytes, h, &fd_noise()).unwrap();
    let mut bad = Vec::new();
    mavlink::write_v2_msg(&mut bad, h, &hb).unwrap();
    let n = bad.len();
    bad[n - 1] ^= 0x5a; // CRC no longer matches
    bytes.extend_from_slice(&bad);
    // An unknown message id (0xABCDE) with a plausible frame.
    bytes.extend_from_slice(&[
        0xFD, 3, 0, 0, 9, 1, 1, 0xDE, 0xBC, 0x0A, 1, 2, 3, 0x11, 0x22,
    ]);
    mavlink::write_v2_msg(&mut bytes, h, &hb).unwrap();

    let mut r = mavlink::MavlinkReader::new(std::io::Cursor::new(bytes.clone()));
    let (_, m1) = r.read_any_message::<MavMessage>().expect("MEMINFO parses");
    assert!(matches!(m1, MavMessage::MEMINFO(_)), "{m1:?}");
    let (_, m2) = r
        .read_any_message::<MavMessage>()
        .expect("the heartbeat after the bad frames");
    assert!(matches!(m2, MavMessage::HEARTBEAT(_)), "{m2:?}");

    let mut r = mavlink::MavlinkReader::new(std::io::Cursor::new(bytes));
    let common = r.read_any_message::<mavlink::dialects::common::MavMessage>();
    assert!(
        common.is_err(),
        "with common only the heartbeat is stuck behind MEMINFO's 0xFD: {common:?}"
    );
}

/// Issue 14.3: a vehicle that acknowledges the clear but keeps its mission: `clear` fails with
/// exit 8, never "cleared"; a real clear still succeeds (ArduPilot keeps its home row).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clear_is_verified_by_reading_the_list_back() {
    for keep in [true, false] {
        let (url, _st) = fake_vehicle(FakeCfg {
            keep_on_clear: keep,
            ..ardupilot_store()
        })
        .await;
        tokio::time::timeout(
            Duration::from_secs(30),
            upload(&url, &opts(), &survey(5), &TransferOptions::default()),
        )
        .await
        .unwrap()
        .unwrap();
        let out = run_cli(vec!["clear".into(), "--url".into(), url]).await;
        if keep {
            assert_eq!(out.status.code(), Some(8), "{}", support::stderr(&out));
            assert!(support::stderr(&out).contains("still holds 5 items"));
            assert!(support::stdout(&out).is_empty());
        } else {
            assert!(out.status.success(), "{}", support::stderr(&out));
            assert!(support::stdout(&out).starts_with("cleared mission"));
        }
    }
}

/// Issue 14.8: a camera heartbeating first is not taken as the vehicle; with only the camera
/// there, the timeout names what it waited for and what it ignored.
#[tokio::test]
async fn a_camera_heartbeat_is_not_the_vehicle() {
    let (url, _st) = fake_vehicle(FakeCfg {
        camera: true,
        ..FakeCfg::default()
    })
    .await;
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &survey(5), &TransferOptions::default()),
    )
    .await
    .unwrap()
    .expect("the autopilot, not the camera");
    assert_eq!(
        r.vehicle.address,
        Address {
            system: 1,
            component: 1
        }
    );

    let (url, _st) = fake_vehicle(FakeCfg {
        camera_only: true,
        ..FakeCfg::default()
    })
    .await;
    let o = LinkOptions {
        heartbeat_timeout: Duration::from_millis(1500),
        ..opts()
    };
    let e = match connect(&url, &o).await {
        Ok(_) => panic!("the camera was taken for the vehicle"),
        Err(e) => e,
    };
    let text = e.to_string();
    assert!(text.contains("any autopilot"), "{text}");
    assert!(text.contains("component 100"), "{text}");
    assert!(text.contains("MAV_TYPE 30"), "{text}");
    assert_eq!(e.exit(), terraplan::error::Exit::Timeout);
}

/// Issue 14.5: numeric link flags are checked (exit 2, the flag named), never a panic.
#[test]
fn absurd_link_flags_are_usage_errors_not_panics() {
    for (flag, v) in [
        ("--heartbeat-timeout", "1e20"),
        ("--heartbeat-timeout", "inf"),
        ("--heartbeat-timeout", "NaN"),
        ("--heartbeat-timeout", "0"),
        ("--heartbeat-timeout", "-1"),
        ("--link-timeout-ms", "0"),
        ("--item-timeout-ms", "99999999999"),
        ("--link-retries", "4000000000"),
    ] {
        for cmd in ["upload", "download", "clear"] {
            let mut args = vec![cmd, "--url", "udpout:127.0.0.1:9", flag, v];
            if cmd == "upload" {
                args.insert(1, "missing.plan");
            }
            if cmd == "download" {
                args.extend(["--out", "x.plan"]);
            }
            let out = support::run(&args);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{cmd} {flag} {v}: {}",
                support::stderr(&out)
            );
            assert!(
                !support::stderr(&out).contains("panicked"),
                "{cmd} {flag} {v}"
            );
        }
    }
}

/// Issue 18.4: the read-back from ArduPilot keeps several requests in flight (the window itself
/// is checked deterministically in the sans-IO tests); end to end it reads back 60 items, the
/// requests of a window arriving together.
#[tokio::test]
async fn the_ardupilot_read_back_keeps_a_window_of_requests() {
    let (url, st) = fake_vehicle(ardupilot_store()).await;
    let r = tokio::time::timeout(
        Duration::from_secs(30),
        upload(&url, &opts(), &survey(60), &TransferOptions::default()),
    )
    .await
    .unwrap()
    .unwrap();
    assert_eq!(r.verified, vec![(MissionKind::Mission, 60)]);
    assert_eq!(st.lock().unwrap().held.len(), 61);
}

/// Issue 14.9: `download` parses ArduPilot-only commands (NAV_SCRIPT_TIME, 42702) and stores them
/// verbatim; an item whose latitude is INT32_MAX is refused with the item named (exit 6) and no
/// file is written (never `nan` in a file).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn download_stores_ardupilot_only_commands_and_refuses_unset_latitudes() {
    let dir = support::tempdir();
    if !mission_files_built(dir.path()) {
        return;
    }
    let (url, st) = fake_vehicle(ardupilot_store()).await;
    let m = survey(3);
    let mut wire = terraplan::link::proto::wire::mission_to_wire(
        &m,
        MissionKind::Mission,
        Firmware::ArduPilot,
        Address {
            system: 255,
            component: 190,
        },
    )
    .unwrap();
    wire[2].command = MavCmd::MAV_CMD_NAV_SCRIPT_TIME;
    wire[2].frame = MavFrame::MAV_FRAME_MISSION;
    wire[2].param1 = 7.0;
    st.lock().unwrap().held = wire.clone();
    let file = dir.path().join("got.plan");
    let out = run_cli(vec![
        "download".into(),
        "--url".into(),
        url,
        "--out".into(),
        file.display().to_string(),
    ])
    .await;
    assert!(out.status.success(), "{}", support::stderr(&out));
    let back = terraplan::mission::io::read_mission(&file).unwrap();
    assert_eq!(back.items[1].command, 42702);
    assert_eq!(back.items[1].params[0], 7.0);

    let (url, st) = fake_vehicle(ardupilot_store()).await;
    let mut bad = wire;
    bad[3].x = i32::MAX;
    st.lock().unwrap().held = bad;
    let file = dir.path().join("bad.plan");
    let out = run_cli(vec![
        "download".into(),
        "--url".into(),
        url,
        "--out".into(),
        file.display().to_string(),
    ])
    .await;
    assert_eq!(out.status.code(), Some(6), "{}", support::stderr(&out));
    assert!(
        support::stderr(&out).contains("mission item 3"),
        "{}",
        support::stderr(&out)
    );
    assert!(support::stderr(&out).contains("latitude"));
    assert!(!file.exists(), "nothing written");
}

/// Issue 14.9: a mission item whose command is outside the compiled dialect (the mavlink crate
/// refuses the whole message) is downloaded verbatim: pymavlink uploads it to MAVSDK's
/// MissionRawServer (which stores any number), `terraplan download` fetches it from MAVSDK
/// over UDP and writes command, frame, params 1-7 into .plan and .waypoints (checked by
/// serde_json and by pymavlink's own .waypoints loader); `check` skips it with a note.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn download_keeps_a_command_outside_the_dialect_verbatim() {
    use num_traits::FromPrimitive;
    const ODD: u16 = 45123;
    assert!(
        MavCmd::from_u16(ODD).is_none(),
        "{ODD} must be outside the dialect for this test"
    );
    let Some(peer) = MavsdkPeer::start("download_keeps_unknown_command") else {
        return;
    };
    let py = support::python_or_skip("download_keeps_unknown_command").unwrap();
    let dir = support::tempdir();
    let json = dir.path().join("items.json");
    let item = |command: u16, frame: u8, p: [f64; 4], x: i64, y: i64, z: f64| {
        serde_json::json!({"frame": frame, "command": command, "param1": p[0], "param2": p[1],
            "param3": p[2], "param4": p[3], "x": x, "y": y, "z": z, "autocontinue": 1})
    };
    let items = serde_json::json!([
        item(22, 3, [0.0; 4], 402_500_000, -1_056_100_000, 60.0),
        item(
            16,
            3,
            [0.0, 2.0, 0.0, 0.0],
            402_510_000,
            -1_056_110_000,
            80.0
        ),
        item(ODD, 2, [1.5, -2.25, 3.0, 4.0], 17, -5, 6.5),
        item(
            16,
            3,
            [0.0, 2.0, 0.0, 0.0],
            402_520_000,
            -1_056_120_000,
            90.0
        ),
    ]);
    std::fs::write(&json, items.to_string()).unwrap();
    let out = run_with_deadline(
        Command::new(&py)
            .arg(support::root().join("tests/peers/pymavlink_gcs.py"))
            .args(["--url", &peer.url(), "upload"])
            .arg(&json),
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "pymavlink upload: {}",
        support::stderr(&out)
    );
    let held = peer
        .received(Duration::from_secs(10))
        .expect("MAVSDK report");
    assert_eq!(held["items"][2]["command"], ODD, "MAVSDK holds it: {held}");

    let plan = dir.path().join("got.plan");
    let wpl = dir.path().join("got.waypoints");
    for f in [&plan, &wpl] {
        let out = run_cli(vec![
            "download".into(),
            "--url".into(),
            peer.url(),
            "--out".into(),
            f.display().to_string(),
        ])
        .await;
        assert!(out.status.success(), "{}", support::stderr(&out));
    }
    // .plan: the item as QGC stores it, read with serde_json.
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let odd = &v["mission"]["items"][2];
    assert_eq!(odd["command"], ODD, "{odd}");
    assert_eq!(odd["frame"], 2, "{odd}");
    let params: Vec<f64> = odd["params"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_f64().unwrap())
        .collect();
    assert_eq!(params, vec![1.5, -2.25, 3.0, 4.0, 17.0, -5.0, 6.5], "{odd}");
    // .waypoints: pymavlink's loader (seq 0 is the home row).
    let out = run_with_deadline(
        Command::new(&py)
            .arg(support::root().join("tests/peers/pymavlink_wp.py"))
            .arg(&wpl),
        Duration::from_secs(60),
    );
    assert!(out.status.success(), "{}", support::stdout(&out));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let row = v["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r[2] == ODD)
        .unwrap_or_else(|| panic!("no row with command {ODD}: {v}"));
    assert_eq!(row[1], 2);
    let nums: Vec<f64> = (5..12).map(|i| row[i].as_f64().unwrap()).collect();
    assert_eq!(nums, vec![1.5, -2.25, 3.0, 4.0, 17.0, -5.0, 6.5], "{row}");
    // convert keeps it both ways (.plan -> .waypoints -> .plan).
    let wpl2 = dir.path().join("conv.waypoints");
    let plan2 = dir.path().join("conv.plan");
    for (from, to) in [(&plan, &wpl2), (&wpl2, &plan2)] {
        let out = run_cli(vec![
            "convert".into(),
            from.display().to_string(),
            to.display().to_string(),
        ])
        .await;
        assert!(out.status.success(), "{}", support::stderr(&out));
    }
    let back = terraplan::mission::io::read_mission(&plan2).unwrap();
    assert_eq!(back.items[2].command, ODD);
    assert_eq!(back.items[2].frame, 2);
    assert_eq!(
        back.items[2].params,
        [1.5, -2.25, 3.0, 4.0, 17.0, -5.0, 6.5]
    );
    // check: the rest is checked, the odd item skipped with a note naming it.
    for f in [&plan, &wpl] {
        let out = run_cli(vec![
            "check".into(),
            f.display().to_string(),
            "--dem".into(),
            support::root()
                .join("dem/rmnp-dem.tif")
                .display()
                .to_string(),
            "--clearance".into(),
            "10".into(),
        ])
        .await;
        let all = format!("{}{}", support::stdout(&out), support::stderr(&out));
        assert!(
            all.contains(&format!("{ODD}")) && all.contains("not checked"),
            "{}: {all}",
            f.display()
        );
    }
}
