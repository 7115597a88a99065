//! OpenSim exports: joint angles as a `.mot` (degrees, the layout of OpenSim's IK output) and joint
//! torques as a `.sto` (N·m, the layout and `<coordinate>_moment` labels of OpenSim's inverse
//! dynamics output), written with [`crate::readers::mot::write_mot`].
//!
//! Columns are the series' `q.<joint>` (rad, converted to degrees) or `tau.<joint>` (N·m)
//! channels, in channel order, labelled with the joint name (the coordinate name of the model
//! propel built, [`crate::anthro::arm_urdf`]); time in s from the series' time base. Missing
//! samples are written as `NaN`: OpenSim's `TimeSeriesTable` reads them as NaN, but its legacy
//! `Storage` reader (used by the Analyze and ID tools) stops after the first row holding one, so a
//! trial with gaps loads into those tools only up to its first gap.

use crate::readers::mot::write_mot;
use crate::series::{Samples, TimeSeries};

/// The scalar channels named `<prefix><joint>`: (joint, samples).
fn columns<'a>(ts: &'a TimeSeries, prefix: &str) -> Vec<(&'a str, &'a [f64])> {
    ts.channels
        .iter()
        .filter_map(|c| match (c.name.strip_prefix(prefix), &c.samples) {
            (Some(j), Samples::Scalar(v)) => Some((j, v.as_slice())),
            _ => None,
        })
        .collect()
}

/// A `.mot` of the `q.<joint>` channels of `ts` (rad → degrees, `inDegrees=yes`); None when `ts`
/// has none.
pub fn angles_mot(name: &str, ts: &TimeSeries) -> Option<String> {
    let cols = columns(ts, "q.");
    if cols.is_empty() {
        return None;
    }
    let deg: Vec<(&str, Vec<f64>)> =
        cols.iter().map(|(j, v)| (*j, v.iter().map(|x| x.to_degrees()).collect())).collect();
    let refs: Vec<(&str, &[f64])> = deg.iter().map(|(j, v)| (*j, v.as_slice())).collect();
    Some(write_mot(name, true, &ts.times(), &refs))
}

/// A `.sto` of the `tau.<joint>` channels of `ts` (N·m, labels `<joint>_moment`, `inDegrees=no`);
/// None when `ts` has none.
pub fn torques_sto(name: &str, ts: &TimeSeries) -> Option<String> {
    let cols = columns(ts, "tau.");
    if cols.is_empty() {
        return None;
    }
    let labels: Vec<String> = cols.iter().map(|(j, _)| format!("{j}_moment")).collect();
    let refs: Vec<(&str, &[f64])> = labels.iter().zip(&cols).map(|(l, (_, v))| (l.as_str(), *v)).collect();
    Some(write_mot(name, false, &ts.times(), &refs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::{Channel, ChannelKind};

    /// π/2 rad is written as 90 degrees, torques as given with OpenSim's `_moment` labels, and the
    /// files parse back with propel's own .mot reader to the same numbers (degrees → rad).
    #[test]
    fn angles_in_degrees_torques_with_moment_labels() {
        let mut ts = TimeSeries::new("t", 100.0, 0.5, 3);
        let q = vec![std::f64::consts::FRAC_PI_2, f64::NAN, -0.25];
        ts.push(Channel::scalar("q.elbow_flex_r", ChannelKind::Angle, "rad", "rad", q.clone()));
        ts.push(Channel::scalar("tau.elbow_flex_r", ChannelKind::Moment, "N·m", "N·m", vec![1.5, -2.0, 0.0]));
        let mot = angles_mot("ik", &ts).unwrap();
        assert!(mot.contains("inDegrees=yes") && mot.contains("time\telbow_flex_r\n"), "{mot}");
        assert!(mot.contains("\n0.5\t90\n") && mot.contains("\tNaN\n"), "{mot}");
        let sto = torques_sto("id", &ts).unwrap();
        assert!(sto.contains("inDegrees=no") && sto.contains("time\telbow_flex_r_moment\n"), "{sto}");
        assert!(sto.contains("\n0.51\t-2\n"), "{sto}");
        let back = crate::readers::mot::read(mot.as_bytes(), "ik.mot").unwrap();
        let s = &back.streams[0];
        let Samples::Scalar(v) = &s.channels.iter().find(|c| c.name.contains("elbow_flex_r")).unwrap().samples else {
            panic!("scalar expected")
        };
        assert!((v[0] - q[0]).abs() < 1e-12 && v[1].is_nan() && (v[2] - q[2]).abs() < 1e-12, "{v:?}");
        let empty = TimeSeries::new("e", 100.0, 0.0, 0);
        assert!(angles_mot("x", &empty).is_none() && torques_sto("x", &empty).is_none());
    }
}
