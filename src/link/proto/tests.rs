//! Unit tests of the sans-IO machines with a virtual clock: every timeout and retry path, the
//! MAV_MISSION_RESULT mapping, the wire conversions, and a property test over a seeded lossy
//! in-memory link to a simulated vehicle.

use std::collections::HashSet;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::*;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

use super::clear::Clear;
use super::download::Download;
use super::upload::Upload;
use super::wire::{self, deg_to_e7, e7_to_deg};
use super::*;
use crate::mission::{cmd, frame, Firmware, GeoPoint, Mission, MissionItem};

const VEHICLE: Address = Address {
    system: 1,
    component: 1,
};
const OTHER: Address = Address {
    system: 42,
    component: 1,
};
const T0: Time = Duration::ZERO;

fn mission(n: usize) -> Mission {
    Mission {
        items: (0..n)
            .map(|i| {
                MissionItem::nav(
                    cmd::NAV_WAYPOINT,
                    frame::GLOBAL_RELATIVE_ALT,
                    47.0 + i as f64 * 1e-4,
                    8.0 - i as f64 * 1e-4,
                    100.0 + i as f64,
                )
            })
            .collect(),
        ..Mission::default()
    }
}

fn items(n: usize) -> Vec<MISSION_ITEM_INT_DATA> {
    wire::mission_to_wire(&mission(n), MissionKind::Mission, Firmware::Px4, VEHICLE).unwrap()
}

fn drain<T: Transfer>(t: &mut T) -> Vec<MavMessage> {
    std::iter::from_fn(|| t.poll_transmit()).collect()
}

/// Proptest cases: `PROPTEST_CASES` when set (to run longer), else `default` (kept small for
/// CI). `ProptestConfig::with_cases` alone would ignore the variable.
fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn raws(v: &[MISSION_ITEM_INT_DATA]) -> Vec<wire::RawItem> {
    v.iter().map(wire::ToRaw::raw).collect()
}

fn req(seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: 255,
        target_component: 190,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

#[allow(deprecated)]
fn legacy_req(seq: u16) -> MavMessage {
    MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
        seq,
        target_system: 255,
        target_component: 190,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    })
}

fn ack(r: MavMissionResult) -> MavMessage {
    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 255,
        target_component: 190,
        mavtype: r,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    })
}

fn count(n: u16) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 255,
        target_component: 190,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    })
}

fn item_seqs(msgs: &[MavMessage]) -> Vec<u16> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ITEM_INT(i) => Some(i.seq),
            _ => None,
        })
        .collect()
}

fn ms(n: u64) -> Duration {
    Duration::from_millis(n)
}

// ---------------------------------------------------------------- upload

#[test]
fn upload_answers_each_request_once_and_finishes_on_ack() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    let first = drain(&mut u);
    assert!(matches!(first.as_slice(), [MavMessage::MISSION_COUNT(c)] if c.count == 3));
    assert_eq!(u.poll_timeout(), Some(DEFAULT_TIMEOUT));
    for s in 0..3 {
        u.handle_message(ms(10 * s as u64), VEHICLE, &req(s));
        assert_eq!(item_seqs(&drain(&mut u)), vec![s]);
    }
    assert!(u.poll_result().is_none());
    u.handle_message(
        ms(40),
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_ACCEPTED),
    );
    assert_eq!(u.poll_result(), Some(Ok(())));
    assert_eq!(u.stats().items_sent, 3, "one item message per item");
    assert_eq!(u.poll_timeout(), None);
}

#[test]
fn upload_answers_legacy_mission_request_with_mission_item_int() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(2),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &legacy_req(0));
    let out = drain(&mut u);
    assert!(matches!(out.as_slice(), [MavMessage::MISSION_ITEM_INT(i)] if i.seq == 0));
}

#[test]
fn upload_items_carry_rounded_coordinates_and_one_current_item() {
    let out = items(3);
    assert_eq!(out[0].current, 1);
    assert!(out[1..].iter().all(|i| i.current == 0));
    assert_eq!(out[1].x, 470001000);
    assert_eq!(out[1].y, 79999000);
}

#[test]
fn upload_resends_count_until_retries_exhausted() {
    let cfg = Config::default();
    let mut u = Upload::new(T0, VEHICLE, MissionKind::Mission, items(3), cfg);
    let mut counts = drain(&mut u).len();
    let mut now = T0;
    while u.poll_result().is_none() {
        now += cfg.timeout.mul_f64(1.1);
        u.handle_timeout(now);
        counts += drain(&mut u).len();
        assert!(now < Duration::from_secs(60), "never gave up");
    }
    assert_eq!(counts, 1 + MAX_RETRIES as usize);
    // (poll_result was consumed by the loop; check the stats instead)
    assert_eq!(u.stats().counts_sent, 1 + MAX_RETRIES as usize);
}

#[test]
fn upload_count_timeout_reports_count_step() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(1),
        Config::default(),
    );
    let mut now = T0;
    let r = loop {
        now += ms(2000);
        u.handle_timeout(now);
        if let Some(r) = u.poll_result() {
            break r;
        }
    };
    assert_eq!(
        r,
        Err(TransferError::Timeout {
            step: Step::Count,
            retries: MAX_RETRIES
        })
    );
}

#[test]
fn upload_recounts_when_the_vehicle_goes_silent_then_gives_up() {
    // MAVSDK abandons an upload silently after 5 requests for one item: silence mid-transfer
    // re-sends MISSION_COUNT (never an item unprompted), one per timeout, until `retries`
    // silent timeouts in a row.
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(0));
    drain(&mut u);
    let mut now = T0;
    let mut sent = Vec::new();
    let r = loop {
        now += DEFAULT_TIMEOUT.mul_f64(1.1);
        u.handle_timeout(now);
        sent.extend(drain(&mut u));
        if let Some(r) = u.poll_result() {
            break r;
        }
    };
    assert_eq!(sent.len(), MAX_RETRIES as usize);
    assert!(
        sent.iter()
            .all(|m| matches!(m, MavMessage::MISSION_COUNT(c) if c.count == 3)),
        "only counts are re-sent: {sent:?}"
    );
    assert_eq!(
        r,
        Err(TransferError::Timeout {
            step: Step::Count,
            retries: MAX_RETRIES
        })
    );
    assert_eq!(u.stats().recounts, 1);
}

