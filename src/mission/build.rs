//! Spline to altitude-safe waypoints (issue 4). STATUS: skeleton; the flyable-mission work fills it in.
