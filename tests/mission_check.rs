//! Integration tests: mission_check.