#[test]
fn upload_restarted_by_the_vehicle_after_a_recount_completes() {
    // The vehicle gives up at item 1, we re-send the count, it starts over from 0.
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(ms(10), VEHICLE, &req(0));
    u.handle_message(ms(20), VEHICLE, &req(1));
    drain(&mut u);
    u.handle_timeout(ms(1600));
    let out = drain(&mut u);
    assert!(
        matches!(&out[..], [MavMessage::MISSION_COUNT(_)]),
        "{out:?}"
    );
    // Busy PX4: MAV_MISSION_ERROR to the re-sent count is not the end.
    u.handle_message(ms(1610), VEHICLE, &ack(MavMissionResult::MAV_MISSION_ERROR));
    assert_eq!(u.poll_result(), None);
    for (t, s) in [(1620, 0), (1630, 1), (1640, 2)] {
        u.handle_message(ms(t), VEHICLE, &req(s));
        let out = drain(&mut u);
        assert!(
            matches!(&out[..], [MavMessage::MISSION_ITEM_INT(i)] if i.seq == s),
            "{out:?}"
        );
    }
    u.handle_message(
        ms(1650),
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_ACCEPTED),
    );
    assert_eq!(u.poll_result(), Some(Ok(())));
}

#[test]
fn upload_recount_bounded_by_patience_and_recounts() {
    for cfg in [
        Config {
            recounts: 0,
            ..Config::default()
        },
        Config {
            patience: Duration::ZERO,
            ..Config::default()
        },
    ] {
        // 0 items of patience: patience_for(3) is 1.5 s, so start the silence after it.
        let mut u = Upload::new(T0, VEHICLE, MissionKind::Mission, items(3), cfg);
        drain(&mut u);
        u.handle_message(ms(1), VEHICLE, &req(0));
        u.handle_message(ms(1600), VEHICLE, &req(1));
        drain(&mut u);
        let mut now = ms(1600);
        let r = loop {
            now += DEFAULT_TIMEOUT.mul_f64(1.1);
            u.handle_timeout(now);
            assert!(drain(&mut u).is_empty(), "no recount past the bound");
            if let Some(r) = u.poll_result() {
                break r;
            }
        };
        assert!(
            matches!(
                r,
                Err(TransferError::Timeout {
                    step: Step::Item { seq: 1 },
                    ..
                })
            ),
            "{r:?}"
        );
        assert_eq!(u.stats().recounts, 0);
    }
}

#[test]
fn upload_waits_for_rerequest_without_recounts_then_gives_up() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config {
            recounts: 0,
            ..Config::default()
        },
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(0));
    drain(&mut u);
    assert_eq!(u.poll_timeout(), Some(DEFAULT_TIMEOUT));
    let mut now = T0;
    let mut sent = 0;
    let r = loop {
        now += DEFAULT_TIMEOUT.mul_f64(1.1);
        u.handle_timeout(now);
        sent += drain(&mut u).len();
        if let Some(r) = u.poll_result() {
            break r;
        }
    };
    assert_eq!(sent, 0, "no unprompted sends while items flow");
    assert_eq!(
        r,
        Err(TransferError::Timeout {
            step: Step::Item { seq: 0 },
            retries: MAX_RETRIES
        })
    );
    assert_eq!(u.stats().timeouts, 1 + MAX_RETRIES as usize);
}

#[test]
fn upload_resends_item_on_rerequest_but_gives_up_after_retries() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(0));
    u.handle_message(T0, VEHICLE, &req(1));
    assert_eq!(item_seqs(&drain(&mut u)), vec![0, 1]);
    let limit = Config::default().item_retries();
    assert_eq!(limit, MAX_RETRIES * super::ITEM_RETRY_FACTOR);
    for k in 0..limit {
        u.handle_message(ms(k as u64), VEHICLE, &req(1));
        assert_eq!(item_seqs(&drain(&mut u)), vec![1]);
    }
    assert_eq!(u.stats().resends, limit as usize);
    u.handle_message(ms(99), VEHICLE, &req(1));
    assert!(matches!(
        u.poll_result(),
        Some(Err(TransferError::Timeout {
            step: Step::Item { seq: 1 },
            ..
        }))
    ));
}

#[test]
fn upload_rerequest_progress_resets_retries() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(0));
    for _ in 0..MAX_RETRIES {
        u.handle_message(T0, VEHICLE, &req(0));
    }
    u.handle_message(T0, VEHICLE, &req(1));
    for _ in 0..MAX_RETRIES {
        u.handle_message(T0, VEHICLE, &req(1));
    }
    assert!(u.poll_result().is_none());
}

#[test]
fn upload_ignores_out_of_range_future_foreign_and_other_type_requests() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(2)); // future
    u.handle_message(T0, VEHICLE, &req(3)); // out of range
    u.handle_message(T0, OTHER, &req(0)); // another system
    u.handle_message(
        T0,
        VEHICLE,
        &MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq: 0,
            target_system: 255,
            target_component: 190,
            mission_type: MavMissionType::MAV_MISSION_TYPE_FENCE,
        }),
    );
    u.handle_message(T0, OTHER, &ack(MavMissionResult::MAV_MISSION_DENIED));
    assert!(drain(&mut u).is_empty());
    assert!(u.poll_result().is_none());
    assert_eq!(u.stats().ignored, 5);
}

