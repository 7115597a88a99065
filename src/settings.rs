//! The error of a configuration value that is out of range or inconsistent: [`SettingError`].
//! Every section type (`IkConfig`, `IdConfig`, `CyclesConfig`, ...) lives with the code it
//! configures and checks itself with a `validate()` returning it; the config file loader
//! ([`crate::config`]) adds the file and the line.

/// A configuration value that cannot be used: `key` is its dotted path in pipeline.toml
/// (`id.cutoff_hz`, `optimize.ga.population`), `message` what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct SettingError {
    pub key: String,
    pub message: String,
}

impl SettingError {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> SettingError {
        SettingError { key: key.into(), message: message.into() }
    }
}

/// `Ok` when `v` is finite and within `lo..=hi`, else an error naming `key`, the value and the
/// range (in `unit`, which may be empty).
pub fn check_range(key: &str, v: f64, lo: f64, hi: f64, unit: &str) -> Result<(), SettingError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
        Err(SettingError::new(key, format!("{v} must be within {lo}..{hi}{unit}")))
    }
}

/// The environment variable that names a file the stage runner appends `subject\tstage\tseconds`
/// to for every stage it executes (`pipeline bench run` sets it for its child run).
pub const STAGE_TIMES_ENV: &str = "PROPEL_STAGE_TIMES";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_key_value_and_range() {
        assert!(check_range("a.b", 1.0, 0.0, 2.0, "s").is_ok());
        let e = check_range("a.b", 3.0, 0.0, 2.0, "s").unwrap_err();
        assert_eq!(e.to_string(), "a.b: 3 must be within 0..2 s");
        assert!(check_range("a.b", f64::NAN, 0.0, 2.0, "").is_err());
    }
}
