//! The paper's urban terrains: 160 random rectangular prisms (paper eq. 4). Owned by the planner work.