#[test]
fn upload_treats_early_accepted_ack_as_protocol_error() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(0));
    u.handle_message(T0, VEHICLE, &ack(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert!(matches!(
        u.poll_result(),
        Some(Err(TransferError::Protocol { .. }))
    ));
}

#[test]
fn upload_maps_every_mission_result_to_its_own_error() {
    let mut seen = HashSet::new();
    for n in 1..=15u32 {
        let r: MavMissionResult = num_traits::FromPrimitive::from_u32(n).unwrap();
        let mut u = Upload::new(
            T0,
            VEHICLE,
            MissionKind::Mission,
            items(2),
            Config::default(),
        );
        drain(&mut u);
        u.handle_message(T0, VEHICLE, &ack(r));
        if r == MavMissionResult::MAV_MISSION_NO_SPACE {
            // NO_SPACE first waits briefly for ArduPilot's "Only N items" text.
            assert_eq!(u.poll_result(), None);
            u.handle_timeout(u.poll_timeout().unwrap());
        }
        let e = u.poll_result().unwrap().unwrap_err();
        assert!(e.is_rejection(), "{e:?}");
        assert_eq!(TransferError::from_result(r), Some(e.clone()));
        seen.insert(format!("{e:?}"));
    }
    assert_eq!(seen.len(), 15);
    assert_eq!(
        TransferError::from_result(MavMissionResult::MAV_MISSION_ACCEPTED),
        None
    );
}

#[test]
fn upload_invalid_sequence_ack_mid_transfer_is_only_a_warning() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(2),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(0));
    u.handle_message(
        T0,
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE),
    );
    assert!(u.poll_result().is_none());
    assert_eq!(u.warnings().len(), 1);
    u.handle_message(T0, VEHICLE, &req(1));
    u.handle_message(T0, VEHICLE, &ack(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert_eq!(u.poll_result(), Some(Ok(())));
}

#[test]
fn upload_missing_final_ack_times_out_at_ack_step() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(1),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(T0, VEHICLE, &req(0));
    drain(&mut u);
    assert_eq!(u.poll_timeout(), Some(DEFAULT_TIMEOUT));
    let mut now = T0;
    let r = loop {
        now += ms(1600);
        u.handle_timeout(now);
        assert!(drain(&mut u).is_empty());
        if let Some(r) = u.poll_result() {
            break r;
        }
    };
    assert!(matches!(
        r,
        Err(TransferError::Timeout {
            step: Step::Ack,
            ..
        })
    ));
}

#[test]
fn upload_spurious_timeout_is_a_no_op() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(1),
        Config::default(),
    );
    drain(&mut u);
    u.handle_timeout(ms(1));
    u.handle_timeout(ms(1499));
    assert!(drain(&mut u).is_empty());
    assert_eq!(u.stats().timeouts, 0);
}

#[test]
fn upload_of_empty_list_completes_on_ack() {
    let mut u = Upload::new(T0, VEHICLE, MissionKind::Mission, vec![], Config::default());
    assert!(matches!(drain(&mut u).as_slice(), [MavMessage::MISSION_COUNT(c)] if c.count == 0));
    u.handle_message(T0, VEHICLE, &ack(MavMissionResult::MAV_MISSION_ACCEPTED));
    assert_eq!(u.poll_result(), Some(Ok(())));
}

#[test]
fn upload_refuses_misnumbered_items_before_sending() {
    let mut it = items(3);
    it[2].seq = 5;
    let mut u = Upload::new(T0, VEHICLE, MissionKind::Mission, it, Config::default());
    assert!(drain(&mut u).is_empty());
    assert!(matches!(
        u.poll_result(),
        Some(Err(TransferError::InvalidMission { .. }))
    ));
}

#[test]
fn upload_retry_count_is_configurable() {
    let cfg = Config {
        retries: 1,
        ..Config::default()
    };
    let mut u = Upload::new(T0, VEHICLE, MissionKind::Mission, items(1), cfg);
    u.handle_timeout(ms(1500));
    u.handle_timeout(ms(3000));
    assert_eq!(u.stats().counts_sent, 2);
    assert!(matches!(
        u.poll_result(),
        Some(Err(TransferError::Timeout { retries: 1, .. }))
    ));
}

// ---------------------------------------------------------------- download

fn item_msg(w: &MISSION_ITEM_INT_DATA) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(w.clone())
}

#[test]
fn download_requests_each_item_once_and_acks() {
    let its = items(3);
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    assert!(matches!(
        drain(&mut d).as_slice(),
        [MavMessage::MISSION_REQUEST_LIST(_)]
    ));
    d.handle_message(T0, VEHICLE, &count(3));
    for (i, w) in its.iter().enumerate() {
        let out = drain(&mut d);
        assert!(
            matches!(out.as_slice(), [MavMessage::MISSION_REQUEST_INT(r)] if r.seq as usize == i)
        );
        d.handle_message(T0, VEHICLE, &item_msg(w));
    }
    let out = drain(&mut d);
    assert!(
        matches!(out.as_slice(), [MavMessage::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED)
    );
    assert_eq!(d.poll_result(), Some(Ok(raws(&its))));
    assert_eq!(d.requests_sent(), 3);
}

#[test]
fn download_refuses_a_huge_count_without_allocating() {
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    drain(&mut d);
    d.handle_message(T0, VEHICLE, &count(65535));
    let out = drain(&mut d);
    assert!(
        matches!(out.as_slice(), [MavMessage::MISSION_ACK(a)] if a.mavtype == MavMissionResult::MAV_MISSION_NO_SPACE)
    );
    assert_eq!(
        d.poll_result(),
        Some(Err(TransferError::TooManyItems {
            count: 65535,
            limit: DEFAULT_MAX_DOWNLOAD
        }))
    );
}

#[test]
fn download_resends_request_list_then_times_out() {
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    let mut lists = drain(&mut d).len();
    let mut now = T0;
    let r = loop {
        now += ms(1600);
        d.handle_timeout(now);
        lists += drain(&mut d).len();
        if let Some(r) = d.poll_result() {
            break r;
        }
    };
    assert_eq!(lists, 1 + MAX_RETRIES as usize);
    assert!(matches!(
        r,
        Err(TransferError::Timeout {
            step: Step::RequestList,
            ..
        })
    ));
}

#[test]
fn download_rerequests_a_lost_item_and_ignores_duplicates_and_strangers() {
    let its = items(2);
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    drain(&mut d);
    d.handle_message(T0, VEHICLE, &count(2));
    drain(&mut d);
    d.handle_timeout(ms(260));
    let out = drain(&mut d);
    assert!(matches!(out.as_slice(), [MavMessage::MISSION_REQUEST_INT(r)] if r.seq == 0));
    d.handle_message(ms(270), OTHER, &item_msg(&its[0]));
    d.handle_message(ms(270), VEHICLE, &item_msg(&its[1])); // out of order: ignored
    d.handle_message(ms(270), VEHICLE, &count(2)); // duplicate count: ignored
    assert!(drain(&mut d).is_empty());
    d.handle_message(ms(280), VEHICLE, &item_msg(&its[0]));
    d.handle_message(ms(281), VEHICLE, &item_msg(&its[0])); // duplicate: ignored
    d.handle_message(ms(290), VEHICLE, &item_msg(&its[1]));
    assert_eq!(d.poll_result(), Some(Ok(raws(&its))));
}

#[test]
fn download_item_timeouts_give_up_after_retries() {
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    drain(&mut d);
    d.handle_message(T0, VEHICLE, &count(2));
    let mut now = T0;
    let mut reqs = drain(&mut d).len();
    let r = loop {
        now += ms(300);
        d.handle_timeout(now);
        reqs += drain(&mut d).len();
        if let Some(r) = d.poll_result() {
            break r;
        }
    };
    assert_eq!(reqs, 1 + (MAX_RETRIES * super::ITEM_RETRY_FACTOR) as usize);
    assert!(matches!(
        r,
        Err(TransferError::Timeout {
            step: Step::Item { seq: 0 },
            ..
        })
    ));
}

#[test]
fn download_of_empty_list_acks_and_returns_nothing() {
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    drain(&mut d);
    d.handle_message(T0, VEHICLE, &count(0));
    assert!(matches!(
        drain(&mut d).as_slice(),
        [MavMessage::MISSION_ACK(_)]
    ));
    assert_eq!(d.poll_result(), Some(Ok(vec![])));
}

#[test]
fn download_nack_is_an_error() {
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    drain(&mut d);
    d.handle_message(T0, VEHICLE, &ack(MavMissionResult::MAV_MISSION_UNSUPPORTED));
    assert_eq!(d.poll_result(), Some(Err(TransferError::Unsupported)));
}

// ---------------------------------------------------------------- clear

#[test]
fn clear_succeeds_on_ack_and_retries_on_timeout() {
    let mut c = Clear::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    assert!(matches!(
        drain(&mut c).as_slice(),
        [MavMessage::MISSION_CLEAR_ALL(_)]
    ));
    c.handle_timeout(ms(1500));
    assert_eq!(drain(&mut c).len(), 1);
    c.handle_message(
        ms(1600),
        OTHER,
        &ack(MavMissionResult::MAV_MISSION_ACCEPTED),
    );
    assert!(c.poll_result().is_none());
    c.handle_message(
        ms(1600),
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_ACCEPTED),
    );
    assert_eq!(c.poll_result(), Some(Ok(())));
}

