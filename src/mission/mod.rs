//! The single mission model shared by the planner output, the file formats and the link.
//!
//! A [`Mission`] is what QGroundControl calls a plan: mission items plus optional geofence and
//! rally items, a planned home position, and the firmware/vehicle it is meant for. Items carry
//! their MAVLink frame and command numbers and the seven `params` exactly as a `.plan` file or a
//! `MISSION_ITEM_INT` does (params 5/6/7 are latitude, longitude, altitude for positional
//! commands; `NaN` means "unset", written as `null` in `.plan`).
//!
//! The home position is **not** an item here: QGC's `.plan` keeps it in `plannedHomePosition`,
//! QGC WPL puts it on line 0, and ArduPilot holds it at mission seq 0. Readers and the link map
//! those to and from [`Mission::home`].
//!
//! Submodules: [`io`] (read/write by extension), [`build`] (spline to altitude-safe waypoints),
//! [`check`] (leg-by-leg terrain check of any mission), [`validate`] (the value checks shared by
//! readers, writers and the link: [`Mission::validate_sendable`] before anything is sent); the
//! formats behind [`io`], each depending on this model only (plus the shared `json` writer and
//! [`export`] helpers): [`qgc_plan`] (QGroundControl `.plan`), [`wpl`] (QGC WPL 110
//! `.waypoints`), [`geojson`] and [`kml`] (export only).

pub mod build;
pub mod check;
pub mod endurance;
pub mod export;
pub mod geojson;
pub mod io;
mod json;
pub mod kml;
pub mod qgc_plan;
pub mod validate;
pub mod wpl;

/// MAV_CMD numbers used by terraplan.
pub mod cmd {
    /// MAV_CMD_NAV_WAYPOINT.
    pub const NAV_WAYPOINT: u16 = 16;
    /// MAV_CMD_NAV_LOITER_UNLIM.
    pub const NAV_LOITER_UNLIM: u16 = 17;
    /// MAV_CMD_NAV_LOITER_TURNS.
    pub const NAV_LOITER_TURNS: u16 = 18;
    /// MAV_CMD_NAV_LOITER_TIME.
    pub const NAV_LOITER_TIME: u16 = 19;
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// MAV_CMD_NAV_LAND.
    pub const NAV_LAND: u16 = 21;
    /// MAV_CMD_NAV_TAKEOFF.
    pub const NAV_TAKEOFF: u16 = 22;
    /// MAV_CMD_NAV_LOITER_TO_ALT.
    pub const NAV_LOITER_TO_ALT: u16 = 31;
    /// MAV_CMD_NAV_SPLINE_WAYPOINT.
    pub const NAV_SPLINE_WAYPOINT: u16 = 82;
    /// MAV_CMD_NAV_VTOL_TAKEOFF.
    pub const NAV_VTOL_TAKEOFF: u16 = 84;
    /// MAV_CMD_NAV_VTOL_LAND.
    pub const NAV_VTOL_LAND: u16 = 85;
    /// MAV_CMD_DO_JUMP.
    pub const DO_JUMP: u16 = 177;
    /// MAV_CMD_DO_CHANGE_SPEED.
    pub const DO_CHANGE_SPEED: u16 = 178;
    /// MAV_CMD_DO_MOUNT_CONTROL (param1 pitch deg, param2 roll, param3 yaw, param7 mount mode).
    pub const DO_MOUNT_CONTROL: u16 = 205;
    /// MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW (param1 pitch deg, param2 yaw, param3/4 rates,
    /// param5 flags, param7 gimbal device id).
    pub const DO_GIMBAL_MANAGER_PITCHYAW: u16 = 1000;
    /// MAV_CMD_IMAGE_START_CAPTURE (param1 camera id, 0 = all; param2 interval s; param3
    /// number of images; param4 capture sequence number for a single image).
    pub const IMAGE_START_CAPTURE: u16 = 2000;
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION.
    pub const NAV_FENCE_POLYGON_VERTEX_INCLUSION: u16 = 5001;
    /// MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION.
    pub const NAV_FENCE_POLYGON_VERTEX_EXCLUSION: u16 = 5002;
    /// MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION (radius in param1).
    pub const NAV_FENCE_CIRCLE_INCLUSION: u16 = 5003;
    /// MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION (radius in param1).
    pub const NAV_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
    /// MAV_CMD_NAV_RALLY_POINT.
    pub const NAV_RALLY_POINT: u16 = 5100;

