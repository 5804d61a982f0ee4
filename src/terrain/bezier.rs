//! The paper's rural terrains: random Bezier surfaces (paper eq. 3). Owned by the planner work.