#[test]
fn clear_times_out_and_reports_denial() {
    let mut c = Clear::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    for k in 1..=6 {
        c.handle_timeout(ms(1500 * k));
    }
    assert!(matches!(
        c.poll_result(),
        Some(Err(TransferError::Timeout {
            step: Step::Clear,
            ..
        }))
    ));
    let mut c = Clear::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    c.handle_message(T0, VEHICLE, &ack(MavMissionResult::MAV_MISSION_DENIED));
    assert_eq!(c.poll_result(), Some(Err(TransferError::Denied)));
}

// ---------------------------------------------------------------- wire

#[test]
fn coordinates_round_to_nearest_not_truncate() {
    assert_eq!(deg_to_e7(47.39999999), Some(474_000_000));
    assert_eq!(deg_to_e7(-33.12345678), Some(-331_234_568));
    assert_eq!(deg_to_e7(0.00000004), Some(0));
    assert_eq!(deg_to_e7(0.00000006), Some(1));
    assert_eq!(deg_to_e7(f64::NAN), Some(i32::MAX));
    assert!(e7_to_deg(i32::MAX).is_nan());
    assert_eq!(deg_to_e7(180.0), Some(1_800_000_000));
    assert_eq!(deg_to_e7(-180.0), Some(-1_800_000_000));
}

#[test]
fn nan_params_survive_the_wire() {
    let mut it = MissionItem::nav(cmd::NAV_LOITER_TIME, frame::GLOBAL, 47.0, 8.0, 500.0);
    it.params[3] = f64::NAN;
    let mut m = Mission::default();
    m.items.push(it);
    let w = wire::mission_to_wire(&m, MissionKind::Mission, Firmware::Px4, VEHICLE).unwrap();
    assert!(w[0].param4.is_nan());
    let back = wire::from_wire(&w[0]);
    assert!(back.params[3].is_nan());
    let mut non_pos = MissionItem {
        command: cmd::DO_CHANGE_SPEED,
        frame: frame::MISSION,
        params: [1.0, 5.0, -1.0, 0.0, f64::NAN, f64::NAN, f64::NAN],
        autocontinue: true,
    };
    let w = wire::to_wire(&non_pos, 0, MissionKind::Mission, VEHICLE).unwrap();
    assert_eq!((w.x, w.y), (i32::MAX, i32::MAX));
    let back = wire::from_wire(&w);
    assert!(back.params[4].is_nan() && back.params[5].is_nan() && back.params[6].is_nan());
    non_pos.params[4] = 3.0;
    assert_eq!(
        wire::to_wire(&non_pos, 0, MissionKind::Mission, VEHICLE)
            .unwrap()
            .x,
        3
    );
}

#[test]
fn invalid_items_are_refused_before_sending() {
    let bad = [
        MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, 91.0, 8.0, 1.0),
        MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, 47.0, 181.0, 1.0),
        MissionItem::nav(60000, frame::GLOBAL, 47.0, 8.0, 1.0),
        MissionItem::nav(cmd::NAV_WAYPOINT, 200, 47.0, 8.0, 1.0),
        MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, 47.0, 8.0, f64::INFINITY),
    ];
    for it in bad {
        assert!(
            matches!(
                wire::to_wire(&it, 0, MissionKind::Mission, VEHICLE),
                Err(TransferError::InvalidMission { .. })
            ),
            "{it:?}"
        );
    }
}

#[test]
fn ardupilot_gets_home_at_seq0_and_it_comes_back_as_home() {
    let mut m = mission(2);
    m.home = Some(GeoPoint {
        lat: 46.5,
        lon: 7.5,
        alt: 512.0,
    });
    let w = wire::mission_to_wire(&m, MissionKind::Mission, Firmware::ArduPilot, VEHICLE).unwrap();
    assert_eq!(w.len(), 3);
    assert_eq!((w[0].x, w[0].y), (465_000_000, 75_000_000));
    assert_eq!(w[1].seq, 1);
    let px4 = wire::mission_to_wire(&m, MissionKind::Mission, Firmware::Px4, VEHICLE).unwrap();
    assert_eq!(px4.len(), 2);
    let fence =
        wire::mission_to_wire(&m, MissionKind::Fence, Firmware::ArduPilot, VEHICLE).unwrap();
    assert!(fence.is_empty(), "no home row in the fence list");
    let mut back = Mission::default();
    wire::wire_into_mission(&mut back, MissionKind::Mission, Firmware::ArduPilot, &w);
    assert_eq!(back.items.len(), 2);
    let h = back.home.unwrap();
    assert!((h.lat - 46.5).abs() < 1e-9 && (h.alt - 512.0).abs() < 1e-3);
}

