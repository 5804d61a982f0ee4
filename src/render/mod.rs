//! Pictures: the mission map and the altitude profile (issue 4).
