//! Forward simulation of lever propulsion (issue 5): the chair a subject sits in ([`chair`]),
//! the plant (two arms, levers, one-way clutches, wheel on a slope: [`plant`]) and the Matsuoka
//! oscillator controller ([`controller`]), run by one step loop ([`run`]). Errors: [`SimError`]
//! (a plant parameter out of range is a [`crate::settings::SettingError`] keyed `plant.<field>`).

pub mod batch;
pub mod chair;
pub mod clutch;
pub mod controller;
mod error;
pub mod matsuoka;
pub mod metrics;
pub mod plant;
pub mod run;

pub use error::SimError;