    /// The MAVLink name of a command terraplan knows, without the `MAV_CMD_` prefix
    /// (`"NAV_WAYPOINT"`); `None` for others. The one command-name table: labels in reports
    /// and exports are made from it.
    pub fn name(command: u16) -> Option<&'static str> {
        Some(match command {
            NAV_WAYPOINT => "NAV_WAYPOINT",
            NAV_LOITER_UNLIM => "NAV_LOITER_UNLIM",
            NAV_LOITER_TURNS => "NAV_LOITER_TURNS",
            NAV_LOITER_TIME => "NAV_LOITER_TIME",
            NAV_RETURN_TO_LAUNCH => "NAV_RETURN_TO_LAUNCH",
            NAV_LAND => "NAV_LAND",
            NAV_TAKEOFF => "NAV_TAKEOFF",
            NAV_LOITER_TO_ALT => "NAV_LOITER_TO_ALT",
            NAV_SPLINE_WAYPOINT => "NAV_SPLINE_WAYPOINT",
            NAV_VTOL_TAKEOFF => "NAV_VTOL_TAKEOFF",
            NAV_VTOL_LAND => "NAV_VTOL_LAND",
            DO_JUMP => "DO_JUMP",
            DO_CHANGE_SPEED => "DO_CHANGE_SPEED",
            IMAGE_START_CAPTURE => "IMAGE_START_CAPTURE",
            DO_MOUNT_CONTROL => "DO_MOUNT_CONTROL",
            DO_GIMBAL_MANAGER_PITCHYAW => "DO_GIMBAL_MANAGER_PITCHYAW",
            NAV_FENCE_POLYGON_VERTEX_INCLUSION => "NAV_FENCE_POLYGON_VERTEX_INCLUSION",
            NAV_FENCE_POLYGON_VERTEX_EXCLUSION => "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
            NAV_FENCE_CIRCLE_INCLUSION => "NAV_FENCE_CIRCLE_INCLUSION",
            NAV_FENCE_CIRCLE_EXCLUSION => "NAV_FENCE_CIRCLE_EXCLUSION",
            NAV_RALLY_POINT => "NAV_RALLY_POINT",
            _ => return None,
        })
    }

    /// [`name`], or `"MAV_CMD <n>"` for a command terraplan has no name for.
    pub fn label(command: u16) -> String {
        name(command).map_or_else(|| format!("MAV_CMD {command}"), str::to_string)
    }

    /// True for the geofence commands (polygon vertices and circles, 5001-5004).
    pub fn is_fence(command: u16) -> bool {
        matches!(
            command,
            NAV_FENCE_POLYGON_VERTEX_INCLUSION
                | NAV_FENCE_POLYGON_VERTEX_EXCLUSION
                | NAV_FENCE_CIRCLE_INCLUSION
                | NAV_FENCE_CIRCLE_EXCLUSION
        )
    }

    /// True for commands whose params 5/6/7 are a position the vehicle flies to or over.
    pub fn has_position(command: u16) -> bool {
        matches!(
            command,
            NAV_WAYPOINT
                | NAV_LOITER_UNLIM
                | NAV_LOITER_TURNS
                | NAV_LOITER_TIME
                | NAV_LAND
                | NAV_TAKEOFF
                | NAV_LOITER_TO_ALT
                | NAV_SPLINE_WAYPOINT
                | NAV_VTOL_TAKEOFF
                | NAV_VTOL_LAND
                | NAV_FENCE_POLYGON_VERTEX_INCLUSION
                | NAV_RALLY_POINT
        )
    }
}