proptest! {
    #[test]
    fn coordinate_round_trip_is_within_half_a_unit(lat in -90.0f64..=90.0, lon in -180.0f64..=180.0) {
        let it = MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, lat, lon, 10.0);
        let back = wire::from_wire(&wire::to_wire(&it, 0, MissionKind::Mission, VEHICLE).unwrap());
        prop_assert!((back.lat() - lat).abs() <= 0.5e-7 + 1e-12);
        prop_assert!((back.lon() - lon).abs() <= 0.5e-7 + 1e-12);
    }
}

// ---------------------------------------------------------------- lossy simulation

/// A simulated vehicle mission server (sans-IO too): answers counts with requests (legacy
/// MISSION_REQUEST when `legacy`), re-requests after 500 ms up to 5 times, then gives up; serves
/// downloads of the mission it holds.
struct SimVehicle {
    legacy: bool,
    held: Vec<MISSION_ITEM_INT_DATA>,
    receiving: Option<(u16, Vec<MISSION_ITEM_INT_DATA>)>,
    retries: u32,
    deadline: Option<Time>,
    out: Vec<MavMessage>,
}

impl SimVehicle {
    fn new(legacy: bool, held: Vec<MISSION_ITEM_INT_DATA>) -> Self {
        SimVehicle {
            legacy,
            held,
            receiving: None,
            retries: 0,
            deadline: None,
            out: vec![],
        }
    }
    fn request(&mut self, now: Time) {
        let seq = self
            .receiving
            .as_ref()
            .map(|(_, v)| v.len() as u16)
            .unwrap_or(0);
        self.out.push(if self.legacy {
            legacy_req(seq)
        } else {
            req(seq)
        });
        self.deadline = Some(now + ms(500));
    }
    fn handle(&mut self, now: Time, m: &MavMessage) {
        match m {
            MavMessage::MISSION_COUNT(c) => {
                let fresh = match &self.receiving {
                    Some((n, v)) => !(v.is_empty() && *n == c.count),
                    None => true,
                };
                if fresh {
                    if c.count == 0 {
                        self.held.clear();
                        self.out.push(ack(MavMissionResult::MAV_MISSION_ACCEPTED));
                        return;
                    }
                    self.receiving = Some((c.count, vec![]));
                }
                self.retries = 0;
                self.request(now);
            }
            MavMessage::MISSION_ITEM_INT(i) => {
                let Some((n, v)) = &mut self.receiving else {
                    return;
                };
                if i.seq as usize != v.len() {
                    return;
                }
                v.push(i.clone());
                self.retries = 0;
                if v.len() == *n as usize {
                    self.held = std::mem::take(v);
                    self.receiving = None;
                    self.deadline = None;
                    self.out.push(ack(MavMissionResult::MAV_MISSION_ACCEPTED));
                } else {
                    self.request(now);
                }
            }
            MavMessage::MISSION_REQUEST_LIST(_) => self.out.push(count(self.held.len() as u16)),
            MavMessage::MISSION_REQUEST_INT(r) => {
                if let Some(i) = self.held.get(r.seq as usize) {
                    self.out.push(item_msg(i));
                }
            }
            _ => {}
        }
    }
    fn timeout(&mut self, now: Time) {
        if self.deadline.is_some_and(|d| now >= d) {
            if self.retries >= 5 {
                self.receiving = None;
                self.deadline = None;
                self.out
                    .push(ack(MavMissionResult::MAV_MISSION_OPERATION_CANCELLED));
            } else {
                self.retries += 1;
                self.request(now);
            }
        }
    }
}

/// One direction of a seeded lossy link: drop, duplicate, delay (which reorders).
struct Lossy {
    rng: rand_pcg::Pcg64,
    drop: f64,
    dup: f64,
    queue: Vec<(Time, u64, MavMessage)>,
    n: u64,
}

impl Lossy {
    fn new(seed: u64, drop: f64, dup: f64) -> Self {
        Lossy {
            rng: rand_pcg::Pcg64::seed_from_u64(seed),
            drop,
            dup,
            queue: vec![],
            n: 0,
        }
    }
    fn send(&mut self, now: Time, m: MavMessage) {
        if self.rng.random_bool(self.drop) {
            return;
        }
        let copies = if self.rng.random_bool(self.dup) { 2 } else { 1 };
        for _ in 0..copies {
            let delay = ms(self.rng.random_range(1..30));
            self.n += 1;
            self.queue.push((now + delay, self.n, m.clone()));
        }
    }
    fn next_time(&self) -> Option<Time> {
        self.queue.iter().map(|q| q.0).min()
    }
    fn take_due(&mut self, now: Time) -> Vec<MavMessage> {
        let mut due: Vec<_> = self.queue.iter().filter(|q| q.0 <= now).cloned().collect();
        self.queue.retain(|q| q.0 > now);
        due.sort_by_key(|q| (q.0, q.1));
        due.into_iter().map(|q| q.2).collect()
    }
}

/// Run `t` against `v` over lossy links; returns the result and the number of steps taken.
fn simulate<T: Transfer>(
    t: &mut T,
    v: &mut SimVehicle,
    seed: u64,
    drop: f64,
    dup: f64,
) -> (Result<T::Output, TransferError>, usize) {
    let mut up = Lossy::new(seed, drop, dup);
    let mut down = Lossy::new(seed ^ 0x9e37_79b9_7f4a_7c15, drop, dup);
    let mut now = T0;
    for step in 0..200_000 {
        while let Some(m) = t.poll_transmit() {
            up.send(now, m);
        }
        if let Some(r) = t.poll_result() {
            return (r, step);
        }
        for m in v.out.drain(..) {
            down.send(now, m);
        }
        let next = [
            t.poll_timeout(),
            v.deadline,
            up.next_time(),
            down.next_time(),
        ]
        .into_iter()
        .flatten()
        .min()
        .expect("the client always has a deadline until it finishes");
        now = now.max(next);
        for m in up.take_due(now) {
            v.handle(now, &m);
        }
        v.timeout(now);
        for m in down.take_due(now) {
            t.handle_message(now, VEHICLE, &m);
        }
        t.handle_timeout(now);
    }
    panic!("transfer did not finish within the step bound");
}

