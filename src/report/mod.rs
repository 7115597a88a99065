//! Reports (issue 7): figure style and writers.

pub mod plot;
