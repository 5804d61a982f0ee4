//! Conversions between the mission model ([`crate::mission`]) and `MISSION_ITEM_INT`.
//!
//! * Global frames (0, 3, 5, 6, 10, 11): `x`/`y` are degrees × 10⁷, **rounded** (not truncated)
//!   to the nearest integer, so a round trip is exact to 0.5e-7°.
//! * Local frames (1, 4, 7, 8, 9, 20, 21): `x`/`y` are metres × 10⁴.
//! * Other frames (e.g. MAV_FRAME_MISSION, 2): `x`/`y` are param5/param6 rounded to integers.
//! * `DO_JUMP` targets: the model numbers them item index + 1 (doJumpId); on the wire they are the
//!   mission seq, one less on PX4/generic (no home row), the same on ArduPilot.
//! * Unset values: a `NaN` param5/param6 is sent as `INT32_MAX` and `INT32_MAX` is read back as
//!   `NaN` (MISSION_ITEM_INT: "NaN or INT32_MAX may be used in float/integer params
//!   (respectively) to indicate optional/default values"). Float params keep their `NaN`.

use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame, MavMissionType, MISSION_ITEM_INT_DATA};
use num_traits::{FromPrimitive, ToPrimitive};

use super::{Address, MissionKind, TransferError};
use crate::mission::{cmd, frame, Firmware, GeoPoint, Mission, MissionItem};

/// True for frames whose `x`/`y` are latitude/longitude.
pub fn is_global(f: u8) -> bool {
    matches!(
        f,
        frame::GLOBAL
            | frame::GLOBAL_RELATIVE_ALT
            | frame::GLOBAL_INT
            | frame::GLOBAL_RELATIVE_ALT_INT
            | frame::GLOBAL_TERRAIN_ALT
            | frame::GLOBAL_TERRAIN_ALT_INT
    )
}

/// True for local (metric) frames, whose `x`/`y` are metres × 10⁴.
pub fn is_local(f: u8) -> bool {
    matches!(f, 1 | 4 | 7 | 8 | 9 | 20 | 21)
}

/// The scale of `x`/`y` for a frame.
fn scale(f: u8) -> f64 {
    if is_global(f) {
        1e7
    } else if is_local(f) {
        1e4
    } else {
        1.0
    }
}

/// Degrees (or a param) to the wire integer: `round(v × scale)`; `NaN` → `INT32_MAX`;
/// `None` when the value does not fit an `i32`.
pub fn to_int(v: f64, scale: f64) -> Option<i32> {
    if v.is_nan() {
        return Some(i32::MAX);
    }
    let r = (v * scale).round();
    if r.is_finite() && r >= i32::MIN as f64 && r < i32::MAX as f64 {
        Some(r as i32)
    } else {
        None
    }
}

/// The wire integer back to degrees (or a param); `INT32_MAX` → `NaN`.
pub fn from_int(v: i32, scale: f64) -> f64 {
    if v == i32::MAX {
        f64::NAN
    } else {
        v as f64 / scale
    }
}

/// Latitude/longitude in degrees to `deg × 10⁷` (rounded).
pub fn deg_to_e7(deg: f64) -> Option<i32> {
    to_int(deg, 1e7)
}

/// `deg × 10⁷` back to degrees.
pub fn e7_to_deg(v: i32) -> f64 {
    from_int(v, 1e7)
}

/// Commands whose position may be left unset (NaN, "here"): takeoff and landing.
fn may_omit_position(command: u16) -> bool {
    matches!(
        command,
        cmd::NAV_TAKEOFF | cmd::NAV_LAND | cmd::NAV_VTOL_TAKEOFF | cmd::NAV_VTOL_LAND
    )
}