#[test]
fn upload_over_a_clean_link_takes_one_request_per_item() {
    let its = items(200);
    let mut v = SimVehicle::new(false, vec![]);
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        its.clone(),
        Config::default(),
    );
    let (r, _) = simulate(&mut u, &mut v, 1, 0.0, 0.0);
    assert_eq!(r, Ok(()));
    assert_eq!(v.held, its);
    assert_eq!(u.stats().items_sent, 200);
    assert_eq!(u.stats().resends, 0);
}

#[test]
fn upload_at_ten_percent_loss_succeeds_with_the_exact_mission() {
    for seed in 0..20 {
        let its = items(200);
        let mut v = SimVehicle::new(seed % 2 == 0, vec![]);
        let mut u = Upload::new(
            T0,
            VEHICLE,
            MissionKind::Mission,
            its.clone(),
            Config::default(),
        );
        let (r, _) = simulate(&mut u, &mut v, seed, 0.10, 0.02);
        match r {
            Ok(()) => assert_eq!(v.held, its, "seed {seed}"),
            // A lost final ack is possible; the caller then verifies by download.
            Err(TransferError::Timeout {
                step: Step::Ack, ..
            }) => {}
            Err(e) => panic!("seed {seed}: {e:?}"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(48)))]

    /// Random drop/duplicate/reorder: the upload ends in bounded steps with Ok (and the vehicle
    /// holds exactly the mission) or with an error; never a hang, a panic or a wrong Ok.
    #[test]
    fn upload_never_reports_a_wrong_mission(seed in any::<u64>(), n in 0usize..60,
                                            drop in 0.0f64..0.5, dup in 0.0f64..0.3,
                                            legacy in any::<bool>()) {
        let its = items(n);
        let old = items(3);
        let mut v = SimVehicle::new(legacy, old);
        let mut u = Upload::new(T0, VEHICLE, MissionKind::Mission, its.clone(), Config::default());
        let (r, _) = simulate(&mut u, &mut v, seed, drop, dup);
        if r.is_ok() {
            prop_assert_eq!(&v.held, &its);
        } else {
            prop_assert!(matches!(r, Err(TransferError::Timeout { .. })
                | Err(TransferError::Cancelled) | Err(TransferError::Protocol { .. })), "{:?}", r);
        }
    }

    /// The same for downloads: Ok only with exactly what the vehicle holds.
    #[test]
    fn download_never_returns_a_wrong_mission(seed in any::<u64>(), n in 0usize..60,
                                              drop in 0.0f64..0.5, dup in 0.0f64..0.3) {
        let its = items(n);
        let mut v = SimVehicle::new(false, its.clone());
        let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
        let (r, _) = simulate(&mut d, &mut v, seed, drop, dup);
        match r {
            Ok(got) => prop_assert_eq!(got, raws(&its)),
            Err(e) => prop_assert!(matches!(e, TransferError::Timeout { .. }), "{:?}", e),
        }
    }
}

// ---------------------------------------------------------------- issue 18 (ArduPilot)

fn statustext(s: &str) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: MavSeverity::MAV_SEVERITY_WARNING,
        text: s.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// Feed every request 0..n, returning the items sent.
fn request_all(u: &mut Upload, n: u16) {
    for s in 0..n {
        u.handle_message(T0, VEHICLE, &req(s));
    }
    drain(u);
}

#[test]
fn upload_error_ack_after_the_last_item_is_unconfirmed_not_a_failure() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    drain(&mut u);
    request_all(&mut u, 3);
    u.handle_message(ms(10), VEHICLE, &ack(MavMissionResult::MAV_MISSION_ERROR));
    assert_eq!(u.poll_result(), None, "waits for the ACCEPTED");
    let d = u.poll_timeout().unwrap();
    u.handle_timeout(d);
    match u.poll_result() {
        Some(Err(TransferError::Unconfirmed { ack })) => assert_eq!(*ack, TransferError::Error),
        r => panic!("{r:?}"),
    }
    // An ACCEPTED after the error ack settles it.
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    request_all(&mut u, 3);
    u.handle_message(
        ms(10),
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE),
    );
    u.handle_message(
        ms(11),
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_ACCEPTED),
    );
    assert_eq!(u.poll_result(), Some(Ok(())));
    // Any other error after the last item stays an error.
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    request_all(&mut u, 3);
    u.handle_message(
        ms(10),
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_INVALID_PARAM7),
    );
    assert_eq!(u.poll_result(), Some(Err(TransferError::InvalidParam7)));
}

#[test]
fn upload_no_space_with_only_n_items_text_is_too_long_without_it_plain_no_space() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(30),
        Config::default(),
    );
    drain(&mut u);
    u.handle_message(ms(1), VEHICLE, &ack(MavMissionResult::MAV_MISSION_NO_SPACE));
    assert_eq!(u.poll_result(), None, "waits briefly for the text");
    u.handle_message(ms(2), VEHICLE, &statustext("Only 10 items are supported"));
    assert_eq!(
        u.poll_result(),
        Some(Err(TransferError::TooLong { count: 30, max: 10 }))
    );
    // Text first, then the ack.
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(30),
        Config::default(),
    );
    u.handle_message(ms(1), VEHICLE, &statustext("Only 10 items are supported"));
    u.handle_message(ms(2), VEHICLE, &ack(MavMissionResult::MAV_MISSION_NO_SPACE));
    assert!(matches!(
        u.poll_result(),
        Some(Err(TransferError::TooLong { .. }))
    ));
    // No text: after the grace the plain NO_SPACE (the caller retries it).
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(30),
        Config::default(),
    );
    u.handle_message(ms(1), VEHICLE, &ack(MavMissionResult::MAV_MISSION_NO_SPACE));
    let d = u.poll_timeout().unwrap();
    assert!(d <= ms(1) + upload::NO_SPACE_GRACE);
    u.handle_timeout(d);
    assert_eq!(u.poll_result(), Some(Err(TransferError::NoSpace)));
    assert_eq!(
        upload::parse_only_n_items("Only 724 items are supported"),
        Some(724)
    );
    assert_eq!(upload::parse_only_n_items("Flight plan received"), None);
}

