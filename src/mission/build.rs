//! Spline to altitude-safe waypoints, and the mission layout around them (issue 4).
//!
//! An autopilot flies straight legs between waypoints, not the planner's spline. [`build`]
//! chooses waypoints among the spline samples of a [`PlannedRoute`] so that every straight leg
//!
//! * keeps at least the clearance `Sd` above the ground along its whole length, judged with
//!   [`Terrain::max_height_on_segment`] (conservative over every cell the leg crosses);
//! * stays within a maximum horizontal deviation of the spline;
//! * still passes every checkpoint within the camera radius `Rc`,
//!
//! using as few waypoints as a greedy farthest-safe-point scan finds. When even the shortest
//! legs between consecutive spline samples break one of these rules, it returns
//! [`BuildError::Infeasible`] naming where: it never produces an unsafe mission silently.
//!
//! The mission around the tour is: home (launch point), a takeoff (climb) to the flight altitude
//! above home, a leg to the tour point nearest home, the closed tour starting and ending there,
//! a waypoint back above home, then land or RTL. The legs to and from home are checked like the
//! others.
//!
//! Safety margins: the build demands `Sd + margin` ([`BuildOptions::margin`], 0.5 m by default)
//! so that the independent check of the written mission ([`super::check`], which walks legs in
//! latitude/longitude in half-cell pieces) agrees with it; `cli::flight::after_plan` runs that
//! check as the final guard and only writes files that pass it.
//!
//! Terrain following ([`BuildOptions::terrain_follow`]): the waypoints are chosen as above (so
//! every leg is safe at the ceiling), legs are capped at [`BuildOptions::max_leg`], and each
//! waypoint flies AGL above the highest ground of its two legs, capped by the ceiling and
//! raised where the climb-rate limit requires; since both ends of every leg are at least that
//! high, the sloped legs keep the clearance too (and are checked again).
//!
//! Not implemented: MAV_CMD_NAV_SPLINE_WAYPOINT (refused, because the curve ArduPilot flies
//! between spline waypoints is not modelled and so could not be checked).

use crate::geodesy::planar_dist as dist;
use crate::geodesy::LocalFrame;
use crate::mission::check::TOLERANCE_M;
use crate::mission::{cmd, frame, Firmware, GeoPoint, Mission, MissionItem, PlannedRoute, Vehicle};
use crate::terrain::Terrain;

/// Altitude frame of the written mission items.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AltFrame {
    /// Metres above mean sea level (MAV_FRAME_GLOBAL, 0): works on PX4 and ArduPilot.
    #[default]
    Amsl,
    /// Metres above home (MAV_FRAME_GLOBAL_RELATIVE_ALT, 3), using the DEM height at home.
    Relative,
    /// Metres above terrain (MAV_FRAME_GLOBAL_TERRAIN_ALT, 10); ArduPilot only.
    Terrain,
}

impl AltFrame {
    /// The MAV_FRAME number written into the items.
    pub fn mav_frame(self) -> u8 {
        match self {
            AltFrame::Amsl => frame::GLOBAL,
            AltFrame::Relative => frame::GLOBAL_RELATIVE_ALT,
            AltFrame::Terrain => frame::GLOBAL_TERRAIN_ALT,
        }
    }
}

/// What the vehicle does after the waypoint back above home.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndAction {
    /// MAV_CMD_NAV_LAND at home.
    Land,
    /// MAV_CMD_NAV_RETURN_TO_LAUNCH.
    Rtl,
}

/// Largest `--hover`, seconds (an hour; ArduPilot keeps the hold time in a `uint16_t`).
pub const MAX_HOVER_S: f64 = 3600.0;

/// Photo stops closer than this to a waypoint use that waypoint instead of a new one, metres.
const STOP_SNAP_M: f64 = 1.0;

/// Where checkpoint `k` is photographed: at fraction `t` of the leg `xy[leg] -> xy[leg + 1]`
/// (the point of that leg nearest the checkpoint, over all legs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stop {
    leg: usize,
    t: f64,
    k: usize,
}

/// The photo stop of every checkpoint on the horizontal path `xy` (home, tour..., home):
/// the nearest point of the nearest leg, snapped to a leg end within [`STOP_SNAP_M`]; a stop at
/// the end of a leg is the start of the next one. Sorted along the path.
fn photo_stops(xy: &[[f64; 2]], checkpoints: &[[f64; 2]]) -> Vec<Stop> {
    let last_leg = xy.len().saturating_sub(2);
    let mut stops: Vec<Stop> = checkpoints
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let mut best = (0usize, f64::INFINITY);
            for a in 0..xy.len() - 1 {
                let d = point_segment_distance(c, xy[a], xy[a + 1]);
                if d < best.1 {
                    best = (a, d);
                }
            }
            let (a, b) = (xy[best.0], xy[best.0 + 1]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            let len = len2.sqrt();
            let mut t = if len2 > 0.0 {
                (((c[0] - a[0]) * dx + (c[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            if t * len < STOP_SNAP_M {
                t = 0.0;
            } else if (1.0 - t) * len < STOP_SNAP_M {
                t = 1.0;
            }
            let mut leg = best.0;
            if t >= 1.0 && leg < last_leg {
                leg += 1;
                t = 0.0;
            }
            Stop { leg, t, k }
        })
        .collect();
    stops.sort_by(|x, y| (x.leg, x.t, x.k).partial_cmp(&(y.leg, y.t, y.k)).unwrap());
    stops
}

/// The camera item for the `seq`-th photo (1-based: MAVLink's capture sequence number).
fn camera_item(seq: usize) -> MissionItem {
    MissionItem {
        command: cmd::IMAGE_START_CAPTURE,
        frame: frame::MISSION,
        // all cameras, no interval, one image, its sequence number
        params: [0.0, 0.0, 1.0, seq as f64, 0.0, 0.0, 0.0],
        autocontinue: true,
    }
}

/// The gimbal item after the takeoff (`--gimbal-pitch DEG`).
///
/// * ArduPilot: MAV_CMD_DO_MOUNT_CONTROL with param1 the pitch, roll and yaw 0 and param7
///   MAV_MOUNT_MODE_MAVLINK_TARGETING (2); ArduPilot's mission list has DO_MOUNT_CONTROL
///   ("Mission command to control a camera or antenna mount"), and its gimbal page
///   (ardupilot.org/dev/docs/mavlink-gimbal-mount.html) sets the mode through param7.
/// * PX4 and generic: MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW (the MAVLink Gimbal v2 command that
///   superseded DO_MOUNT_CONTROL in 2020; PX4's gimbal manager runs it in missions) with
///   param1 the pitch, param2 yaw 0, rates NaN (not set), flags 0, param7 0 (the primary
///   gimbal).
pub fn gimbal_item(firmware: Firmware, pitch_deg: f64) -> MissionItem {
    match firmware {
        Firmware::ArduPilot => MissionItem {
            command: cmd::DO_MOUNT_CONTROL,
            frame: frame::MISSION,
            params: [pitch_deg, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0],
            autocontinue: true,
        },
        _ => MissionItem {
            command: cmd::DO_GIMBAL_MANAGER_PITCHYAW,
            frame: frame::MISSION,
            params: [pitch_deg, 0.0, f64::NAN, f64::NAN, 0.0, 0.0, 0.0],
            autocontinue: true,
        },
    }
}

/// What the mission does at each checkpoint (`--camera`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraAction {
    /// One MAV_CMD_IMAGE_START_CAPTURE (all cameras, one image, its own sequence number)
    /// after the waypoint of each checkpoint. ArduPilot runs it in `AP_Mission::
    /// start_command_camera` (`total_num_images == 1`: `take_picture`), PX4 and MAVSDK
    /// forward it to the camera.
    Photo,
    /// No camera items.
    None,
}

/// Options of the discretisation and the mission layout.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// Launch point `(lat, lon)`; `None` = the first checkpoint of the tour.
    pub home: Option<(f64, f64)>,
    /// Vehicle type.
    pub vehicle: Vehicle,
    /// Target firmware.
    pub firmware: Firmware,
    /// Altitude frame of the items.
    pub frame: AltFrame,
    /// Largest horizontal distance of the spline from the straight legs, metres.
    pub max_deviation: f64,
    /// Terrain-following mode: fly at this height above the terrain (>= clearance), capped by
    /// the ceiling; `None` = constant altitude at the ceiling (the paper's model).
    pub terrain_follow: Option<f64>,
    /// Largest climb or descent rate in terrain-following mode, m/s (with `cruise_speed` it
    /// limits the slope of a leg).
    pub climb_rate: f64,
    /// Longest leg in terrain-following mode, metres (so the altitude can follow the ground).
    pub max_leg: f64,
    /// Emit MAV_CMD_NAV_SPLINE_WAYPOINT (ArduPilot copter). Not supported yet: refused.
    pub spline_waypoints: bool,
    /// Land or RTL at the end; `None` = land for a copter, RTL for a plane.
    pub end: Option<EndAction>,
    /// Cruise speed, m/s.
    pub cruise_speed: f64,
    /// Hover speed, m/s.
    pub hover_speed: f64,
    /// Takeoff pitch for a plane, degrees (NAV_TAKEOFF param1).
    pub takeoff_pitch: f64,
    /// Extra clearance the discretisation demands beyond the required one, metres, so that an
    /// independent check (other sampling, lat/lon-straight legs, file rounding) agrees.
    pub margin: f64,
    /// Camera action at each checkpoint's waypoint.
    pub camera: CameraAction,
    /// Hold time at each checkpoint's waypoint, seconds (NAV_WAYPOINT param1, copters only;
    /// 0 = fly through).
    pub hover: f64,
    /// Gimbal pitch set once after the takeoff, degrees (-90 = straight down; `None` = no
    /// gimbal item): MAV_CMD_DO_MOUNT_CONTROL for ArduPilot, else
    /// MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW ([`gimbal_item`]).
    pub gimbal_pitch: Option<f64>,
    /// How many of the route's checkpoints (the first ones) get a photo stop; `None` = all.
    /// A sortie's planning problem appends home and, for tiny sorties, helper points to its
    /// checkpoints: they are flown through but not photographed.
    pub photo_points: Option<usize>,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            home: None,
            vehicle: Vehicle::Copter,
            firmware: Firmware::Generic,
            frame: AltFrame::Amsl,
            max_deviation: 20.0,
            terrain_follow: None,
            climb_rate: 3.0,
            max_leg: 250.0,
            spline_waypoints: false,
            end: None,
            cruise_speed: 15.0,
            hover_speed: 5.0,
            takeoff_pitch: 15.0,
            margin: 0.5,
            camera: CameraAction::Photo,
            hover: 0.0,
            gimbal_pitch: None,
            photo_points: None,
        }
    }
}

