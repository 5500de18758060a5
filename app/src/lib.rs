//! The `waymark` application: the wiring of maps, voice and backends into commands.
//!
//! `main.rs` is the command line; this library holds the commands so that end-to-end
//! tests can run them (`waymark::demo::simulate`).

pub mod config;
pub mod demo;
#[cfg(feature = "opencv")]
pub mod detect_cmd;
pub mod eval_cmd;
pub mod font;
pub mod guide;
pub mod guide_live;
pub mod map_cmd;
pub mod map_sim;
pub mod place;
pub mod plan;
pub mod render;
pub mod sweep;
