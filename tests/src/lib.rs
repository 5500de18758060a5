//! End-to-end tests of waymark live in `tests/tests.rs`; this library is empty.
