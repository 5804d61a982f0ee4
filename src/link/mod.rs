//! MAVLink mission transfer: a sans-IO protocol core ([`proto`]) and a tokio driver (issue 5).

pub mod proto;