impl BuildOptions {
    /// The checks the options pass on their own, before any route exists (a caller can run
    /// them before planning, so a bad flag costs no plan and writes nothing); [`build`] runs
    /// them too.
    pub fn validate(&self) -> Result<(), BuildError> {
        let bad = |reason: String| Err(BuildError::BadInput { reason });
        if let Some(p) = self.gimbal_pitch {
            if !(p.is_finite() && (-90.0..=90.0).contains(&p)) {
                return bad(format!(
                    "--gimbal-pitch must be between -90 (down) and 90 degrees, got {p}"
                ));
            }
        }
        if !(self.max_deviation.is_finite() && self.max_deviation > 0.0) {
            return bad(format!(
                "--max-deviation must be > 0, got {}",
                self.max_deviation
            ));
        }
        for (name, v) in [
            ("--cruise-speed", self.cruise_speed),
            ("--hover-speed", self.hover_speed),
            ("--climb-rate", self.climb_rate),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be > 0, got {v}"));
            }
        }
        if !(self.takeoff_pitch.is_finite()
            && self.takeoff_pitch > 0.0
            && self.takeoff_pitch < 90.0)
        {
            return bad(format!(
                "--takeoff-pitch must be between 0 and 90 degrees, got {}",
                self.takeoff_pitch
            ));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return bad(format!(
                "the build margin must be >= 0, got {}",
                self.margin
            ));
        }
        if self.terrain_follow.is_some() && !(self.max_leg.is_finite() && self.max_leg > 0.0) {
            return bad(format!("the longest leg must be > 0, got {}", self.max_leg));
        }
        if !(self.hover.is_finite() && (0.0..=MAX_HOVER_S).contains(&self.hover)) {
            return bad(format!(
                "--hover must be between 0 and {MAX_HOVER_S} seconds, got {}",
                self.hover
            ));
        }
        if self.hover > 0.0 && self.vehicle == Vehicle::Plane {
            return bad(format!(
                "--hover {}: a plane cannot hold position over a checkpoint (NAV_WAYPOINT's \
                 hold time is for rotary wings, and a loiter circle would leave the checked \
                 path); use --hover only with --vehicle copter",
                self.hover
            ));
        }
        Ok(())
    }
}

/// Why no mission was built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BuildError {
    /// No safe discretisation exists (the route itself is unsafe or misses a checkpoint).
    #[error("no safe mission: {reason}")]
    Infeasible {
        /// What is impossible, and where.
        reason: String,
        /// Where to mark it on the map (local metres).
        at: Vec<[f64; 2]>,
    },
    /// The route or the options are invalid (NaN, too few samples, home off the DEM, ...).
    #[error("{reason}")]
    BadInput {
        /// What is wrong.
        reason: String,
    },
    /// The combination of options is not supported (e.g. terrain frame on PX4).
    #[error("unsupported options: {reason}")]
    Unsupported {
        /// What is refused and why.
        reason: String,
    },
}

/// One point of the flown path in local metres with its altitude AMSL.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LocalPoint {
    /// East, north metres in the route's local frame.
    pub xy: [f64; 2],
    /// Altitude, metres AMSL.
    pub alt: f64,
}

/// A built mission with the geometry behind it (for pictures and reports).
#[derive(Debug, Clone)]
pub struct Built {
    /// The mission to write and upload.
    pub mission: Mission,
    /// Home in local metres.
    pub home_xy: [f64; 2],
    /// Ground height at home, metres AMSL (from the terrain).
    pub home_ground: f64,
    /// The whole flown path from home (on the ground) back to home (on the ground).
    pub flown: Vec<LocalPoint>,
    /// Indices into `flown` that are the closed tour (first and last are the tour start).
    pub tour: std::ops::Range<usize>,
    /// Smallest clearance over all airborne legs, metres (conservative, as judged by the build).
    pub min_clearance: f64,
    /// Largest horizontal deviation of the spline from its legs, metres.
    pub max_deviation: f64,
    /// A plane's take-off climb: the headings on which it clears the terrain (`None` for
    /// other vehicles, which climb vertically above home).
    pub climb_out: Option<ClimbOut>,
}

/// The headings on which a plane's take-off climb from home clears the terrain (beyond the
/// paper). NAV_TAKEOFF climbs on the heading the plane happens to point, at least at its
/// pitch, to the flight altitude; the mission cannot choose the heading, so every heading
/// is tried and the clear ones are reported for the pilot to take off on.
#[derive(Debug, Clone, PartialEq)]
pub struct ClimbOut {
    /// The climb's pitch, degrees (NAV_TAKEOFF's minimum pitch).
    pub pitch_deg: f64,
    /// Horizontal distance of the climb to the take-off altitude, metres.
    pub distance: f64,
    /// For each heading `k * 360 / n` degrees (clockwise from north), whether it is clear.
    pub clear: Vec<bool>,
}

impl ClimbOut {
    /// Headings checked, degrees apart.
    pub const STEP_DEG: f64 = 5.0;

