//! terraplan: plan, check, export and upload terrain-safe UAV survey missions.
//!
//! The crate is organised in layers (dependency direction `cli -> app -> {plan, mission, link,
//! render, output} -> {dem, terrain, geodesy}`; `docs/architecture.md` has the whole picture):
//!
//! * **Command line**: [`cli`] holds the clap flags of each command and turns them into
//!   validated configurations (`construct_config`, the only place that does); [`error`] maps
//!   outcomes to documented exit codes.
//! * **Application**: [`app`] runs each command from its configuration without knowing clap:
//!   [`app::plan::plan_mission`], [`app::check::check_mission`],
//!   [`app::convert::convert_mission`], [`app::upload::upload_mission`], the mission build,
//!   check and staging step ([`app::flight`]) and the numeric limits ([`app::limits`]). Tests
//!   and a future GUI or server call it directly.
//! * **Files**: [`output`] is the one writer: single files through a unique temporary file and a
//!   rename, whole output sets staged and published at once, and their cleanup on SIGINT/SIGTERM.
//! * **Elevation data**: [`dem`] reads SRTM `.hgt`, GeoTIFF and USGS ASCII DEM tiles into a
//!   seamless [`dem::TileSet`] addressed by latitude/longitude; [`geodesy`] gives the local metric
//!   frame the planner works in; [`terrain`] is the one trait through which the planner sees the
//!   ground, implemented by real DEMs and by the paper's synthetic Bezier and urban terrains.
//! * **Inputs**: [`checkpoints`] reads, validates (one function for `plan` and
//!   `checkpoints check`) and generates checkpoint sets.
//! * **Planning**: [`plan`] is the enhanced genetic algorithm of Pehlivanoglu & Pehlivanoglu
//!   (Applied Soft Computing 112, 2021, 107796): Ant System ordering, a closed centripetal cubic
//!   spline, the penalty utility and the GA_1..GA_5 initial populations.
//! * **Missions**: [`mission`] is the single mission model, its file formats (QGroundControl
//!   `.plan`, QGC WPL 110 `.waypoints`, GeoJSON, KML), the spline-to-waypoint discretisation and
//!   the leg-by-leg terrain check; [`render`] draws the map and profile pictures.
//! * **Vehicle link**: [`link`] is the MAVLink mission protocol (a sans-IO core plus a tokio
//!   driver) for upload, download-and-verify and clear.
//! * **Study**: [`experiment`] reproduces the paper's GA_1..GA_5 convergence study.

#![deny(clippy::float_cmp)]

pub mod app;
pub mod checkpoints;
pub mod cli;
pub mod dem;
pub mod error;
pub mod experiment;
pub mod geodesy;
pub mod link;
pub mod mission;
pub mod output;
pub mod plan;
pub mod render;
pub mod terrain;
