//! Conversion of a parsed TRC file to a [`Recording`]: markers in m, the axis
//! decision, the time base, unique channel names, and the facts and provenance.

use super::Trc;
use super::time::time_base;
use crate::series::{AxisMap, Channel, ChannelKind, ISB_FRAME, Recording, TimeSeries};
use std::collections::{HashMap, HashSet};

/// Makes channel names unique by appending `_2`, `_3`, ... to repeats (linear
/// time: a set of names taken and the next suffix per name). Returns the names
/// and how many were renamed.
pub(crate) fn unique_names(names: &[String]) -> (Vec<String>, usize) {
    let mut taken: HashSet<String> = names.iter().cloned().collect();
    let mut seen: HashSet<&str> = HashSet::with_capacity(names.len());
    let mut next: HashMap<&str, usize> = HashMap::new();
    let mut out = Vec::with_capacity(names.len());
    let mut renamed = 0;
    for name in names {
        if seen.insert(name.as_str()) {
            out.push(name.clone());
            continue;
        }
        let k = next.entry(name.as_str()).or_insert(2);
        let mut candidate = format!("{name}_{k}");
        while taken.contains(&candidate) {
            *k += 1;
            candidate = format!("{name}_{k}");
        }
        *k += 1;
        taken.insert(candidate.clone());
        renamed += 1;
        out.push(candidate);
    }
    (out, renamed)
}