    /// The clear headings as sectors `[from, to]` in degrees, clockwise (a sector across north
    /// has `from > to`); one `[0, 360]` when every heading is clear.
    pub fn sectors(&self) -> Vec<[f64; 2]> {
        let n = self.clear.len();
        let Some(blocked) = self.clear.iter().position(|&c| !c) else {
            return vec![[0.0, 360.0]];
        };
        let step = 360.0 / n as f64;
        // Start just after a blocked heading and end on it, so every sector closes in the
        // loop and none is split at the start.
        let start = blocked + 1;
        let mut out = Vec::new();
        let mut run: Option<usize> = None;
        for o in 0..n {
            let k = (start + o) % n;
            match (self.clear[k], run) {
                (true, None) => run = Some(k),
                (false, Some(a)) => {
                    out.push([a as f64 * step, ((k + n - 1) % n) as f64 * step]);
                    run = None;
                }
                _ => {}
            }
        }
        out
    }

    /// One line for the pilot.
    pub fn describe(&self) -> String {
        let what = format!(
            "take-off climb at {:.0} deg pitch reaches the flight altitude {:.0} m from home",
            self.pitch_deg, self.distance
        );
        let sectors = self.sectors();
        if sectors.is_empty() {
            format!(
                "WARNING: {what}, and no heading clears the terrain on the way; take off \
                 elsewhere (--home) or climb over home first"
            )
        } else if self.clear.iter().all(|&c| c) {
            format!("{what}; every heading clears the terrain")
        } else {
            let list: Vec<String> = sectors
                .iter()
                .map(|[a, b]| {
                    if (a - b).abs() < 1e-9 {
                        format!("{a:03.0}")
                    } else {
                        format!("{a:03.0}-{b:03.0}")
                    }
                })
                .collect();
            format!(
                "{what}; it clears the terrain only on headings {} deg (each range clockwise; take \
                 off on one of them)",
                list.join(", ")
            )
        }
    }
}

/// The take-off `climb` ([`Climb`]) on every heading [`ClimbOut::STEP_DEG`] apart, sampled
/// every half terrain cell: a heading is clear when the ground stays below the climb line by
/// `min(clearance, climb so far / 2)` (the margin grows from nothing at the start of the climb
/// to the clearance, as an obstacle clearance surface lies below the climb gradient). Ground
/// off the DEM or over a void blocks the heading.
pub fn climb_out(terrain: &dyn Terrain, climb: &Climb) -> ClimbOut {
    climb_out_on(
        |p| terrain.height(p[0], p[1]),
        terrain.cell_size() * 0.5,
        climb,
    )
}

/// A take-off climb: from `home` (local metres, ground `home_ground` AMSL) to `alt` AMSL at
/// `pitch_deg`, keeping `clearance` once the climb has gained twice that.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Climb {
    /// Where it starts, local metres.
    pub home: [f64; 2],
    /// Ground at home, metres AMSL.
    pub home_ground: f64,
    /// The take-off altitude, metres AMSL.
    pub alt: f64,
    /// Pitch, degrees.
    pub pitch_deg: f64,
    /// Required clearance, metres.
    pub clearance: f64,
}

/// [`climb_out`] on any ground `height` (local metres), sampled every `step` metres.
pub fn climb_out_on(
    height: impl Fn([f64; 2]) -> Option<f64>,
    step: f64,
    climb: &Climb,
) -> ClimbOut {
    let Climb {
        home,
        home_ground,
        alt,
        pitch_deg,
        clearance: sd,
    } = *climb;
    let tan = pitch_deg.to_radians().tan().max(1e-6);
    let distance = ((alt - home_ground) / tan).max(0.0);
    let step = step.max(1e-3);
    let n = (360.0 / ClimbOut::STEP_DEG).round() as usize;
    let samples = (distance / step).ceil() as usize;
    let clear = (0..n)
        .map(|k| {
            let th = (k as f64 * ClimbOut::STEP_DEG).to_radians();
            let dir = [th.sin(), th.cos()];
            (1..=samples).all(|i| {
                let r = (i as f64 * step).min(distance);
                let climb = r * tan;
                height([home[0] + r * dir[0], home[1] + r * dir[1]])
                    .is_some_and(|g| g <= home_ground + climb - sd.min(0.5 * climb))
            })
        })
        .collect();
    ClimbOut {
        pitch_deg,
        distance,
        clear,
    }
}

fn mid(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]
}

/// Horizontal distance from `p` to the segment `a -> b`.
pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let l2 = d[0] * d[0] + d[1] * d[1];
    let t = if l2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * d[0], a[1] + t * d[1]])
}

/// Smallest clearance of the straight leg `a -> b` flown with altitude varying linearly from
/// `alt_a` to `alt_b`: the leg is cut into pieces no longer than `cell` and each piece counts
/// at its lower end against the conservative maximum ground height over the piece. `None` when
/// any part of the leg is outside the terrain or over a void.
pub fn leg_clearance(
    terrain: &dyn Terrain,
    a: [f64; 2],
    b: [f64; 2],
    alt_a: f64,
    alt_b: f64,
) -> Option<f64> {
    if (alt_a - alt_b).abs() <= 1e-9 {
        return terrain
            .max_height_on_segment(a, b)
            .map(|h| alt_a.min(alt_b) - h);
    }
    let len = dist(a, b);
    let step = terrain.cell_size().max(1e-6);
    let n = ((len / step).ceil() as usize).clamp(1, 100_000);
    let mut worst = f64::INFINITY;
    for k in 0..n {
        let t0 = k as f64 / n as f64;
        let t1 = (k + 1) as f64 / n as f64;
        let p0 = [a[0] + t0 * (b[0] - a[0]), a[1] + t0 * (b[1] - a[1])];
        let p1 = [a[0] + t1 * (b[0] - a[0]), a[1] + t1 * (b[1] - a[1])];
        let low = (alt_a + t0 * (alt_b - alt_a)).min(alt_a + t1 * (alt_b - alt_a));
        let h = terrain.max_height_on_segment(p0, p1)?;
        worst = worst.min(low - h);
    }
    Some(worst)
}

fn geo(frame: &LocalFrame, xy: [f64; 2]) -> (f64, f64) {
    frame.to_geo(xy)
}

fn fmt_geo(frame: &LocalFrame, xy: [f64; 2]) -> String {
    let (lat, lon) = geo(frame, xy);
    format!("({lat:.6}, {lon:.6})")
}

/// Validate the route and the options.
fn validate(route: &PlannedRoute, opts: &BuildOptions) -> Result<(), BuildError> {
    let bad = |reason: String| Err(BuildError::BadInput { reason });
    if route.path.len() < 3 {
        return bad(format!(
            "the planned path has {} samples; at least 3 are needed",
            route.path.len()
        ));
    }
    if let Some(k) = route
        .path
        .iter()
        .position(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return bad(format!("planned path sample {k} is not finite"));
    }
    if let Some(k) = route
        .checkpoints
        .iter()
        .position(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return bad(format!("checkpoint {} is not finite", k + 1));
    }
    if !route.ceiling.is_finite() {
        return bad("the flight altitude (ceiling) is not finite".into());
    }
    if !(route.clearance.is_finite() && route.clearance >= 0.0) {
        return bad(format!(
            "the clearance must be a finite number >= 0, got {}",
            route.clearance
        ));
    }
    if !(route.radius.is_finite() && route.radius > 0.0) {
        return bad(format!(
            "the camera radius must be a finite number > 0, got {}",
            route.radius
        ));
    }
    opts.validate()?;
    if let Some(agl) = opts.terrain_follow {
        if !(agl.is_finite() && agl >= route.clearance) {
            return bad(format!(
                "--terrain-follow {agl} m is below the clearance {} m",
                route.clearance
            ));
        }
    }
    if let Some(k) = route.order.iter().find(|&&k| k >= route.checkpoints.len()) {
        return bad(format!(
            "the tour names checkpoint index {k}, but there are only {}",
            route.checkpoints.len()
        ));
    }
    if opts.frame == AltFrame::Terrain && opts.firmware == Firmware::Px4 {
        return Err(BuildError::Unsupported {
            reason: "the terrain altitude frame (MAV_FRAME_GLOBAL_TERRAIN_ALT, 10) is ArduPilot \
                     only; PX4 rejects it. Use --frame amsl or --frame relative"
                .into(),
        });
    }
    if opts.spline_waypoints {
        return Err(BuildError::Unsupported {
            reason: "--spline-waypoints is not implemented yet (the spline ArduPilot flies \
                     between spline waypoints is not modelled, so it cannot be checked)"
                .into(),
        });
    }
    if let Some((lat, lon)) = opts.home {
        if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
            return bad(format!(
                "--home {lat},{lon} is not a valid latitude,longitude"
            ));
        }
    }
    Ok(())
}

