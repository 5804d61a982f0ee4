//! Integration tests: link_transfer.
