//! terraplan: plan, check, export and upload terrain-safe UAV survey missions.
//!
//! The crate is organised as a pipeline (dependency direction `cli -> {plan, mission, link} ->
//! {dem, terrain, geodesy}`):
//!
//! * **Elevation data**: [`dem`] reads SRTM `.hgt`, GeoTIFF and USGS ASCII DEM tiles into a
//!   seamless [`dem::TileSet`] addressed by latitude/longitude; [`geodesy`] gives the local metric
//!   frame the planner works in; [`terrain`] is the one trait through which the planner sees the
//!   ground, implemented by real DEMs and by the paper's synthetic Bezier and urban terrains.
//! * **Inputs**: [`checkpoints`] reads, validates and generates checkpoint sets.
//! * **Planning**: [`plan`] is the enhanced genetic algorithm of Pehlivanoglu & Pehlivanoglu
//!   (Applied Soft Computing 112, 2021, 107796): Ant System ordering, a closed centripetal cubic
//!   spline, the penalty utility and the GA_1..GA_5 initial populations.
//! * **Missions**: [`mission`] is the single mission model, its file formats (QGroundControl
//!   `.plan`, QGC WPL 110 `.waypoints`, GeoJSON, KML), the spline-to-waypoint discretisation and
//!   the leg-by-leg terrain check; [`render`] draws the map and profile pictures.
//! * **Vehicle link**: [`link`] is the MAVLink mission protocol (a sans-IO core plus a tokio
//!   driver) for upload, download-and-verify and clear.
//! * **Command line**: [`cli`] parses arguments and runs the commands; [`error`] maps outcomes to
//!   documented exit codes.

#![deny(clippy::float_cmp)]

pub mod checkpoints;
pub mod cli;
pub mod dem;
pub mod error;
pub mod experiment;
pub mod geodesy;
pub mod link;
pub mod mission;
pub mod plan;
pub mod render;
pub mod terrain;