/// For each checkpoint: the index `m` of the polyline segment `q[m] -> q[m+1]` closest to it,
/// and that distance.
fn assign_checkpoints(q: &[[f64; 2]], checkpoints: &[[f64; 2]]) -> Vec<(usize, f64)> {
    checkpoints
        .iter()
        .map(|&c| {
            let mut best = (0, f64::INFINITY);
            for m in 0..q.len() - 1 {
                let d = point_segment_distance(c, q[m], q[m + 1]);
                if d < best.1 {
                    best = (m, d);
                }
            }
            best
        })
        .collect()
}

/// Largest distance of the samples `q[i+1..j]` from the chord `q[i] -> q[j]`.
fn chord_deviation(q: &[[f64; 2]], i: usize, j: usize) -> f64 {
    q[i + 1..j]
        .iter()
        .map(|&p| point_segment_distance(p, q[i], q[j]))
        .fold(0.0, f64::max)
}

/// Greedy farthest-safe-point discretisation of the closed sample sequence `q` (`q[0] ==
/// q[last]`) at the constant altitude `alt`. Returns the chosen indices (first 0, last
/// `q.len() - 1`).
fn discretise(
    route: &PlannedRoute,
    q: &[[f64; 2]],
    alt: f64,
    max_dev: f64,
    max_leg: Option<f64>,
    assigned: &[(usize, f64)],
    need: f64,
) -> Result<Vec<usize>, BuildError> {
    let terrain = route.terrain;
    let last = q.len() - 1;
    let mut chosen = vec![0usize];
    let mut i = 0usize;
    while i < last {
        let mut best = None;
        let mut first_failure = None;
        for j in i + 1..=last {
            if j > i + 1 && chord_deviation(q, i, j) > max_dev {
                break;
            }
            if let Some(ml) = max_leg {
                if j > i + 1 && dist(q[i], q[j]) > ml {
                    break;
                }
            }
            let clear = leg_clearance(terrain, q[i], q[j], alt, alt);
            // The guard's rule, within half its tolerance (issue #13.5; the other half is for
            // the guard walking the leg in lat/lon): float noise at exactly Sd is not a refusal.
            // A leg between consecutive samples is a segment of the planned path itself, which
            // the planner judged by the same rule at Sd: it is held to Sd, not Sd + margin
            // (the margin is for the longer legs the build makes up), so a path the planner
            // calls safe is never refused here.
            let need = if j == i + 1 {
                need.min(route.clearance)
            } else {
                need
            };
            let safe = matches!(clear, Some(c) if c >= need - 0.5 * TOLERANCE_M);
            let covers = assigned.iter().enumerate().all(|(k, &(m, _))| {
                !(i <= m && m < j)
                    || point_segment_distance(route.checkpoints[k], q[i], q[j]) <= route.radius
            });
            if safe && covers {
                best = Some(j);
            } else if j == i + 1 {
                first_failure = Some(clear);
            }
        }
        match best {
            Some(j) => {
                chosen.push(j);
                i = j;
            }
            None => {
                let fr = route.frame;
                let reason = match first_failure.flatten() {
                    None => format!(
                        "the planned path between {} and {} runs outside the DEM or over a void",
                        fmt_geo(fr, q[i]),
                        fmt_geo(fr, q[i + 1])
                    ),
                    Some(c) => format!(
                        "the planned path between {} and {} has only {c:.1} m clearance at the \
                         flight altitude {alt:.1} m AMSL (need {:.1} m); raise the ceiling or \
                         replan",
                        fmt_geo(fr, q[i]),
                        fmt_geo(fr, q[i + 1]),
                        route.clearance
                    ),
                };
                return Err(BuildError::Infeasible {
                    reason,
                    at: vec![mid(q[i], q[i + 1])],
                });
            }
        }
    }
    Ok(chosen)
}

/// Path samples, nearest home first, tried as the tour's start ([`build`]).
const HOME_JOIN_CANDIDATES: usize = 4096;

/// The path sample nearest `home` whose straight leg from home at the flight altitude `ceiling`
/// keeps `need` (the clearance and the build's margin) above the terrain, among the
/// [`HOME_JOIN_CANDIDATES`] closest: where [`build`] starts the tour. `None` when none does
/// (the leg crosses high ground, a void or the DEM's edge).
pub fn home_join(
    terrain: &dyn Terrain,
    path: &[[f64; 2]],
    home: [f64; 2],
    ceiling: f64,
    need: f64,
) -> Option<usize> {
    let mut by_distance: Vec<usize> = (0..path.len()).collect();
    by_distance.sort_by(|&a, &b| dist(path[a], home).total_cmp(&dist(path[b], home)));
    by_distance
        .into_iter()
        .take(HOME_JOIN_CANDIDATES)
        .find(|&m| {
            leg_clearance(terrain, home, path[m], ceiling, ceiling)
                .is_some_and(|c| c >= need - 0.5 * TOLERANCE_M)
        })
}