/// One mission item as `MISSION_ITEM_INT` with sequence number `seq`. Refuses (before anything
/// is sent) what MAVLink cannot carry: non-finite or out-of-`f32` params, out-of-`i32` x/y,
/// latitudes/longitudes out of range, and a missing (NaN) position or altitude on a command
/// that needs one.
pub fn to_wire(
    item: &MissionItem,
    seq: u16,
    kind: MissionKind,
    target: Address,
) -> Result<MISSION_ITEM_INT_DATA, TransferError> {
    let bad = |reason: String| TransferError::InvalidMission {
        reason: format!("{} item {seq}: {reason}", kind.name()),
    };
    let command = MavCmd::from_u16(item.command).ok_or_else(|| {
        bad(format!(
            "command {} is not in the MAVLink ardupilotmega dialect (which includes common)",
            item.command
        ))
    })?;
    let mav_frame = MavFrame::from_u8(item.frame)
        .ok_or_else(|| bad(format!("frame {} is not a MAV_FRAME", item.frame)))?;
    let s = scale(item.frame);
    if is_global(item.frame) && cmd::has_position(item.command) {
        let (lat, lon) = (item.lat(), item.lon());
        if !(lat.is_nan() || (-90.0..=90.0).contains(&lat)) {
            return Err(bad(format!("latitude {lat} outside -90..90")));
        }
        if !(lon.is_nan() || (-180.0..=180.0).contains(&lon)) {
            return Err(bad(format!("longitude {lon} outside -180..180")));
        }
    }
    if is_global(item.frame) && cmd::has_position(item.command) && !may_omit_position(item.command)
    {
        if item.lat().is_nan() || item.lon().is_nan() {
            return Err(bad(format!(
                "command {} has no latitude/longitude (NaN); it would reach the vehicle as \
                 INT32_MAX",
                item.command
            )));
        }
        if item.params[6].is_nan() {
            return Err(bad(format!(
                "command {} has no altitude (NaN)",
                item.command
            )));
        }
    }
    // Every float param must survive the conversion to f32 (1e308 would become +inf).
    for (i, &p) in item.params.iter().enumerate() {
        if i == 4 || i == 5 {
            continue;
        }
        if p.is_infinite() || (p.is_finite() && (p as f32).is_infinite()) {
            return Err(bad(format!(
                "param{} = {p} does not fit MAVLink's 32-bit float",
                i + 1
            )));
        }
    }
    let x = to_int(item.params[4], s)
        .ok_or_else(|| bad(format!("param5 {} does not fit the wire", item.params[4])))?;
    let y = to_int(item.params[5], s)
        .ok_or_else(|| bad(format!("param6 {} does not fit the wire", item.params[5])))?;
    for (i, p) in item.params.iter().enumerate() {
        if p.is_infinite() {
            return Err(bad(format!("param{} is infinite", i + 1)));
        }
    }
    Ok(MISSION_ITEM_INT_DATA {
        param1: item.params[0] as f32,
        param2: item.params[1] as f32,
        param3: item.params[2] as f32,
        param4: item.params[3] as f32,
        x,
        y,
        z: item.params[6] as f32,
        seq,
        command,
        target_system: target.system,
        target_component: target.component,
        frame: mav_frame,
        current: u8::from(seq == 0),
        autocontinue: u8::from(item.autocontinue),
        mission_type: kind.mav(),
    })
}

/// A received `MISSION_ITEM_INT` with every field as its plain number, so that an item whose
/// command (or frame) is outside the compiled dialect is kept verbatim: the mavlink crate
/// refuses to parse such a message at all, so the driver decodes it from the raw frame
/// ([`RawItem::decode`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawItem {
    /// param1..param4.
    pub params: [f32; 4],
    /// x (latitude × 10⁷ in global frames).
    pub x: i32,
    /// y.
    pub y: i32,
    /// z.
    pub z: f32,
    /// Sequence number.
    pub seq: u16,
    /// MAV_CMD number.
    pub command: u16,
    /// Target system.
    pub target_system: u8,
    /// Target component.
    pub target_component: u8,
    /// MAV_FRAME number.
    pub frame: u8,
    /// Current flag.
    pub current: u8,
    /// Autocontinue flag.
    pub autocontinue: u8,
    /// MAV_MISSION_TYPE number.
    pub mission_type: u8,
}

/// The MAVLink message id of `MISSION_ITEM_INT`.
pub const MISSION_ITEM_INT_ID: u32 = 73;