/// MAV_FRAME numbers used by terraplan.
pub mod frame {
    /// MAV_FRAME_GLOBAL: altitude AMSL.
    pub const GLOBAL: u8 = 0;
    /// MAV_FRAME_MISSION: params are not a position.
    pub const MISSION: u8 = 2;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT: altitude above home.
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// MAV_FRAME_GLOBAL_INT (deprecated alias of GLOBAL for *_INT messages).
    pub const GLOBAL_INT: u8 = 5;
    /// MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (deprecated alias of 3).
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
    /// MAV_FRAME_GLOBAL_TERRAIN_ALT: altitude above terrain.
    pub const GLOBAL_TERRAIN_ALT: u8 = 10;
    /// MAV_FRAME_GLOBAL_TERRAIN_ALT_INT (deprecated alias of 10).
    pub const GLOBAL_TERRAIN_ALT_INT: u8 = 11;

    /// True for the global frames, whose params 5/6 are latitude/longitude (`x`/`y` on the wire
    /// are degrees x 1e7).
    pub fn is_global(f: u8) -> bool {
        matches!(
            normalise(f),
            GLOBAL | GLOBAL_RELATIVE_ALT | GLOBAL_TERRAIN_ALT
        )
    }

    /// True for the local (metric) frames, whose `x`/`y` on the wire are metres x 1e4.
    pub fn is_local(f: u8) -> bool {
        matches!(f, 1 | 4 | 7 | 8 | 9 | 20 | 21)
    }

    /// Map the deprecated `_INT` aliases to their base frame, as vehicles do (5->0, 6->3, 11->10).
    pub fn normalise(f: u8) -> u8 {
        match f {
            GLOBAL_INT => GLOBAL,
            GLOBAL_RELATIVE_ALT_INT => GLOBAL_RELATIVE_ALT,
            GLOBAL_TERRAIN_ALT_INT => GLOBAL_TERRAIN_ALT,
            other => other,
        }
    }
}

/// Which autopilot firmware a mission targets (MAV_AUTOPILOT numbers in parentheses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Firmware {
    /// Generic MAVLink autopilot (0).
    #[default]
    Generic,
    /// ArduPilot (3).
    ArduPilot,
    /// PX4 (12).
    Px4,
}

impl Firmware {
    /// The MAV_AUTOPILOT number (QGC's `firmwareType`).
    pub fn mav_autopilot(self) -> u8 {
        match self {
            Firmware::Generic => 0,
            Firmware::ArduPilot => 3,
            Firmware::Px4 => 12,
        }
    }
    /// From a MAV_AUTOPILOT number; unknown numbers are generic.
    pub fn from_mav_autopilot(n: u8) -> Self {
        match n {
            3 => Firmware::ArduPilot,
            12 => Firmware::Px4,
            _ => Firmware::Generic,
        }
    }
}

/// Which kind of vehicle a mission targets (MAV_TYPE numbers in parentheses).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Vehicle {
    /// Multicopter (MAV_TYPE_QUADROTOR, 2).
    #[default]
    Copter,
    /// Fixed wing (MAV_TYPE_FIXED_WING, 1).
    Plane,
    /// Any other MAV_TYPE, kept as read.
    Other(u8),
}

impl Vehicle {
    /// The MAV_TYPE number (QGC's `vehicleType`).
    pub fn mav_type(self) -> u8 {
        match self {
            Vehicle::Copter => 2,
            Vehicle::Plane => 1,
            Vehicle::Other(n) => n,
        }
    }
    /// From a MAV_TYPE number.
    pub fn from_mav_type(n: u8) -> Self {
        match n {
            2 => Vehicle::Copter,
            1 => Vehicle::Plane,
            other => Vehicle::Other(other),
        }
    }
}

/// True when a latitude/longitude pair means "where the vehicle is" rather than a place: 0,0
/// (ArduPilot's takeoff or land here, a home that is not set) or unset (non-finite). The one
/// rule of `check`'s walk and of the flight-time estimate.
pub fn means_here(lat: f64, lon: f64) -> bool {
    !(lat.is_finite() && lon.is_finite()) || (lat == 0.0 && lon == 0.0)
}

