//! The `waymark` application: the wiring of maps, voice and backends into commands.
//!
//! `main.rs` is the command line; this library holds the commands so that end-to-end
//! tests can run them (`waymark::demo::simulate`). The commands are thin front-ends: the
//! two pipelines (prepare a building, guide a person) are `waymark-pipeline`.

#[cfg(feature = "opencv")]
pub mod calibrate_cmd;
pub mod config;
pub mod conversations;
pub mod demo;
#[cfg(feature = "opencv")]
pub mod detect_cmd;
pub mod eval_cmd;
pub mod files;
pub mod follow_cmd;
pub mod guide;
pub mod guide_live;
pub mod listen_cmd;
pub mod map_cmd;
pub mod map_sim;
pub mod map_survey;
pub mod plan;
pub mod rig_check;
pub mod site;
pub mod store_cmd;
pub mod sweep;
