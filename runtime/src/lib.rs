//! # robrl-runtime
//!
//! How robrl's actor cores live and are driven: the `robrl` command line, experiments,
//! results files, tables, plots and benchmarks.

pub mod actors;
pub mod bench;
pub mod cli;
pub mod config;
pub mod experiment;
pub mod plot;
pub mod prior_store;
pub mod report;
pub mod results;
pub mod supervisor;
pub mod transport;
pub mod up;
pub mod wire;