/// A geographic position with an altitude in metres AMSL.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeoPoint {
    /// Latitude, degrees.
    pub lat: f64,
    /// Longitude, degrees.
    pub lon: f64,
    /// Altitude, metres AMSL.
    pub alt: f64,
}

/// One mission item, as in a `.plan` `SimpleItem` or a `MISSION_ITEM_INT`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MissionItem {
    /// MAV_CMD number.
    pub command: u16,
    /// MAV_FRAME number.
    pub frame: u8,
    /// param1..param7; for positional commands 5/6/7 are lat (deg), lon (deg), altitude (m, in
    /// `frame`). `NaN` = unset.
    pub params: [f64; 7],
    /// Continue to the next item automatically.
    pub autocontinue: bool,
}

impl MissionItem {
    /// A positional item (waypoint, takeoff, land, ...) with params 1-4 zero.
    pub fn nav(command: u16, frame: u8, lat: f64, lon: f64, alt: f64) -> Self {
        MissionItem {
            command,
            frame,
            params: [0.0, 0.0, 0.0, 0.0, lat, lon, alt],
            autocontinue: true,
        }
    }
    /// Latitude (param5).
    pub fn lat(&self) -> f64 {
        self.params[4]
    }
    /// Longitude (param6).
    pub fn lon(&self) -> f64 {
        self.params[5]
    }
    /// Altitude in the item's frame (param7).
    pub fn alt(&self) -> f64 {
        self.params[6]
    }
    /// A DO_JUMP's target as a 0-based index into a mission of `count` items (param1 is the
    /// 1-based item number), `None` when param1 names no item.
    pub fn jump_target(&self, count: usize) -> Option<usize> {
        let t = self.params[0];
        (t.fract() == 0.0 && t >= 1.0 && t <= count as f64).then(|| t as usize - 1)
    }
    /// True when the item is a position the vehicle flies to (and lat/lon are set).
    pub fn is_positional(&self) -> bool {
        cmd::has_position(self.command)
            && self.command != cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
            && self.command != cmd::NAV_RALLY_POINT
            && self.lat().is_finite()
            && self.lon().is_finite()
    }
}

/// A whole mission: items, optional fence and rally items, home, target firmware and vehicle.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Mission {
    /// Target firmware.
    pub firmware: Firmware,
    /// Target vehicle type.
    pub vehicle: Vehicle,
    /// Planned home / launch position (altitude AMSL), when known.
    pub home: Option<GeoPoint>,
    /// Cruise speed, m/s (QGC `cruiseSpeed`).
    pub cruise_speed: Option<f64>,
    /// Hover speed, m/s (QGC `hoverSpeed`).
    pub hover_speed: Option<f64>,
    /// Mission items (MAV_MISSION_TYPE_MISSION), home excluded.
    pub items: Vec<MissionItem>,
    /// Geofence items (MAV_MISSION_TYPE_FENCE).
    pub fence: Vec<MissionItem>,
    /// Rally items (MAV_MISSION_TYPE_RALLY).
    pub rally: Vec<MissionItem>,
}

/// A planned closed route in the local frame, ready to become a flyable mission
/// ([`build`]). Produced by `terraplan plan`.
pub struct PlannedRoute<'a> {
    /// The ground in local metres (heights AMSL).
    pub terrain: &'a dyn crate::terrain::Terrain,
    /// The local frame the coordinates are in.
    pub frame: &'a crate::geodesy::LocalFrame,
    /// The closed spline, densely sampled (local metres; last point does not repeat the first).
    pub path: Vec<[f64; 2]>,
    /// Checkpoints in local metres, input order.
    pub checkpoints: Vec<[f64; 2]>,
    /// Checkpoint tour (indices into `checkpoints`).
    pub order: Vec<usize>,
    /// Flight altitude / ceiling, metres AMSL.
    pub ceiling: f64,
    /// Required clearance above terrain, metres.
    pub clearance: f64,
    /// Camera radius, metres.
    pub radius: f64,
}