/// Converts a parsed TRC file to a [`Recording`] with one stream `"markers"`:
/// one [`ChannelKind::Marker`] point channel per marker in m (converted from
/// `Units`), NaN where missing; rate in Hz and start in s from [`time_base`].
///
/// Frame: `axes` (source → ISB) is applied when given; otherwise the file's axes
/// are assumed to be ISB already (Y up, X forward, as in OpenSim and the fei-nta
/// files) and that assumption is recorded.
pub fn to_recording(trc: &Trc, file: &str, axes: Option<AxisMap>) -> Recording {
    let tb = time_base(trc);
    let map = axes.unwrap_or(AxisMap::IDENTITY);
    let s = trc.unit_scale;
    let mut ts = TimeSeries::new("markers", tb.rate_hz, tb.start_s, tb.len);
    let (channel_names, renamed) = unique_names(&trc.labels);
    let mut per_marker_missing = Vec::new();
    for (m, name) in channel_names.iter().enumerate() {
        let mut v = vec![[f64::NAN; 3]; tb.len];
        if let Some(track) = trc.points.get(m) {
            for (p, &ix) in track.iter().zip(&tb.index) {
                if p.iter().all(|c| c.is_finite())
                    && let Some(slot) = v.get_mut(ix)
                {
                    *slot = map.apply([p[0] * s, p[1] * s, p[2] * s]);
                }
            }
        }
        let ch = Channel::point(name.clone(), ChannelKind::Marker, "m", &trc.units, v);
        let missing = ch.n_missing();
        if missing > 0 {
            per_marker_missing.push(format!("{name} {missing}"));
        }
        ts.push(ch);
    }
    ts.frame = ISB_FRAME.to_string();
    let frame_decision = match axes {
        Some(a) if !a.is_identity() => format!("axes mapped to ISB: {}", a.describe()),
        Some(_) => "axes given as identity: file axes are ISB (X forward, Y up, Z right)".to_string(),
        None => "assumed: file axes taken as ISB already (Y up, X forward, Z right, as OpenSim/Motion Analysis \
                 files); no axis change"
            .to_string(),
    };
    let unit_note = if s == 1.0 {
        format!("Units {} (no conversion)", trc.units)
    } else {
        format!("Units {} -> m (x {s})", trc.units)
    };
    let total_samples = trc.n_markers() * trc.n_rows();
    let pft: Vec<&str> = trc.path_file_type.iter().map(|c| c.trim()).filter(|c| !c.is_empty()).collect();
    ts.provenance.push(format!(
        "read {file}: TRC ({}), {} markers x {} rows",
        pft.join(" "),
        trc.n_markers(),
        trc.n_rows()
    ));
    ts.provenance.push(unit_note.clone());
    ts.provenance.push(format!("time: {}", tb.policy));
    ts.provenance.push(format!("frame: {frame_decision}"));
    ts.provenance.push(format!(
        "missing samples (empty cells, NaN tokens, short rows, unparseable cells) -> NaN: {} of {total_samples}",
        trc.n_missing_samples
    ));
    if !trc.extra_names.is_empty() {
        ts.provenance.push(format!("names without coordinates ignored: {}", trc.extra_names.join(", ")));
    }
    if trc.n_rows_extra_values > 0 {
        ts.provenance.push(format!(
            "values beyond the {} marker columns ignored in {} rows",
            trc.n_markers(),
            trc.n_rows_extra_values
        ));
    }
    if renamed > 0 {
        ts.provenance.push(format!("{renamed} repeated marker names made unique with _2, _3, ..."));
    }
    for w in &trc.warnings {
        ts.provenance.push(format!("warning: {w}"));
    }
    for (k, v) in &trc.header {
        ts.meta.insert(format!("trc.{k}"), v.clone());
    }
    ts.meta.insert("source_format".into(), "TRC".into());
    ts.meta.insert("source_units".into(), trc.units.clone());
    ts.meta.insert("frame_decision".into(), frame_decision.clone());

    let opt = |o: Option<usize>| o.map(|v| v.to_string()).unwrap_or_else(|| "absent".into());
    let mut facts: Vec<(String, String)> = vec![
        ("format".into(), "TRC".into()),
        ("file".into(), file.to_string()),
        ("PathFileType".into(), pft.join(" ")),
        ("DataRate".into(), format!("{} Hz", trc.data_rate)),
        ("CameraRate".into(), trc.camera_rate.map(|r| format!("{r} Hz")).unwrap_or_else(|| "absent".into())),
        (
            "NumFrames".into(),
            format!("header {}, data rows {}, samples {}", opt(trc.num_frames_header), trc.n_rows(), tb.len),
        ),
        (
            "NumMarkers".into(),
            format!(
                "header {}, names {}, axis-row triplets {}, markers used {}",
                opt(trc.num_markers_header),
                trc.names.len(),
                opt(trc.axis_triplets),
                trc.n_markers()
            ),
        ),
        ("marker count rule".into(), trc.marker_count_rule.clone()),
        (
            "names without coordinates".into(),
            if trc.extra_names.is_empty() { "none".into() } else { trc.extra_names.join(", ") },
        ),
        ("Units".into(), unit_note),
        ("time".into(), tb.policy.clone()),
        ("Frame#".into(), tb.frames_note.clone()),
        ("rate".into(), format!("{} Hz, start {} s", tb.rate_hz, tb.start_s)),
        ("frame".into(), frame_decision),
        (
            "missing samples".into(),
            format!(
                "{} of {total_samples} marker samples; {} of {} markers have gaps; {} partial samples",
                trc.n_missing_samples,
                per_marker_missing.len(),
                trc.n_markers(),
                trc.n_partial_samples
            ),
        ),
        (
            "missing per marker".into(),
            if per_marker_missing.is_empty() { "none".into() } else { per_marker_missing.join(", ") },
        ),
        (
            "cells".into(),
            format!(
                "{} empty, {} NaN tokens, {} absent (short rows), {} unparseable",
                trc.n_blank_cells, trc.n_nan_tokens, trc.n_absent_cells, trc.n_unparseable
            ),
        ),
        (
            "ragged rows".into(),
            format!(
                "{} ({} short, {} with values beyond the marker columns); widest row {} cells",
                trc.n_ragged_rows, trc.n_short_rows, trc.n_rows_extra_values, trc.max_fields_per_row
            ),
        ),
        ("line endings".into(), trc.line_endings.clone()),
    ];
    if !trc.unparseable_examples.is_empty() {
        facts.push(("unparseable cells".into(), trc.unparseable_examples.join("; ")));
    }
    if trc.n_frames_inferred > 0 {
        facts.push(("Frame# inferred".into(), format!("{} empty Frame# cells = previous + 1", trc.n_frames_inferred)));
    }
    if trc.n_blank_lines > 0 {
        facts.push(("blank lines skipped".into(), trc.n_blank_lines.to_string()));
    }
    if let Some(orig) = trc.header_value("OrigNumFrames") {
        facts.push(("OrigNumFrames".into(), orig.to_string()));
    }
    if !trc.warnings.is_empty() {
        facts.push(("warnings".into(), trc.warnings.join("; ")));
    }
    Recording { format: "TRC".into(), source: file.to_string(), facts, streams: vec![ts] }
}
