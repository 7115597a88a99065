//! Forward simulation of lever propulsion (issue 5): the plant (two arms, levers, one-way
//! clutches, wheel on a slope) and the Matsuoka oscillator controller. Errors: [`SimError`]
//! (a plant parameter out of range is a [`crate::settings::SettingError`] keyed `plant.<field>`).

pub mod clutch;
pub mod controller;
mod error;
pub mod job;
pub mod matsuoka;
pub mod metrics;
pub mod plant;
pub mod run;

pub use error::SimError;