impl RawItem {
    /// Decode a `MISSION_ITEM_INT` payload (CRC already checked by the reader). MAVLink 2
    /// trims trailing zero bytes, so missing bytes read as 0; bytes past the 38 of the
    /// message are ignored.
    pub fn decode(payload: &[u8]) -> RawItem {
        let mut b = [0u8; 38];
        let n = payload.len().min(b.len());
        b[..n].copy_from_slice(&payload[..n]);
        let f32at = |i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let i32at = |i: usize| i32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let u16at = |i: usize| u16::from_le_bytes([b[i], b[i + 1]]);
        RawItem {
            params: [f32at(0), f32at(4), f32at(8), f32at(12)],
            x: i32at(16),
            y: i32at(20),
            z: f32at(24),
            seq: u16at(28),
            command: u16at(30),
            target_system: b[32],
            target_component: b[33],
            frame: b[34],
            current: b[35],
            autocontinue: b[36],
            mission_type: b[37],
        }
    }
}

/// Anything that reads as a [`RawItem`] (the typed message, or a raw one).
pub trait ToRaw {
    /// The item's fields as plain numbers.
    fn raw(&self) -> RawItem;
}

impl ToRaw for RawItem {
    fn raw(&self) -> RawItem {
        *self
    }
}

impl ToRaw for MISSION_ITEM_INT_DATA {
    fn raw(&self) -> RawItem {
        RawItem {
            params: [self.param1, self.param2, self.param3, self.param4],
            x: self.x,
            y: self.y,
            z: self.z,
            seq: self.seq,
            command: self.command.to_u16().unwrap_or(u16::MAX),
            target_system: self.target_system,
            target_component: self.target_component,
            frame: self.frame.to_u8().unwrap_or(u8::MAX),
            current: self.current,
            autocontinue: self.autocontinue,
            mission_type: self.mission_type.to_u8().unwrap_or(u8::MAX),
        }
    }
}

/// A received `MISSION_ITEM_INT` as a mission item (command and frame kept as numbers, so a
/// command outside the dialect survives verbatim).
pub fn from_wire(w: &impl ToRaw) -> MissionItem {
    let w = w.raw();
    let s = scale(w.frame);
    MissionItem {
        command: w.command,
        frame: w.frame,
        params: [
            w.params[0] as f64,
            w.params[1] as f64,
            w.params[2] as f64,
            w.params[3] as f64,
            from_int(w.x, s),
            from_int(w.y, s),
            w.z as f64,
        ],
        autocontinue: w.autocontinue != 0,
    }
}

/// The mission item ArduPilot keeps at seq 0: the home position (zeros when unknown; ArduPilot
/// overwrites it with its own home anyway).
pub fn home_item(home: Option<GeoPoint>) -> MissionItem {
    let h = home.unwrap_or(GeoPoint {
        lat: 0.0,
        lon: 0.0,
        alt: 0.0,
    });
    MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, h.lat, h.lon, h.alt)
}

/// True when seq 0 of the MISSION list is the home position on this firmware.
pub fn home_at_seq0(firmware: Firmware, kind: MissionKind) -> bool {
    firmware == Firmware::ArduPilot && kind == MissionKind::Mission
}

/// The items of one list of `mission` as they go on the wire (with ArduPilot's home at seq 0).
pub fn mission_to_wire(
    mission: &Mission,
    kind: MissionKind,
    firmware: Firmware,
    target: Address,
) -> Result<Vec<MISSION_ITEM_INT_DATA>, TransferError> {
    let list = list_of(mission, kind);
    let mut all: Vec<MissionItem> = Vec::with_capacity(list.len() + 1);
    if home_at_seq0(firmware, kind) {
        all.push(home_item(mission.home));
    }
    let shift = jump_shift(firmware, kind);
    all.extend(list.iter().map(|it| renumber_jump(it, shift)));
    if all.len() > u16::MAX as usize {
        return Err(TransferError::InvalidMission {
            reason: format!(
                "{} has {} items, more than MAVLink can count",
                kind.name(),
                all.len()
            ),
        });
    }
    all.iter()
        .enumerate()
        .map(|(i, it)| to_wire(it, i as u16, kind, target))
        .collect()
}

/// How a `DO_JUMP` target changes on the wire. The model numbers jump targets as item index + 1
/// (QGC's doJumpId, the WPL/ArduPilot seq); on the wire the target is the mission seq, which is
/// the same on ArduPilot (home at seq 0) and one less elsewhere (PX4 and generic: seq 0 is the
/// first item).
fn jump_shift(firmware: Firmware, kind: MissionKind) -> f64 {
    if home_at_seq0(firmware, kind) {
        0.0
    } else {
        -1.0
    }
}

