//! Flight options of `plan` (home, vehicle, altitude frame, speeds): the flags and their
//! translation into the library's [`BuildOptions`]. Turning a planned route into mission files
//! is the application layer's ([`crate::app::flight`]).

use anyhow::anyhow;
use clap::{Args, ValueEnum};

use crate::app::limits;
use crate::error::{Exit, Failure};
use crate::mission::build::{AltFrame, BuildOptions, EndAction};
use crate::mission::{Firmware, Vehicle};

/// `--vehicle`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum VehicleArg {
    /// Multicopter: NAV_TAKEOFF straight up, land at home by default.
    Copter,
    /// Fixed wing: NAV_TAKEOFF with a pitch, RTL by default.
    Plane,
}

/// `--firmware`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FirmwareArg {
    /// PX4.
    Px4,
    /// ArduPilot.
    Ardupilot,
    /// Generic MAVLink.
    Generic,
}

/// `--frame`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FrameArg {
    /// Altitudes AMSL (MAV_FRAME_GLOBAL, 0).
    Amsl,
    /// Altitudes above home (frame 3), from the DEM height at home.
    Relative,
    /// Altitudes above terrain (frame 10, ArduPilot only).
    Terrain,
}

/// `--end`
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EndArg {
    /// Land at home.
    Land,
    /// Return to launch.
    Rtl,
}

/// Options for the flyable mission written by `plan`.
#[derive(Debug, Args, Clone, Default)]
pub struct FlightOpts {
    /// Launch point LAT,LON (degrees); default: the first checkpoint of the tour. Repeatable
    /// (several launch points: each checkpoint flies from its nearest home, see README).
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
    pub home: Vec<String>,
    /// Vehicle type.
    #[arg(long, value_enum)]
    pub vehicle: Option<VehicleArg>,
    /// Target autopilot firmware.
    #[arg(long, value_enum)]
    pub firmware: Option<FirmwareArg>,
    /// Altitude frame of the mission items.
    #[arg(long, value_enum)]
    pub frame: Option<FrameArg>,
    /// Largest horizontal deviation of the straight legs from the spline, metres [default: 20].
    #[arg(long, value_name = "M")]
    pub max_deviation: Option<f64>,
    /// Terrain-following: fly this many metres above the terrain (>= clearance), capped by the
    /// flight altitude.
    #[arg(long, value_name = "AGL")]
    pub terrain_follow: Option<f64>,
    /// Largest climb/descent rate in terrain-following mode, m/s [default: 3].
    #[arg(long, value_name = "M/S")]
    pub climb_rate: Option<f64>,
    /// Use MAV_CMD_NAV_SPLINE_WAYPOINT (ArduPilot copter). Not implemented yet: refused.
    #[arg(long)]
    pub spline_waypoints: bool,
    /// What to do after the waypoint back above home [default: land for copter, rtl for plane].
    #[arg(long, value_enum)]
    pub end: Option<EndArg>,
    /// Cruise speed, m/s [default: 15].
    #[arg(long, value_name = "M/S")]
    pub cruise_speed: Option<f64>,
    /// Hover speed, m/s [default: 5].
    #[arg(long, value_name = "M/S")]
    pub hover_speed: Option<f64>,
    /// A plane's take-off pitch, degrees (NAV_TAKEOFF param1; the climb-out is checked on
    /// every heading at it) [default: 15].
    #[arg(long, value_name = "DEG")]
    pub takeoff_pitch: Option<f64>,
}

/// Parse `LAT,LON`.
fn parse_home(s: &str) -> Result<(f64, f64), Failure> {
    let bad = || {
        Failure::new(
            Exit::Usage,
            anyhow!("--home {s:?}: expected LAT,LON in degrees"),
        )
    };
    let (a, b) = s.split_once(',').ok_or_else(bad)?;
    let lat: f64 = a.trim().parse().map_err(|_| bad())?;
    let lon: f64 = b.trim().parse().map_err(|_| bad())?;
    if !(lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0) {
        return Err(bad());
    }
    Ok((lat, lon))
}

impl FlightOpts {
    /// Every `--home`, parsed, in the order given (exit 2 naming a bad one).
    pub fn homes(&self) -> Result<Vec<(f64, f64)>, Failure> {
        self.home.iter().map(|h| parse_home(h)).collect()
    }