/// Turn a planned route into a flyable mission whose every leg is checked.
pub fn build(route: &PlannedRoute, opts: &BuildOptions) -> Result<Built, BuildError> {
    validate(route, opts)?;
    let terrain = route.terrain;
    let fr = route.frame;
    let sd = route.clearance;
    let ceiling = route.ceiling;
    let need = sd + opts.margin;

    let join = |home: [f64; 2]| home_join(terrain, &route.path, home, ceiling, need);
    // Home: --home, else the first checkpoint of the tour from which the tour can be joined
    // by a safe straight leg (the first checkpoint when none can; the checks below refuse it).
    let home_xy = match opts.home {
        Some((lat, lon)) => fr.to_local(lat, lon),
        None => {
            let first = match route.order.first().or(if route.checkpoints.is_empty() {
                None
            } else {
                Some(&0)
            }) {
                Some(&k) => route.checkpoints[k],
                None => route.path[0],
            };
            if join(first).is_some() {
                first
            } else {
                route
                    .order
                    .iter()
                    .map(|&k| route.checkpoints[k])
                    .find(|&c| join(c).is_some())
                    .unwrap_or(first)
            }
        }
    };
    let (home_lat, home_lon) = geo(fr, home_xy);
    let home_ground =
        terrain
            .height(home_xy[0], home_xy[1])
            .ok_or_else(|| BuildError::BadInput {
                reason: format!(
            "home ({home_lat:.6}, {home_lon:.6}) is outside the DEM or over a void; give --home \
             LAT,LON inside it"
        ),
            })?;
    if home_ground + need > ceiling {
        return Err(BuildError::Infeasible {
            at: vec![home_xy],
            reason: format!(
                "the ground at home ({home_lat:.6}, {home_lon:.6}) is {home_ground:.1} m AMSL: \
                 the flight altitude {ceiling:.1} m leaves less than the clearance {sd:.1} m above it"
            ),
        });
    }

    // The closed tour starting and ending at the sample nearest home whose straight leg from
    // home clears the terrain (the nearest one when none of the closest does; the leg check
    // below then refuses it).
    let n = route.path.len();
    let s = join(home_xy)
        .or_else(|| {
            (0..n).min_by(|&a, &b| {
                dist(route.path[a], home_xy).total_cmp(&dist(route.path[b], home_xy))
            })
        })
        .unwrap_or(0);
    let q: Vec<[f64; 2]> = (0..=n).map(|m| route.path[(s + m) % n]).collect();

    // Every checkpoint must be covered by the spline itself first.
    let assigned = assign_checkpoints(&q, &route.checkpoints);
    for (k, &(_, d)) in assigned.iter().enumerate() {
        if d > route.radius {
            let (lat, lon) = geo(fr, route.checkpoints[k]);
            return Err(BuildError::Infeasible {
                at: vec![route.checkpoints[k]],
                reason: format!(
                    "checkpoint {} ({lat:.6}, {lon:.6}) is {d:.1} m from the planned path, more \
                     than the camera radius {:.1} m",
                    k + 1,
                    route.radius
                ),
            });
        }
    }

    let max_leg = opts.terrain_follow.map(|_| opts.max_leg);
    let chosen = discretise(
        route,
        &q,
        ceiling,
        opts.max_deviation,
        max_leg,
        &assigned,
        need,
    )?;
    let max_dev = chosen
        .windows(2)
        .map(|w| chord_deviation(&q, w[0], w[1]))
        .fold(0.0, f64::max);

    // Horizontal path: home, tour..., home.
    let mut xy: Vec<[f64; 2]> = Vec::with_capacity(chosen.len() + 2);
    xy.push(home_xy);
    xy.extend(chosen.iter().map(|&m| q[m]));
    xy.push(home_xy);
    let tour = 1..xy.len() - 1;

    // The legs to and from home at the ceiling must be safe too.
    for (a, b, what) in [
        (xy[0], xy[1], "from home to the tour start"),
        (
            xy[xy.len() - 2],
            xy[xy.len() - 1],
            "from the tour end back to home",
        ),
    ] {
        match leg_clearance(terrain, a, b, ceiling, ceiling) {
            Some(c) if c >= need - 0.5 * TOLERANCE_M => {}
            Some(c) => {
                return Err(BuildError::Infeasible {
                    at: vec![mid(a, b)],
                    reason: format!(
                        "the leg {what} ({} -> {}) has only {c:.1} m clearance at {ceiling:.1} m \
                         AMSL (need {sd:.1} m); choose another --home",
                        fmt_geo(fr, a),
                        fmt_geo(fr, b)
                    ),
                })
            }
            None => {
                return Err(BuildError::Infeasible {
                    at: vec![mid(a, b)],
                    reason: format!(
                        "the leg {what} ({} -> {}) runs outside the DEM or over a void",
                        fmt_geo(fr, a),
                        fmt_geo(fr, b)
                    ),
                })
            }
        }
    }

    // Altitudes.
    let alts = match opts.terrain_follow {
        None => vec![ceiling; xy.len()],
        Some(agl) => terrain_follow_altitudes(route, &xy, agl.max(need), opts)?,
    };

    // Check every airborne leg once more with the final altitudes (constant or sloped), by
    // the discretisation's rule: Sd within half the guard's tolerance (the planner's own
    // segments are held to Sd, not Sd + margin, issue #13.5).
    let mut min_clearance = f64::INFINITY;
    for k in 0..xy.len() - 1 {
        let c = leg_clearance(terrain, xy[k], xy[k + 1], alts[k], alts[k + 1]);
        match c {
            Some(c) if c >= sd - 0.5 * TOLERANCE_M => min_clearance = min_clearance.min(c),
            other => {
                // Invariant: the altitudes above were made safe leg by leg.
                return Err(BuildError::Infeasible {
                    at: vec![mid(xy[k], xy[k + 1])],
                    reason: format!(
                        "internal check: leg {} ({} -> {}) clearance {:?} below {sd:.1} m",
                        k + 1,
                        fmt_geo(fr, xy[k]),
                        fmt_geo(fr, xy[k + 1]),
                        other
                    ),
                });
            }
        }
    }

    let mission = layout(route, opts, &xy, &alts, home_ground)?;
    let mut flown = Vec::with_capacity(xy.len() + 2);
    flown.push(LocalPoint {
        xy: home_xy,
        alt: home_ground,
    });
    flown.extend(
        xy.iter()
            .zip(&alts)
            .map(|(&xy, &alt)| LocalPoint { xy, alt }),
    );
    flown.push(LocalPoint {
        xy: home_xy,
        alt: home_ground,
    });
    Ok(Built {
        mission,
        home_xy,
        home_ground,
        flown,
        tour: tour.start + 1..tour.end + 1,
        min_clearance,
        max_deviation: max_dev,
        climb_out: (opts.vehicle == Vehicle::Plane).then(|| {
            let climb = Climb {
                home: home_xy,
                home_ground,
                alt: alts[0],
                pitch_deg: opts.takeoff_pitch,
                clearance: sd,
            };
            climb_out(terrain, &climb)
        }),
    })
}

/// Terrain-following altitudes at the horizontal points `xy` (home first and last): each point
/// flies `agl` above the highest ground of its adjacent legs, capped by the ceiling, then raised
/// where needed so that no leg climbs or descends faster than the climb-rate limit allows.
fn terrain_follow_altitudes(
    route: &PlannedRoute,
    xy: &[[f64; 2]],
    agl: f64,
    opts: &BuildOptions,
) -> Result<Vec<f64>, BuildError> {
    let terrain = route.terrain;
    let n = xy.len();
    let mut leg_max = Vec::with_capacity(n - 1);
    for k in 0..n - 1 {
        let h = terrain
            .max_height_on_segment(xy[k], xy[k + 1])
            .ok_or_else(|| BuildError::Infeasible {
                at: vec![mid(xy[k], xy[k + 1])],
                reason: format!(
                    "leg {} ({} -> {}) runs outside the DEM or over a void",
                    k + 1,
                    fmt_geo(route.frame, xy[k]),
                    fmt_geo(route.frame, xy[k + 1])
                ),
            })?;
        leg_max.push(h);
    }
    let mut alt: Vec<f64> = (0..n)
        .map(|k| {
            let before = if k > 0 { leg_max[k - 1] } else { f64::MIN };
            let after = if k < n - 1 { leg_max[k] } else { f64::MIN };
            (before.max(after) + agl).min(route.ceiling)
        })
        .collect();
    // Climb-rate limit as a slope: raise lower neighbours (never above the ceiling, since the
    // higher point is at most the ceiling).
    let slope = opts.climb_rate / opts.cruise_speed;
    for _ in 0..2 {
        for k in 1..n {
            let lim = alt[k - 1] - slope * dist(xy[k - 1], xy[k]);
            alt[k] = alt[k].max(lim);
        }
        for k in (0..n - 1).rev() {
            let lim = alt[k + 1] - slope * dist(xy[k], xy[k + 1]);
            alt[k] = alt[k].max(lim);
        }
    }
    Ok(alt)
}