/// `item` with a `DO_JUMP` target moved by `shift` (other items unchanged).
fn renumber_jump(item: &MissionItem, shift: f64) -> MissionItem {
    let mut it = *item;
    if it.command == crate::mission::cmd::DO_JUMP && it.params[0].is_finite() {
        it.params[0] += shift;
    }
    it
}

/// The list of `mission` a kind refers to.
pub fn list_of(mission: &Mission, kind: MissionKind) -> &[MissionItem] {
    match kind {
        MissionKind::Mission => &mission.items,
        MissionKind::Fence => &mission.fence,
        MissionKind::Rally => &mission.rally,
    }
}

/// Put downloaded items into `mission` (seq 0 becomes [`Mission::home`] on ArduPilot).
pub fn wire_into_mission(
    mission: &mut Mission,
    kind: MissionKind,
    firmware: Firmware,
    items: &[impl ToRaw],
) {
    let shift = -jump_shift(firmware, kind);
    let mut items: Vec<MissionItem> = items
        .iter()
        .map(|w| renumber_jump(&from_wire(w), shift))
        .collect();
    if home_at_seq0(firmware, kind) && !items.is_empty() {
        let h = items.remove(0);
        if h.lat().is_finite() && h.lon().is_finite() && (h.lat() != 0.0 || h.lon() != 0.0) {
            mission.home = Some(GeoPoint {
                lat: h.lat(),
                lon: h.lon(),
                alt: h.alt(),
            });
        }
    }
    match kind {
        MissionKind::Mission => mission.items = items,
        MissionKind::Fence => mission.fence = items,
        MissionKind::Rally => mission.rally = items,
    }
}

/// `MavMissionType` back to a kind (`None` for ALL).
pub fn kind_of(t: MavMissionType) -> Option<MissionKind> {
    match t {
        MavMissionType::MAV_MISSION_TYPE_MISSION => Some(MissionKind::Mission),
        MavMissionType::MAV_MISSION_TYPE_FENCE => Some(MissionKind::Fence),
        MavMissionType::MAV_MISSION_TYPE_RALLY => Some(MissionKind::Rally),
        MavMissionType::MAV_MISSION_TYPE_ALL => None,
    }
}

#[cfg(test)]
mod jump_tests {
    use super::*;
    use crate::mission::{cmd, frame};

    fn jump_mission() -> Mission {
        let wp = MissionItem::nav(cmd::NAV_WAYPOINT, frame::GLOBAL, 47.0, 8.0, 500.0);
        let mut jump = MissionItem {
            command: cmd::DO_JUMP,
            frame: frame::MISSION,
            params: [1.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            autocontinue: true,
        };
        jump.params[0] = 1.0; // back to the first item (doJumpId 1)
        Mission {
            items: vec![wp, wp, jump],
            ..Mission::default()
        }
    }

    fn wire_jump_target(firmware: Firmware) -> f32 {
        let target = Address {
            system: 1,
            component: 1,
        };
        let w = mission_to_wire(&jump_mission(), MissionKind::Mission, firmware, target).unwrap();
        w.last().unwrap().param1
    }

    #[test]
    fn do_jump_targets_are_mission_seqs_on_the_wire() {
        // PX4/generic: the first item is seq 0; ArduPilot: home is seq 0, the first item seq 1.
        assert_eq!(wire_jump_target(Firmware::Px4) as i32, 0);
        assert_eq!(wire_jump_target(Firmware::Generic) as i32, 0);
        assert_eq!(wire_jump_target(Firmware::ArduPilot) as i32, 1);
    }

    #[test]
    fn do_jump_targets_round_trip_through_the_wire() {
        for fw in [Firmware::Px4, Firmware::Generic, Firmware::ArduPilot] {
            let target = Address {
                system: 1,
                component: 1,
            };
            let m = jump_mission();
            let wire = mission_to_wire(&m, MissionKind::Mission, fw, target).unwrap();
            let mut back = Mission::default();
            wire_into_mission(&mut back, MissionKind::Mission, fw, &wire);
            assert_eq!(back.items.len(), 3, "{fw:?}");
            assert_eq!(back.items[2].params[0] as i32, 1, "{fw:?}");
        }
    }
}