    /// The library options these flags mean; every number is checked against its documented
    /// limit (exit 2 naming the flag).
    pub fn build_options(&self) -> Result<BuildOptions, Failure> {
        let d = BuildOptions::default();
        limits::MAX_DEVIATION.check_opt(self.max_deviation)?;
        limits::TERRAIN_FOLLOW.check_opt(self.terrain_follow)?;
        limits::CLIMB_RATE.check_opt(self.climb_rate)?;
        limits::CRUISE_SPEED.check_opt(self.cruise_speed)?;
        limits::HOVER_SPEED.check_opt(self.hover_speed)?;
        limits::TAKEOFF_PITCH.check_opt(self.takeoff_pitch)?;
        // The combinations the builder refuses, refused here too, so they cost no plan.
        if self.spline_waypoints {
            return Err(Failure::new(
                Exit::Usage,
                anyhow!(
                    "--spline-waypoints is not implemented yet (the spline ArduPilot flies between \
                     spline waypoints is not modelled, so it cannot be checked)"
                ),
            ));
        }
        if self.frame == Some(FrameArg::Terrain) && self.firmware == Some(FirmwareArg::Px4) {
            return Err(Failure::new(
                Exit::Usage,
                anyhow!(
                    "--frame terrain is ArduPilot only (MAV_FRAME_GLOBAL_TERRAIN_ALT, 10); PX4 \
                     rejects it. Use --frame amsl or --frame relative"
                ),
            ));
        }
        Ok(BuildOptions {
            // One `--home` is the mission's home; several are the plan's (`PlanConfig::homes`).
            home: match self.homes()?.as_slice() {
                [one] => Some(*one),
                _ => None,
            },
            vehicle: match self.vehicle {
                Some(VehicleArg::Plane) => Vehicle::Plane,
                _ => Vehicle::Copter,
            },
            firmware: match self.firmware {
                Some(FirmwareArg::Px4) => Firmware::Px4,
                Some(FirmwareArg::Ardupilot) => Firmware::ArduPilot,
                _ => Firmware::Generic,
            },
            frame: match self.frame {
                Some(FrameArg::Relative) => AltFrame::Relative,
                Some(FrameArg::Terrain) => AltFrame::Terrain,
                _ => AltFrame::Amsl,
            },
            max_deviation: self.max_deviation.unwrap_or(d.max_deviation),
            terrain_follow: self.terrain_follow,
            climb_rate: self.climb_rate.unwrap_or(d.climb_rate),
            spline_waypoints: self.spline_waypoints,
            end: self.end.map(|e| match e {
                EndArg::Land => EndAction::Land,
                EndArg::Rtl => EndAction::Rtl,
            }),
            cruise_speed: self.cruise_speed.unwrap_or(d.cruise_speed),
            hover_speed: self.hover_speed.unwrap_or(d.hover_speed),
            takeoff_pitch: self.takeoff_pitch.unwrap_or(d.takeoff_pitch),
            ..d
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{CommandFactory, Parser};

    #[derive(Debug, Parser)]
    struct Wrap {
        #[command(flatten)]
        flight: FlightOpts,
    }

    #[test]
    fn flags_parse() {
        Wrap::command().debug_assert();
        let w = Wrap::try_parse_from([
            "x",
            "--home",
            "-33.5,151.25",
            "--vehicle",
            "plane",
            "--firmware",
            "ardupilot",
            "--frame",
            "terrain",
            "--max-deviation",
            "12.5",
            "--terrain-follow",
            "90",
            "--climb-rate",
            "2",
            "--end",
            "rtl",
            "--cruise-speed",
            "20",
            "--hover-speed",
            "4",
        ])
        .unwrap();
        let b = w.flight.build_options().unwrap();
        assert_eq!(b.home, Some((-33.5, 151.25)));
        assert_eq!(b.vehicle, Vehicle::Plane);
        assert_eq!(b.firmware, Firmware::ArduPilot);
        assert_eq!(b.frame, AltFrame::Terrain);
        assert_eq!(b.end, Some(EndAction::Rtl));
        assert_eq!(b.terrain_follow, Some(90.0));
        approx::assert_abs_diff_eq!(b.max_deviation, 12.5);
        approx::assert_abs_diff_eq!(b.cruise_speed, 20.0);
        // Defaults when nothing is given (FlightOpts::default() as the planner may use it).
        let d = FlightOpts::default().build_options().unwrap();
        assert_eq!(d, BuildOptions::default());
        for (flag, o) in [
            (
                "--cruise-speed",
                FlightOpts {
                    cruise_speed: Some(f64::NAN),
                    ..Default::default()
                },
            ),
            (
                "--terrain-follow",
                FlightOpts {
                    terrain_follow: Some(1e308),
                    ..Default::default()
                },
            ),
            (
                "--takeoff-pitch",
                FlightOpts {
                    takeoff_pitch: Some(95.0),
                    ..Default::default()
                },
            ),
        ] {
            let e = o.build_options().unwrap_err();
            assert_eq!(e.exit, Exit::Usage, "{flag}");
            assert!(format!("{:#}", e.error).contains(flag), "{flag}");
        }
        for bad in ["40.1", "40.1,abc", "91,0", "nan,1", "1,2,3"] {
            let o = FlightOpts {
                home: vec![bad.into()],
                ..Default::default()
            };
            let e = o.build_options().unwrap_err();
            assert_eq!(e.exit, Exit::Usage, "{bad}");
        }
    }
}