#[test]
fn download_keeps_a_window_of_requests_and_falls_back_to_one_on_loss() {
    let cfg = Config {
        window: 4,
        ..Config::default()
    };
    let its = items(10);
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, cfg);
    drain(&mut d);
    d.handle_message(ms(1), VEHICLE, &count(10));
    let first: Vec<u16> = drain(&mut d)
        .iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_REQUEST_INT(r) => Some(r.seq),
            _ => None,
        })
        .collect();
    assert_eq!(first, vec![0, 1, 2, 3]);
    // Item 1 arrives (0 is lost): one new request, for 4.
    d.handle_message(ms(2), VEHICLE, &item_msg(&its[1]));
    let next = drain(&mut d);
    assert!(
        matches!(&next[..], [MavMessage::MISSION_REQUEST_INT(r)] if r.seq == 4),
        "{next:?}"
    );
    // The timer fires: one request only, for the lowest missing item.
    let t = d.poll_timeout().unwrap();
    d.handle_timeout(t);
    let re = drain(&mut d);
    assert!(
        matches!(&re[..], [MavMessage::MISSION_REQUEST_INT(r)] if r.seq == 0),
        "{re:?}"
    );
    // Everything arrives, in any order, duplicates ignored: exactly the items, in seq order.
    for i in [3usize, 2, 0, 0, 4, 9, 8, 7, 6, 5, 1] {
        d.handle_message(t + ms(1), VEHICLE, &item_msg(&its[i]));
        drain(&mut d);
    }
    assert_eq!(d.poll_result(), Some(Ok(raws(&its))));
}

#[test]
fn download_ignores_error_acks_of_late_upload_duplicates() {
    let its = items(3);
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    drain(&mut d);
    d.handle_message(ms(1), VEHICLE, &ack(MavMissionResult::MAV_MISSION_ERROR));
    d.handle_message(ms(1), VEHICLE, &count(3));
    d.handle_message(
        ms(2),
        VEHICLE,
        &ack(MavMissionResult::MAV_MISSION_INVALID_SEQUENCE),
    );
    for it in &its {
        d.handle_message(ms(3), VEHICLE, &item_msg(it));
    }
    assert_eq!(d.poll_result(), Some(Ok(raws(&its))));
    assert_eq!(d.ignored_acks(), 2);
}

/// An arbitrary message for the protocol core: any mission message with random fields, a
/// STATUSTEXT, or a heartbeat.
fn arb_message() -> impl Strategy<Value = MavMessage> {
    let result = (0u32..16)
        .prop_map(|r| <MavMissionResult as num_traits::FromPrimitive>::from_u32(r).unwrap());
    let mtype =
        (0u32..3).prop_map(|t| <MavMissionType as num_traits::FromPrimitive>::from_u32(t).unwrap());
    prop_oneof![
        (0u16..70, mtype.clone()).prop_map(|(seq, mission_type)| {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 255,
                target_component: 190,
                mission_type,
            })
        }),
        (result, mtype.clone()).prop_map(|(mavtype, mission_type)| {
            MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: 255,
                target_component: 190,
                mavtype,
                mission_type,
                opaque_id: 0,
            })
        }),
        (0u16..70, mtype.clone()).prop_map(|(count, mission_type)| {
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count,
                target_system: 255,
                target_component: 190,
                mission_type,
                opaque_id: 0,
            })
        }),
        (0usize..60, 0u16..70, any::<i32>()).prop_map(|(i, seq, x)| {
            let mut it = items(60)[i].clone();
            it.seq = seq;
            it.x = x;
            MavMessage::MISSION_ITEM_INT(it)
        }),
        (0u32..20).prop_map(|n| statustext(&format!("Only {n} items are supported"))),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(64)))]

    /// Arbitrary message sequences (any order, any senders, any time steps) into the upload:
    /// no panic, a bounded outbox, and Ok only after every item was requested by the vehicle
    /// and the vehicle sent MAV_MISSION_ACCEPTED for this list.
    /// Longer: `PROPTEST_CASES=100000 cargo test --release --lib proto::tests::arbitrary`.
    #[test]
    fn arbitrary_sequences_never_make_the_upload_claim_success_wrongly(
        n in 0usize..20,
        msgs in proptest::collection::vec((arb_message(), any::<bool>(), 0u64..2000), 0..300),
    ) {
        let mut u = Upload::new(T0, VEHICLE, MissionKind::Mission, items(n), Config::default());
        let mut now = T0;
        let mut requested = vec![false; n];
        let mut accepted = false;
        let mut result = None;
        for (m, foreign, dt) in msgs {
            now += ms(dt);
            let from = if foreign { OTHER } else { VEHICLE };
            if !foreign {
                match &m {
                    MavMessage::MISSION_REQUEST_INT(r)
                        if r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                            && (r.seq as usize) < n =>
                    {
                        requested[r.seq as usize] = true
                    }
                    MavMessage::MISSION_ACK(a)
                        if a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                            && a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED =>
                    {
                        accepted = true
                    }
                    _ => {}
                }
            }
            u.handle_message(now, from, &m);
            u.handle_timeout(now);
            prop_assert!(drain(&mut u).len() <= 2, "bounded output per event");
            prop_assert!(u.warnings().len() <= super::upload::MAX_WARNINGS + 1, "bounded warnings");
            if let Some(r) = u.poll_result() {
                result = Some(r);
                break;
            }
        }
        if let Some(Ok(())) = result {
            prop_assert!(accepted, "Ok without an ACCEPTED");
            prop_assert!(requested.iter().all(|r| *r), "Ok with an item never requested");
        }
    }

    /// The same for the download: Ok only with items the vehicle sent, one per seq of the count
    /// it announced; memory bounded by the count limit.
    #[test]
    fn arbitrary_sequences_never_make_the_download_return_unseen_items(
        window in 1u16..10,
        msgs in proptest::collection::vec((arb_message(), 0u64..400), 0..400),
        raw_items in proptest::collection::vec((proptest::collection::vec(any::<u8>(), 0..48), any::<bool>()), 0..60),
    ) {
        let cfg = Config { window, max_download: 60, ..Config::default() };
        let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, cfg);
        let mut now = T0;
        let mut seen: Vec<wire::RawItem> = Vec::new();
        for ((m, dt), raw) in msgs.into_iter().zip(raw_items.into_iter().map(Some).chain(std::iter::repeat(None))) {
            now += ms(dt);
            if let MavMessage::MISSION_ITEM_INT(it) = &m {
                seen.push(wire::ToRaw::raw(it));
            }
            // Items the typed parser refused, decoded from arbitrary bytes.
            if let Some((bytes, from_vehicle)) = raw {
                let it = wire::RawItem::decode(&bytes);
                let from = if from_vehicle { VEHICLE } else { OTHER };
                if from_vehicle {
                    seen.push(it);
                }
                d.handle_raw_item(now, from, &it);
            }
            d.handle_message(now, VEHICLE, &m);
            d.handle_timeout(now);
            prop_assert!(drain(&mut d).len() <= usize::from(window) + 1);
            if let Some(r) = d.poll_result() {
                if let Ok(got) = r {
                    for (i, it) in got.iter().enumerate() {
                        prop_assert_eq!(it.seq as usize, i);
                        // Bitwise: NaN params from arbitrary bytes compare unequal otherwise.
                        prop_assert!(seen.iter().any(|s| format!("{s:?}") == format!("{it:?}")), "an item never received");
                    }
                }
                break;
            }
        }
    }
}

