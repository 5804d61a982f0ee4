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
    use std::sync::atomic::Ordering::Relaxed;
    let front = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
    let back = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
    back.connect(("127.0.0.1", upstream)).await.unwrap();
    let port = front.local_addr().unwrap().port();
    let client: Arc<Mutex<Option<SocketAddr>>> = Arc::default();
    let rng = Arc::new(Mutex::new(rand_pcg::Pcg64::seed_from_u64(seed)));
    // The plan for one datagram: how many copies, each with its delay.
    let plan = {
        let rng = rng.clone();
        move || -> Vec<Duration> {
            let mut r = rng.lock().unwrap();
            stats.seen.fetch_add(1, Relaxed);
            if r.random_bool(imp.drop) {
                stats.dropped.fetch_add(1, Relaxed);
                return vec![];
            }
            let n = if r.random_bool(imp.dup) {
                stats.duplicated.fetch_add(1, Relaxed);
                2
            } else {
                1
            };
            (0..n)
                .map(|_| Duration::from_millis(r.random_range(0..=imp.max_delay_ms)))
                .collect()
        }
    };
    {
        let (front, back, client, plan) =
            (front.clone(), back.clone(), client.clone(), plan.clone());
        tokio::spawn(async move {
            let mut buf = vec![0u8; 2048];
            while let Ok((n, from)) = front.recv_from(&mut buf).await {
                *client.lock().unwrap() = Some(from);
                for d in plan() {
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
            for d in plan() {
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
