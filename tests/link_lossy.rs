//! The seeded lossy UDP proxy shared by the link tests (tests/link_transfer.rs) and the
//! loss campaign (`cargo bench --bench link -- lossy`, which includes this file by path).
//!
//! Clients send to its port, it forwards to `upstream`, and the answers go back to the last
//! client address. Each datagram, in each direction, is dropped with probability `drop`,
//! otherwise sent once or (probability `dup`) twice, each copy after its own delay drawn
//! uniformly from 0..=`max_delay_ms` (so datagrams overtake each other: reordering). All draws
//! come from one PCG stream seeded with `seed`; which datagram gets which draw depends on
//! arrival order, so two runs with one seed see the same impairment sequence, not necessarily
//! on the same messages.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rand::{Rng, SeedableRng};

/// Per-direction impairments of the proxy.
#[derive(Clone, Copy, Debug)]
pub struct Impair {
    /// Probability that a datagram is dropped.
    pub drop: f64,
    /// Probability that a forwarded datagram is sent twice.
    pub dup: f64,
    /// Largest delay of a copy, ms (uniform from 0).
    pub max_delay_ms: u64,
}

/// Datagram counters of a proxy (both directions).
#[derive(Debug, Default)]
pub struct ProxyStats {
    /// Datagrams received.
    pub seen: std::sync::atomic::AtomicU64,
    /// Datagrams dropped.
    pub dropped: std::sync::atomic::AtomicU64,
    /// Extra copies sent.
    pub duplicated: std::sync::atomic::AtomicU64,
}

/// Start a proxy to `127.0.0.1:upstream`; returns its port. Runs until the runtime stops.
pub async fn lossy_proxy(upstream: u16, seed: u64, imp: Impair) -> u16 {
    lossy_proxy_counted(upstream, seed, imp, Arc::default()).await
}

/// [`lossy_proxy`], counting into `stats`.
pub async fn lossy_proxy_counted(
    upstream: u16,
    seed: u64,
    imp: Impair,
    stats: Arc<ProxyStats>,
) -> u16 {
    lossy_proxy_traced(upstream, seed, imp, stats, None).await
}

/// A trace of the proxy's decisions, one line per datagram (see [`describe`]).
pub type Trace = Arc<Mutex<Vec<String>>>;

/// A short description of a MAVLink 2 datagram's mission-protocol content: message name and
/// its sequence / count / result field (other messages by id), for the loss campaign's traces.
pub fn describe(d: &[u8]) -> String {
    if d.len() < 10 || d[0] != 0xFD {
        return format!("non-v2 {} bytes", d.len());
    }
    let len = d[1] as usize;
    let id = u32::from(d[7]) | u32::from(d[8]) << 8 | u32::from(d[9]) << 16;
    let payload = &d[10..(10 + len).min(d.len())];
    // MAVLink 2 trims trailing zero bytes of the payload: read missing bytes as 0.
    let b = |i: usize| payload.get(i).copied().unwrap_or(0);
    let u16at = |i: usize| u16::from(b(i)) | u16::from(b(i + 1)) << 8;
    let sys = d[5];
    match id {
        0 => format!("HEARTBEAT from {sys}"),
        44 => format!("MISSION_COUNT {} from {sys}", u16at(0)),
        47 => format!("MISSION_ACK result {} from {sys}", b(2)),
        51 => format!("MISSION_REQUEST_INT {} from {sys}", u16at(0)),
        40 => format!("MISSION_REQUEST {} from {sys}", u16at(0)),
        43 => format!("MISSION_REQUEST_LIST from {sys}"),
        73 => format!("MISSION_ITEM_INT {} from {sys}", u16at(28)),
        _ => format!("msg {id} from {sys}"),
    }
}

/// [`lossy_proxy_counted`], appending one line per datagram to `trace` when given:
/// milliseconds since the proxy started, direction (`>` towards upstream), content, fate.
pub async fn lossy_proxy_traced(
    upstream: u16,
    seed: u64,
    imp: Impair,
    stats: Arc<ProxyStats>,
    trace: Option<Trace>,
) -> u16 {
    use std::sync::atomic::Ordering::Relaxed;
    let front = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let back = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
    back.connect(("127.0.0.1", upstream)).await.unwrap();
    let port = front.local_addr().unwrap().port();
    let client: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
    let rng = Arc::new(Mutex::new(rand_pcg::Pcg64::seed_from_u64(seed)));
    let t0 = std::time::Instant::now();
    // The plan for one datagram: how many copies, each with its delay.
    let plan = {
        let rng = rng.clone();
        move |dir: char, data: &[u8]| -> Vec<Duration> {
            let mut r = rng.lock().unwrap();
            stats.seen.fetch_add(1, Relaxed);
            let copies: Vec<Duration> = if r.random_bool(imp.drop) {
                stats.dropped.fetch_add(1, Relaxed);
                vec![]
            } else {
                let n = if r.random_bool(imp.dup) {
                    stats.duplicated.fetch_add(1, Relaxed);
                    2
                } else {
                    1
                };
                (0..n)
                    .map(|_| Duration::from_millis(r.random_range(0..=imp.max_delay_ms)))
                    .collect()
            };
            if let Some(t) = &trace {
                let fate = match copies.len() {
                    0 => "DROPPED".to_string(),
                    1 => format!("+{}ms", copies[0].as_millis()),
                    _ => format!("x2 +{}/+{}ms", copies[0].as_millis(), copies[1].as_millis()),
                };
                t.lock().unwrap().push(format!(
                    "{:8.3} {dir} {} {fate}",
                    t0.elapsed().as_secs_f64(),
                    describe(data)
                ));
            }
            copies
        }
    };
    {
        let (front, back, client, plan) =
            (front.clone(), back.clone(), client.clone(), plan.clone());
        tokio::spawn(async move {
            let mut buf = vec![0u8; 2048];
            while let Ok((n, from)) = front.recv_from(&mut buf).await {
                *client.lock().unwrap() = Some(from);
                for d in plan('>', &buf[..n]) {
                    let (back, data) = (back.clone(), buf[..n].to_vec());
                    tokio::spawn(async move {
                        tokio::time::sleep(d).await;
                        let _ = back.send(&data).await;
                    });
                }
            }
        });
    }
    tokio::spawn(async move {
        let mut buf = vec![0u8; 2048];
        while let Ok(n) = back.recv(&mut buf).await {
            let Some(to) = *client.lock().unwrap() else {
                continue;
            };
            for d in plan('<', &buf[..n]) {
                let (front, data) = (front.clone(), buf[..n].to_vec());
                tokio::spawn(async move {
                    tokio::time::sleep(d).await;
                    let _ = front.send_to(&data, to).await;
                });
            }
        }
    });
    port
}
