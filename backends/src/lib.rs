//! `waymark-backends`: the world outside.
#![deny(missing_docs)]
