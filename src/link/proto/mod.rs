//! Sans-IO mission protocol state machines (no tokio, no `Instant::now()` in here).
