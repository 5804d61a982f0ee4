//! `upload`: send a mission to a vehicle and verify it by reading it back. A thin wrap of
//! [`crate::link::upload_and_verify`] on a current-thread tokio runtime (the link layer owns
//! the protocol; this owns nothing but the runtime and the connection's lifetime).

use super::AppError;
use crate::error::Exit;
use crate::link::driver::{Link, LinkOptions};
use crate::link::url::LinkUrl;
use crate::link::{self, LinkError, TransferOptions};
use crate::mission::Mission;

/// Where and how to upload.
#[derive(Debug, Clone)]
pub struct UploadConfig {
    /// The connection.
    pub url: LinkUrl,
    /// Connection options (target, heartbeat timeout, signing, protocol timeouts).
    pub link: LinkOptions,
    /// Whole-transfer restarts.
    pub transfer: TransferOptions,
}

/// Upload `mission` and verify it; `progress(phase, done, total)` follows the transfer. The
/// error's exit code is the link's (6 rejected, 7 timeout, 8 verification failed, ...).
pub fn upload_mission(
    mission: &Mission,
    cfg: &UploadConfig,
    progress: &mut dyn FnMut(&str, usize, usize),
) -> Result<link::UploadReport, AppError> {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| AppError::new(Exit::Internal, anyhow::anyhow!("tokio runtime: {e}")))?;
    rt.block_on(async {
        let mut link = Link::connect(&cfg.url, &cfg.link).await?;
        link::upload_and_verify(&mut link, mission, &cfg.transfer, cfg.link.config, progress).await
    })
    .map_err(|e: LinkError| AppError::new(e.exit(), e))
}

/// One vehicle's upload in [`upload_fleet`].
pub struct FleetJob<'a> {
    /// What to call it in messages (`sortie 2 -> udpout:...`).
    pub label: String,
    /// The mission to send.
    pub mission: &'a Mission,
    /// Where and how.
    pub cfg: UploadConfig,
}

/// Upload and verify every job at once (one thread and connection each); the results are in
/// the jobs' order, one per vehicle, so a failure on one link never hides the others.
pub fn upload_fleet(jobs: &[FleetJob]) -> Vec<Result<link::UploadReport, AppError>> {
    std::thread::scope(|s| {
        let handles: Vec<_> = jobs
            .iter()
            .map(|j| s.spawn(move || upload_mission(j.mission, &j.cfg, &mut |_, _, _| {})))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(AppError::new(
                        Exit::Internal,
                        anyhow::anyhow!("an upload thread panicked"),
                    ))
                })
            })
            .collect()
    })
}
