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

use crate::kinetics::inverse_dynamics::GRIP_FRAMES;
use crate::model::Model;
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
    degrees_mot(name, ts, 0..ts.len)
}

/// The longest run of consecutive rows in which every column is finite (the first such run on a
/// tie; empty when no row is): OpenSim's Storage reader, which its tools use, stops at the first
/// row holding a NaN, so files for those tools hold one gap-free run.
pub fn longest_finite_run(columns: &[&[f64]], rows: usize) -> std::ops::Range<usize> {
    let (mut best, mut start) = (0..0, None);
    for i in 0..=rows {
        let ok = i < rows && columns.iter().all(|c| c.get(i).is_some_and(|v| v.is_finite()));
        match (ok, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s > best.len() {
                    best = s..i;
                }
                start = None;
            }
            _ => {}
        }
    }
    best
}

/// [`angles_mot`] over the rows `rows` only (e.g. a [`longest_finite_run`]).
pub fn angles_mot_rows(name: &str, ts: &TimeSeries, rows: std::ops::Range<usize>) -> Option<String> {
    if rows.is_empty() {
        return None;
    }
    degrees_mot(name, ts, rows)
}

/// The `q.<joint>` channels of `ts` over `rows`, rad → degrees, as a `.mot`; None without any.
fn degrees_mot(name: &str, ts: &TimeSeries, rows: std::ops::Range<usize>) -> Option<String> {
    let cols = columns(ts, "q.");
    if cols.is_empty() {
        return None;
    }
    let deg: Vec<(&str, Vec<f64>)> =
        cols.iter().map(|(j, v)| (*j, v[rows.clone()].iter().map(|x| x.to_degrees()).collect())).collect();
    let refs: Vec<(&str, &[f64])> = deg.iter().map(|(j, v)| (*j, v.as_slice())).collect();
    Some(write_mot(name, true, &ts.times()[rows], &refs))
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

/// The hand loads of an inverse-dynamics series as OpenSim external loads: the data file (`.mot`)
/// and the `ExternalLoads` set (`.xml`) that names it, so OpenSim's InverseDynamicsTool applies
/// the loads propel applied.
pub struct ExternalLoadsFiles {
    /// Columns per loaded hand `<s>`: `hand_<s>_force_v{x,y,z}` (N, ground axes),
    /// `hand_<s>_force_p{x,y,z}` (the grip point in the hand body, m, constant) and
    /// `hand_<s>_torque_{x,y,z}` (N·m, ground axes).
    pub mot: String,
    pub xml: String,
}

/// [`ExternalLoadsFiles`] of an `id` series (`hand_force_<s>`, `hand_moment_<s>`: the load the hand
/// applies to the handle, world axes, moment about the model's grip point) on `model` (whose
/// `.osim` is [`crate::model::osim::to_osim`]). What acts on the hand is minus that load: a force
/// −F at the grip point (fixed in the hand body: the `grip_<s>` frame's origin) plus a couple −M.
/// `datafile` is the name the `.xml` gives for the `.mot` (relative to the `.xml`'s folder).
/// Only the rows `rows` are written (OpenSim's tools stop at a NaN row: pass the
/// [`longest_finite_run`] of the loads and angles). None when the series has no hand load or the
/// model no grip frame for it.
pub fn external_loads(
    name: &str,
    ts: &TimeSeries,
    model: &Model,
    datafile: &str,
    rows: std::ops::Range<usize>,
) -> Option<ExternalLoadsFiles> {
    let mut labels: Vec<String> = Vec::new();
    let mut values: Vec<Vec<f64>> = Vec::new();
    let mut forces = String::new();
    for (side, frame) in GRIP_FRAMES {
        let s = side.letter();
        let (Some(f), Some(m)) = (ts.point(&format!("hand_force_{s}")), ts.point(&format!("hand_moment_{s}"))) else {
            continue;
        };
        if rows.end > f.len().min(m.len()) || !f[rows.clone()].iter().any(|v| v.iter().all(|x| x.is_finite())) {
            continue;
        }
        let Some(fr) = model.frame_index(frame).map(|k| &model.frames()[k]) else { continue };
        let Some(joint) = fr.parent else { continue };
        let body = &model.joints()[joint].link;
        let p = fr.placement.translation;
        let id = format!("hand_{s}");
        for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
            labels.push(format!("{id}_force_v{axis}"));
            values.push(f[rows.clone()].iter().map(|v| -v[k]).collect());
        }
        for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
            labels.push(format!("{id}_force_p{axis}"));
            values.push(vec![p[k]; rows.len()]);
        }
        for (k, axis) in ["x", "y", "z"].into_iter().enumerate() {
            labels.push(format!("{id}_torque_{axis}"));
            values.push(m[rows.clone()].iter().map(|v| -v[k]).collect());
        }
        forces.push_str(&format!(
            "\t\t\t<ExternalForce name=\"{id}\">\n\t\t\t\t<applied_to_body>{body}</applied_to_body>\n\
             \t\t\t\t<force_expressed_in_body>ground</force_expressed_in_body>\n\
             \t\t\t\t<point_expressed_in_body>{body}</point_expressed_in_body>\n\
             \t\t\t\t<force_identifier>{id}_force_v</force_identifier>\n\
             \t\t\t\t<point_identifier>{id}_force_p</point_identifier>\n\
             \t\t\t\t<torque_identifier>{id}_torque_</torque_identifier>\n\
             \t\t\t\t<data_source_name>{datafile}</data_source_name>\n\t\t\t</ExternalForce>\n"
        ));
    }
    if labels.is_empty() || rows.is_empty() {
        return None;
    }
    let refs: Vec<(&str, &[f64])> = labels.iter().zip(&values).map(|(l, v)| (l.as_str(), v.as_slice())).collect();
    let mot = write_mot(name, false, &ts.times()[rows], &refs);
    let xml = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\" ?>\n<OpenSimDocument Version=\"40000\">\n\
         \t<ExternalLoads name=\"externalloads\">\n\t\t<objects>\n{forces}\t\t</objects>\n\
         \t\t<datafile>{datafile}</datafile>\n\t</ExternalLoads>\n</OpenSimDocument>\n"
    );
    Some(ExternalLoadsFiles { mot, xml })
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