#[test]
fn download_keeps_an_item_with_a_command_outside_the_dialect_verbatim() {
    let mut d = Download::new(T0, VEHICLE, MissionKind::Mission, Config::default());
    drain(&mut d);
    let mut odd = wire::RawItem {
        params: [1.5, -2.0, f32::NAN, 4.25],
        x: 402_512_345,
        y: -1_056_123_456,
        z: 77.5,
        seq: 1,
        command: 50000,
        target_system: 255,
        target_component: 190,
        frame: 3,
        current: 0,
        autocontinue: 1,
        mission_type: 0,
    };
    d.handle_raw_item(T0, VEHICLE, &odd);
    assert_eq!(d.poll_result(), None, "not while waiting for the count");
    d.handle_message(ms(1), VEHICLE, &count(2));
    drain(&mut d);
    let its = items(2);
    d.handle_message(ms(2), VEHICLE, &item_msg(&its[0]));
    // From another system, or of another list: ignored.
    d.handle_raw_item(ms(3), OTHER, &odd);
    odd.mission_type = 1;
    d.handle_raw_item(ms(3), VEHICLE, &odd);
    assert_eq!(d.poll_result(), None);
    odd.mission_type = 0;
    d.handle_raw_item(ms(4), VEHICLE, &odd);
    let got = d.poll_result().expect("finished").expect("downloaded");
    assert_eq!(got.len(), 2);
    assert_eq!(got[1].command, 50000);
    assert_eq!(got[1].x, 402_512_345);
    let item = wire::from_wire(&got[1]);
    assert_eq!(item.command, 50000);
    assert_eq!(item.frame, 3);
    assert!((item.params[0] - 1.5).abs() < 1e-12);
    assert!(item.params[2].is_nan());
    assert!((item.lat() - 40.2512345).abs() < 1e-9);
    assert!((item.lon() + 105.6123456).abs() < 1e-9);
    assert!((item.alt() - 77.5).abs() < 1e-9);
}

#[test]
fn raw_item_decode_matches_the_typed_parser() {
    use mavlink::Message;
    for it in items(4) {
        let mut buf = [0u8; 255];
        let msg = MavMessage::MISSION_ITEM_INT(it.clone());
        let n = msg.ser(mavlink::MavlinkVersion::V2, &mut buf);
        // MAVLink 2 trims trailing zeros: decode both the full and the trimmed payload.
        let mut trimmed = &buf[..n];
        while let [rest @ .., 0] = trimmed {
            trimmed = rest;
        }
        assert_eq!(wire::RawItem::decode(&buf[..n]), wire::ToRaw::raw(&it));
        assert_eq!(wire::RawItem::decode(trimmed), wire::ToRaw::raw(&it));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases(256)))]

    /// Bytes from the wire: the typed parser and the raw item decoder never panic on any
    /// message id and payload (the driver feeds every CRC-valid frame through both), and a
    /// parsed MISSION_ITEM_INT decodes to the same fields raw.
    #[test]
    fn arbitrary_payloads_never_panic_the_parsers(
        id in prop_oneof![Just(73u32), Just(44), Just(47), Just(51), Just(0), Just(253), 0u32..300],
        payload in proptest::collection::vec(any::<u8>(), 0..260),
    ) {
        use mavlink::Message;
        let raw = wire::RawItem::decode(&payload);
        for v in [mavlink::MavlinkVersion::V1, mavlink::MavlinkVersion::V2] {
            if let (Ok(MavMessage::MISSION_ITEM_INT(it)), 73) = (MavMessage::parse(v, id, &payload), id) {
                prop_assert_eq!(format!("{:?}", wire::ToRaw::raw(&it)), format!("{raw:?}"));
            }
        }
    }

    /// Arbitrary sequences into the clear: no panic, bounded output, and Ok only after a
    /// MAV_MISSION_ACCEPTED from the vehicle for this list.
    #[test]
    fn arbitrary_sequences_never_make_the_clear_claim_success_wrongly(
        msgs in proptest::collection::vec((arb_message(), any::<bool>(), 0u64..2000), 0..200),
    ) {
        let mut c = Clear::new(T0, VEHICLE, MissionKind::Mission, Config::default());
        let mut now = T0;
        let mut accepted = false;
        for (m, foreign, dt) in msgs {
            now += ms(dt);
            let from = if foreign { OTHER } else { VEHICLE };
            if let MavMessage::MISSION_ACK(a) = &m {
                if !foreign
                    && a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                    && a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED
                {
                    accepted = true;
                }
            }
            c.handle_message(now, from, &m);
            c.handle_timeout(now);
            prop_assert!(drain(&mut c).len() <= 2, "bounded output per event");
            if let Some(r) = c.poll_result() {
                if r.is_ok() {
                    prop_assert!(accepted, "Ok without an ACCEPTED");
                }
                break;
            }
        }
    }
}

#[test]
fn a_restarted_upload_shares_the_first_attempts_patience() {
    let mut u = Upload::new(
        T0,
        VEHICLE,
        MissionKind::Mission,
        items(3),
        Config::default(),
    );
    u.limit_patience(ms(100));
    drain(&mut u);
    u.handle_message(ms(10), VEHICLE, &req(0));
    u.handle_message(ms(50), VEHICLE, &req(0));
    assert_eq!(
        drain(&mut u).len(),
        2,
        "a repeat within the patience is answered"
    );
    u.handle_message(ms(200), VEHICLE, &req(0));
    assert!(matches!(
        u.poll_result(),
        Some(Err(TransferError::Timeout { .. }))
    ));
}