/// The mission items for the points `xy` (home, tour..., home) at `alts` (AMSL).
fn layout(
    route: &PlannedRoute,
    opts: &BuildOptions,
    xy: &[[f64; 2]],
    alts: &[f64],
    home_ground: f64,
) -> Result<Mission, BuildError> {
    let fr = route.frame;
    let mav_frame = opts.frame.mav_frame();
    let item_alt = |p: [f64; 2], amsl: f64| -> Result<f64, BuildError> {
        Ok(match opts.frame {
            AltFrame::Amsl => amsl,
            AltFrame::Relative => amsl - home_ground,
            AltFrame::Terrain => {
                let g = route
                    .terrain
                    .height(p[0], p[1])
                    .ok_or_else(|| BuildError::Infeasible {
                        at: vec![p],
                        reason: format!(
                            "no ground height at waypoint {} for the terrain frame",
                            fmt_geo(fr, p)
                        ),
                    })?;
                amsl - g
            }
        })
    };
    let (hlat, hlon) = geo(fr, xy[0]);
    let mut items = Vec::with_capacity(xy.len() + 2);

    // Takeoff / climb above home.
    let mut takeoff = MissionItem::nav(
        cmd::NAV_TAKEOFF,
        mav_frame,
        hlat,
        hlon,
        item_alt(xy[0], alts[0])?,
    );
    takeoff.params[3] = f64::NAN;
    if opts.vehicle == Vehicle::Plane {
        takeoff.params[0] = opts.takeoff_pitch;
    }
    items.push(takeoff);
    if let Some(p) = opts.gimbal_pitch {
        items.push(gimbal_item(opts.firmware, p));
    }

    // The tour, then the waypoint back above home, with each checkpoint's photo stop: a
    // waypoint at the point of the path nearest the checkpoint (an existing one within
    // STOP_SNAP_M, else a new one on the leg, which is straight and already checked, so the
    // geometry is unchanged), held `hover` s (copter), then the camera item.
    let stops = if opts.camera != CameraAction::None || opts.hover > 0.0 {
        let n = opts
            .photo_points
            .map_or(route.checkpoints.len(), |n| n.min(route.checkpoints.len()));
        photo_stops(xy, &route.checkpoints[..n])
    } else {
        Vec::new()
    };
    let waypoint = |p: [f64; 2], amsl: f64| -> Result<MissionItem, BuildError> {
        let (lat, lon) = geo(fr, p);
        let mut it = MissionItem::nav(cmd::NAV_WAYPOINT, mav_frame, lat, lon, item_alt(p, amsl)?);
        it.params[3] = f64::NAN;
        Ok(it)
    };
    let mut photos = 0usize;
    let mut shoot = |items: &mut Vec<MissionItem>, n: usize| {
        if opts.camera == CameraAction::Photo {
            for _ in 0..n {
                photos += 1;
                // MAVLink's capture sequence number (ArduPilot keeps it in a uint16_t).
                items.push(camera_item((photos - 1) % 65535 + 1));
            }
        }
    };
    let hold = |items: &mut [MissionItem], at: usize| {
        if opts.hover > 0.0 && items[at].command == cmd::NAV_WAYPOINT {
            items[at].params[0] = opts.hover;
        }
    };
    let last = xy.len() - 1;
    let mut si = 0;
    for p in 0..xy.len() {
        if p > 0 {
            items.push(waypoint(xy[p], alts[p])?);
        }
        let at = items.len() - 1;
        // Stops at this point: the start of leg p, or the end of the last leg.
        let n0 = si;
        while si < stops.len()
            && ((stops[si].leg == p && stops[si].t == 0.0)
                || (p == last && stops[si].leg + 1 == p && stops[si].t >= 1.0))
        {
            si += 1;
        }
        if si > n0 {
            hold(&mut items, at);
            shoot(&mut items, si - n0);
        }
        if p == last {
            break;
        }
        // Stops inside leg p, in order along it (those within STOP_SNAP_M share a waypoint).
        let len = dist(xy[p], xy[p + 1]);
        while si < stops.len() && stops[si].leg == p && stops[si].t < 1.0 {
            let t = stops[si].t;
            let pt = [
                xy[p][0] + t * (xy[p + 1][0] - xy[p][0]),
                xy[p][1] + t * (xy[p + 1][1] - xy[p][1]),
            ];
            items.push(waypoint(pt, alts[p] + t * (alts[p + 1] - alts[p]))?);
            let at = items.len() - 1;
            let n0 = si;
            while si < stops.len()
                && stops[si].leg == p
                && stops[si].t < 1.0
                && (stops[si].t - t) * len < STOP_SNAP_M
            {
                si += 1;
            }
            hold(&mut items, at);
            shoot(&mut items, si - n0);
        }
    }
    debug_assert_eq!(si, stops.len(), "every photo stop is laid out");

    let end = opts.end.unwrap_or(match opts.vehicle {
        Vehicle::Plane => EndAction::Rtl,
        _ => EndAction::Land,
    });
    match end {
        EndAction::Land => {
            let alt = match opts.frame {
                AltFrame::Amsl => home_ground,
                AltFrame::Relative | AltFrame::Terrain => 0.0,
            };
            let mut land = MissionItem::nav(cmd::NAV_LAND, mav_frame, hlat, hlon, alt);
            land.params[3] = f64::NAN;
            items.push(land);
        }
        EndAction::Rtl => items.push(MissionItem {
            command: cmd::NAV_RETURN_TO_LAUNCH,
            frame: frame::MISSION,
            params: [0.0; 7],
            autocontinue: true,
        }),
    }

    Ok(Mission {
        firmware: opts.firmware,
        vehicle: opts.vehicle,
        home: Some(GeoPoint {
            lat: hlat,
            lon: hlon,
            alt: home_ground,
        }),
        cruise_speed: Some(opts.cruise_speed),
        hover_speed: Some(opts.hover_speed),
        items,
        fence: Vec::new(),
        rally: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    use crate::terrain::hills::Hills;

    fn circle(r: f64, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|k| {
                let a = k as f64 / n as f64 * std::f64::consts::TAU;
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }

    const FRAME: LocalFrame = LocalFrame {
        lat0: 40.3,
        lon0: -105.6,
    };

    fn route<'a>(t: &'a Hills, path: Vec<[f64; 2]>, cps: Vec<[f64; 2]>) -> PlannedRoute<'a> {
        let order = (0..cps.len()).collect();
        PlannedRoute {
            terrain: t,
            frame: &FRAME,
            path,
            checkpoints: cps,
            order,
            ceiling: 3000.0,
            clearance: 50.0,
            radius: 60.0,
        }
    }

    /// Independent dense check of a leg with linear altitude: exact heights every 0.5 m.
    fn dense_clearance(t: &Hills, a: LocalPoint, b: LocalPoint) -> f64 {
        let len = dist(a.xy, b.xy);
        let n = ((len / 0.5).ceil() as usize).max(1);
        (0..=n)
            .map(|i| {
                let s = i as f64 / n as f64;
                let x = a.xy[0] + s * (b.xy[0] - a.xy[0]);
                let y = a.xy[1] + s * (b.xy[1] - a.xy[1]);
                a.alt + s * (b.alt - a.alt) - t.height(x, y).unwrap()
            })
            .fold(f64::INFINITY, f64::min)
    }

    fn flat() -> Hills {
        Hills {
            base: 2500.0,
            hills: vec![],
            half: 3000.0,
        }
    }

    /// A sortie's appended points (home, helpers) are flown through but not photographed:
    /// `photo_points` limits the photo stops (and holds) to the first checkpoints.
    #[test]
    fn photo_points_limit_the_camera_items_to_the_real_checkpoints() {
        let t = flat();
        // Two real checkpoints, then a home point that is not one.
        let cps = vec![[0.0, 1000.0], [-1000.0, 0.0], [1000.0, 0.0]];
        let r = route(&t, circle(1000.0, 400), cps);
        let count = |o: &BuildOptions| {
            let b = build(&r, o).unwrap();
            let items = &b.mission.items;
            let cams = items
                .iter()
                .filter(|i| i.command == cmd::IMAGE_START_CAPTURE)
                .count();
            let holds = items
                .iter()
                .filter(|i| i.command == cmd::NAV_WAYPOINT && i.params[0] > 0.0)
                .count();
            (cams, holds)
        };
        let home = Some(FRAME.to_geo([1000.0, 0.0]));
        let all = BuildOptions {
            home,
            hover: 3.0,
            ..BuildOptions::default()
        };
        // The stop at home is on the takeoff: a photo, no hold.
        assert_eq!(count(&all), (3, 2));
        let two = BuildOptions {
            photo_points: Some(2),
            ..all.clone()
        };
        assert_eq!(count(&two), (2, 2));
        let none = BuildOptions {
            photo_points: Some(0),
            ..all.clone()
        };
        assert_eq!(count(&none), (0, 0));
        // More than the route has is all of them.
        let many = BuildOptions {
            photo_points: Some(10),
            ..all
        };
        assert_eq!(count(&many), (3, 2));
    }

    #[test]
    fn flat_circle_layout() {
        let t = flat();
        let cps = vec![[1000.0, 0.0], [0.0, 1000.0], [-1000.0, 0.0]];
        let r = route(&t, circle(1000.0, 400), cps);
        let b = build(&r, &BuildOptions::default()).unwrap();
        let it = &b.mission.items;
        assert_eq!(it[0].command, cmd::NAV_TAKEOFF);
        assert_eq!(it[it.len() - 1].command, cmd::NAV_LAND);
        // Home is the first checkpoint; the tour starts at the spline point nearest it.
        let home = b.mission.home.unwrap();
        approx::assert_abs_diff_eq!(home.alt, 2500.0, epsilon = 1e-9);
        let (hlat, hlon) = FRAME.to_geo([1000.0, 0.0]);
        approx::assert_abs_diff_eq!(home.lat, hlat, epsilon = 1e-9);
        approx::assert_abs_diff_eq!(home.lon, hlon, epsilon = 1e-9);
        // Waypoint back above home before landing.
        let back = it[it.len() - 2];
        approx::assert_abs_diff_eq!(back.lat(), hlat, epsilon = 1e-9);
        // Camera items (frame MISSION) aside.
        let nav: Vec<_> = it.iter().filter(|i| cmd::has_position(i.command)).collect();
        assert!(nav.iter().all(|i| i.frame == frame::GLOBAL));
        assert!(nav[..nav.len() - 1]
            .iter()
            .all(|i| (i.alt() - 3000.0).abs() < 1e-9));
        assert_eq!(
            it.iter()
                .filter(|i| i.command == cmd::IMAGE_START_CAPTURE)
                .count(),
            r.checkpoints.len()
        );
        // A circle of radius 1000 m with 20 m deviation: chord half-angle acos(0.98) -> ~16
        // legs; the greedy should be close to that and far fewer than the 400 samples.
        let legs = b.tour.len() - 1;
        assert!((14..=20).contains(&legs), "{legs} legs");
        assert!(b.max_deviation <= 20.0 + 1e-9);
        // The tour is closed.
        let f = &b.flown;
        assert!(dist(f[b.tour.start].xy, f[b.tour.end - 1].xy) < 1e-9);
    }

    #[test]
    fn refuses_hill_under_the_path() {
        // A hill whose top comes within 30 m of the flight altitude, right on the circle.
        let t = Hills {
            base: 2500.0,
            hills: vec![(0.0, 1000.0, 470.0, 150.0)],
            half: 3000.0,
        };
        let r = route(&t, circle(1000.0, 400), vec![[1000.0, 0.0]]);
        match build(&r, &BuildOptions::default()) {
            Err(BuildError::Infeasible { reason, .. }) => {
                assert!(reason.contains("clearance"), "{reason}")
            }
            other => panic!("expected Infeasible, got {other:?}"),
        }
    }

    #[test]
    fn avoids_cutting_over_a_hill_inside_the_loop() {
        // A tall hill inside the loop near the path: long chords would cross it, so the greedy
        // must keep legs close to the spline there.
        let t = Hills {
            base: 2500.0,
            hills: vec![(0.0, 850.0, 600.0, 60.0)],
            half: 3000.0,
        };
        let r = route(&t, circle(1000.0, 600), vec![[1000.0, 0.0]]);
        let opts = BuildOptions {
            max_deviation: 400.0,
            ..BuildOptions::default()
        };
        let b = build(&r, &opts).unwrap();
        for w in b.flown[1..b.flown.len() - 1].windows(2) {
            assert!(dense_clearance(&t, w[0], w[1]) >= 50.0 - 1e-9);
        }
    }

    #[test]
    fn frames_relative_and_terrain() {
        let t = Hills {
            base: 2500.0,
            hills: vec![(500.0, 500.0, 200.0, 300.0)],
            half: 3000.0,
        };
        let r = route(&t, circle(1000.0, 400), vec![[1000.0, 0.0]]);
        let ground = t.height(1000.0, 0.0).unwrap();
        let rel = build(
            &r,
            &BuildOptions {
                frame: AltFrame::Relative,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(rel.mission.items.iter().all(|i| i.command == cmd::NAV_LAND
            || i.command == cmd::IMAGE_START_CAPTURE
            || (i.frame == frame::GLOBAL_RELATIVE_ALT
                && (i.alt() - (3000.0 - ground)).abs() < 1e-9)));
        let ter = build(
            &r,
            &BuildOptions {
                frame: AltFrame::Terrain,
                firmware: Firmware::ArduPilot,
                ..Default::default()
            },
        )
        .unwrap();
        let n = ter.mission.items.len();
        for it in ter.mission.items[..n - 1]
            .iter()
            .filter(|i| cmd::has_position(i.command))
        {
            assert_eq!(it.frame, frame::GLOBAL_TERRAIN_ALT);
            let p = FRAME.to_local(it.lat(), it.lon());
            let g = t.height(p[0], p[1]).unwrap();
            approx::assert_abs_diff_eq!(it.alt() + g, 3000.0, epsilon = 1e-6);
        }
        let px4 = build(
            &r,
            &BuildOptions {
                frame: AltFrame::Terrain,
                firmware: Firmware::Px4,
                ..Default::default()
            },
        );
        assert!(
            matches!(px4, Err(BuildError::Unsupported { .. })),
            "{px4:?}"
        );
    }

    /// A plane's climb-out: every heading on flat ground, all but the ones toward a hill north
    /// of home, none inside a ring of hills; copters (vertical climb) get none.
    #[test]
    fn plane_climb_out_reports_the_clear_headings() {
        let home = [1000.0, 0.0];
        let climb = |pitch_deg: f64| Climb {
            home,
            home_ground: 2500.0,
            alt: 3000.0,
            pitch_deg,
            clearance: 50.0,
        };
        let flat_out = climb_out(&flat(), &climb(15.0));
        approx::assert_abs_diff_eq!(
            flat_out.distance,
            500.0 / 15f64.to_radians().tan(),
            epsilon = 1e-9
        );
        assert_eq!(flat_out.clear.len(), 72);
        assert_eq!(flat_out.sectors(), vec![[0.0, 360.0]]);
        assert!(flat_out.describe().contains("every heading clears"));

        let north = Hills {
            base: 2500.0,
            hills: vec![(1000.0, 800.0, 400.0, 150.0)],
            half: 3000.0,
        };
        let c = climb_out(&north, &climb(15.0));
        assert!(
            !c.clear[0] && c.clear[18] && c.clear[36] && c.clear[54],
            "{:?}",
            c.clear
        );
        let sectors = c.sectors();
        assert_eq!(sectors.len(), 1, "{sectors:?}");
        let [from, to] = sectors[0];
        assert!(
            from > 0.0 && from < 90.0 && to > 270.0 && to < 360.0,
            "{sectors:?}"
        );
        assert!(
            c.describe().contains("only on headings"),
            "{}",
            c.describe()
        );
        // Steeper than the hill needs: clear everywhere again.
        let steep = climb_out(&north, &climb(45.0));
        assert!(steep.clear.iter().all(|&k| k), "{:?}", steep.clear);

        let ring = Hills {
            base: 2500.0,
            hills: (0..12)
                .map(|k| {
                    let a = k as f64 / 12.0 * std::f64::consts::TAU;
                    (1000.0 + 700.0 * a.cos(), 700.0 * a.sin(), 400.0, 200.0)
                })
                .collect(),
            half: 3000.0,
        };
        let none = climb_out(&ring, &climb(15.0));
        assert!(none.sectors().is_empty());
        assert!(
            none.describe().starts_with("WARNING"),
            "{}",
            none.describe()
        );

        let r = route(&north, circle(1000.0, 400), vec![home]);
        let plane = BuildOptions {
            vehicle: Vehicle::Plane,
            ..Default::default()
        };
        let built = build(&r, &plane).unwrap();
        assert_eq!(built.climb_out.as_ref().map(|c| &c.clear), Some(&c.clear));
        assert!(build(&r, &BuildOptions::default())
            .unwrap()
            .climb_out
            .is_none());
    }

    /// Sectors wrap across north, and a single clear heading is a sector of its own.
    #[test]
    fn climb_out_sectors_wrap_across_north() {
        let mut clear = vec![false; 72];
        for k in [70, 71, 0, 1, 2, 20] {
            clear[k] = true;
        }
        let c = ClimbOut {
            pitch_deg: 15.0,
            distance: 1000.0,
            clear,
        };
        assert_eq!(c.sectors(), vec![[100.0, 100.0], [350.0, 10.0]]);
        assert!(
            c.describe().contains("100, 350-010 deg"),
            "{}",
            c.describe()
        );
    }

    #[test]
    fn plane_takeoff_pitch_and_rtl() {
        let t = flat();
        let r = route(&t, circle(1000.0, 400), vec![[1000.0, 0.0]]);
        let b = build(
            &r,
            &BuildOptions {
                vehicle: Vehicle::Plane,
                ..Default::default()
            },
        )
        .unwrap();
        let it = &b.mission.items;
        approx::assert_abs_diff_eq!(it[0].params[0], 15.0, epsilon = 1e-12);
        assert_eq!(it[it.len() - 1].command, cmd::NAV_RETURN_TO_LAUNCH);
        assert_eq!(b.mission.vehicle, Vehicle::Plane);
    }

    #[test]
    fn gimbal_item_once_after_the_takeoff_per_firmware() {
        let t = flat();
        let r = route(&t, circle(1000.0, 400), vec![[1000.0, 0.0]]);
        let plain = build(&r, &Default::default()).unwrap();
        for (fw, command) in [
            (Firmware::ArduPilot, cmd::DO_MOUNT_CONTROL),
            (Firmware::Px4, cmd::DO_GIMBAL_MANAGER_PITCHYAW),
            (Firmware::Generic, cmd::DO_GIMBAL_MANAGER_PITCHYAW),
        ] {
            let b = build(
                &r,
                &BuildOptions {
                    firmware: fw,
                    gimbal_pitch: Some(-90.0),
                    ..Default::default()
                },
            )
            .unwrap();
            let it = &b.mission.items;
            assert_eq!(it[0].command, cmd::NAV_TAKEOFF);
            assert_eq!(it[1].command, command, "{fw:?}");
            approx::assert_abs_diff_eq!(it[1].params[0], -90.0, epsilon = 1e-12);
            assert!(!it[1].is_positional());
            assert_eq!(it.iter().filter(|i| i.command == command).count(), 1);
            // Nothing else moves: the same items without it.
            assert_eq!(it.len(), plain.mission.items.len() + 1);
            if fw == Firmware::ArduPilot {
                approx::assert_abs_diff_eq!(it[1].params[6], 2.0, epsilon = 1e-12);
            }
        }
        for bad in [-91.0, 90.5, f64::NAN] {
            let o = BuildOptions {
                gimbal_pitch: Some(bad),
                ..Default::default()
            };
            assert!(o.validate().is_err(), "{bad}");
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let t = flat();
        let mut r = route(&t, circle(1000.0, 400), vec![[1000.0, 0.0]]);
        r.path[3][0] = f64::NAN;
        assert!(matches!(
            build(&r, &Default::default()),
            Err(BuildError::BadInput { .. })
        ));
        let r = route(&t, circle(1000.0, 400), vec![[1000.0, 0.0]]);
        let far = BuildOptions {
            home: Some((0.0, 0.0)),
            ..Default::default()
        };
        assert!(matches!(build(&r, &far), Err(BuildError::BadInput { .. })));
        // A checkpoint the spline misses.
        let r = route(&t, circle(1000.0, 400), vec![[0.0, 0.0]]);
        assert!(matches!(
            build(&r, &Default::default()),
            Err(BuildError::Infeasible { .. })
        ));
    }

    #[test]
    fn terrain_follow_keeps_clearance_and_slope() {
        let t = Hills {
            base: 2500.0,
            hills: vec![(0.0, 1000.0, 300.0, 200.0), (-700.0, -700.0, 250.0, 150.0)],
            half: 3000.0,
        };
        let r = route(&t, circle(1000.0, 600), vec![[1000.0, 0.0]]);
        let opts = BuildOptions {
            terrain_follow: Some(80.0),
            ..Default::default()
        };
        let b = build(&r, &opts).unwrap();
        let slope = opts.climb_rate / opts.cruise_speed;
        let air = &b.flown[1..b.flown.len() - 1];
        assert!(
            air.iter().any(|p| p.alt < 2999.0),
            "never descends below the ceiling"
        );
        for w in air.windows(2) {
            assert!(dense_clearance(&t, w[0], w[1]) >= 50.0 - 1e-9);
            assert!(w[0].alt <= 3000.0 + 1e-9);
            let d = dist(w[0].xy, w[1].xy);
            assert!((w[1].alt - w[0].alt).abs() <= slope * d + 1e-6);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(
            std::env::var("PROPTEST_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(48)
        ))]
        #[test]
        fn discretisation_is_safe_or_justly_refused(
            hills in proptest::collection::vec((-1500.0..1500.0f64, -1500.0..1500.0f64, 50.0..600.0f64, 40.0..400.0f64), 0..6),
            radius_m in 600.0..1400.0f64,
            max_dev in 5.0..100.0f64,
        ) {
            let t = Hills { base: 2500.0, hills, half: 3000.0 };
            let path = circle(radius_m, 500);
            let cps = vec![path[0], path[130], path[260], path[390]];
            let r = route(&t, path.clone(), cps.clone());
            let opts = BuildOptions { max_deviation: max_dev, ..Default::default() };
            match build(&r, &opts) {
                Ok(b) => {
                    let air = &b.flown[1..b.flown.len() - 1];
                    for w in air.windows(2) {
                        let c = dense_clearance(&t, w[0], w[1]);
                        prop_assert!(c >= 50.0 - 1e-9, "leg clearance {c}");
                    }
                    for c in &cps {
                        let d = air.windows(2).map(|w| point_segment_distance(*c, w[0].xy, w[1].xy)).fold(f64::INFINITY, f64::min);
                        prop_assert!(d <= 60.0 + 1e-9, "checkpoint {c:?} at {d}");
                    }
                    // Deviation of the spline samples from the tour legs.
                    let tour = &b.flown[b.tour.clone()];
                    for p in &path {
                        let d = tour.windows(2).map(|w| point_segment_distance(*p, w[0].xy, w[1].xy)).fold(f64::INFINITY, f64::min);
                        prop_assert!(d <= max_dev + 1e-9);
                    }
                }
                Err(BuildError::Infeasible { .. }) => {
                    // Justified: some piece of the spline (or a home leg) really is too close
                    // by the terrain's own conservative bound.
                    let n = path.len();
                    let home = cps[0];
                    let unsafe_piece = (0..n).any(|k| {
                        t.max_height_on_segment(path[k], path[(k + 1) % n]).is_none_or(|h| h + 50.5 > 3000.0)
                    }) || t.height(home[0], home[1]).is_none_or(|h| h + 50.5 > 3000.0);
                    prop_assert!(unsafe_piece, "refused a route whose every piece is safe");
                }
                Err(e) => prop_assert!(false, "unexpected error {e}"),
            }
        }
    }
}
