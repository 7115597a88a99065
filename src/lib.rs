//! propel: a staged, cached pipeline for wheelchair propulsion biomechanics.
//! See ARCHITECTURE.md for the layout and data flow.

pub mod anthro;
pub mod atomic;
pub mod bench;
pub mod calibration;
pub mod cli;
pub mod config;
pub mod cycles;
pub mod dynamics;
pub mod dynamics_cli;
pub mod ik;
pub mod inspect;
pub mod kinetics;
pub mod model;
pub mod optim;
pub mod paper;
pub mod parquet_io;
pub mod preprocess;
pub mod readers;
pub mod real;
pub mod report;
pub mod series;
pub mod settings;
pub mod signal;
pub mod sim;
pub mod stages;
pub mod stats;
pub mod synth;
pub mod tables;
pub mod types;
pub mod validation;
