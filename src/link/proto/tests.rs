//! Unit tests of the sans-IO machines with a virtual clock (see `mod.rs`).
