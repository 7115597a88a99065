//! Tests of the TRC reader: hand-written files for each quirk of the module docs,
//! prefixes and mutations, and the fei-nta files when present.

use super::*;
use crate::series::TimeSeries;

/// A hand-written file: CRLF, trailing tabs, a label with spaces, a blank line
/// after the axis row, empty cells, NaN tokens in three spellings, scientific
/// notation, a short row, cm units and a non-integer rate.
const SMALL: &str = "PathFileType\t4\t(X/Y/Z)\tsmall.trc\t\r\n\
    DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\t\r\n\
    119.5\t119.5\t  4\t2\tcm\t119.5\t1\t9\t\r\n\
    Frame#\tTime\t A b \t\t\tC\t\t\t\r\n\
    \t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\r\n\
    \r\n\
    1\t0.000\t1.5\t2.5\t-3.5\t1E+01\t2e-1\t-3.0E0\t\r\n\
    2\t0.008\t\t2.0\t3.0\tNaN\tnan\tNAN\t\r\n\
    3\t0.017\t4\t5\t6\t7\t8\r\n\
    4\t0.025\t1\t2\t3\t4\t5\t6\t\r\n";

fn small() -> Trc {
    parse(SMALL.as_bytes(), "small.trc").expect("small TRC parses")
}

#[test]
fn small_file_header_labels_and_counts() {
    let t = small();
    assert_eq!(t.line_endings, "CRLF");
    assert_eq!(t.names, vec!["A b", "C"]);
    assert_eq!(t.labels, vec!["A b", "C"]);
    assert_eq!(t.axis_triplets, Some(2));
    assert_eq!(t.data_rate, 119.5);
    assert_eq!(t.num_frames_header, Some(4));
    assert_eq!(t.header_value("OrigNumFrames"), Some("9"));
    assert_eq!(t.units, "cm");
    assert_eq!(t.frames, vec![1, 2, 3, 4]);
    assert_eq!(t.n_blank_lines, 1);
    // Row 2: one empty cell (marker 1) and three NaN tokens (marker 2);
    // row 3: marker 2 lacks Z (short row).
    assert_eq!(t.n_blank_cells, 1);
    assert_eq!(t.n_nan_tokens, 3);
    assert_eq!(t.n_absent_cells, 1);
    assert_eq!(t.n_missing_samples, 3);
    assert_eq!(t.n_partial_samples, 2);
    assert_eq!(t.n_short_rows, 1);
    assert_eq!(t.n_ragged_rows, 1);
    assert_eq!(t.points[0][0], [1.5, 2.5, -3.5]);
    assert_eq!(t.points[1][0], [10.0, 0.2, -3.0]);
    assert!(t.points[0][1].iter().all(|c| c.is_nan()));
    assert!(t.points[1][2].iter().all(|c| c.is_nan()));
    assert_eq!(t.points[0][2], [4.0, 5.0, 6.0]);
}

#[test]
fn small_file_recording_is_metres_and_frame_time() {
    let rec = read(SMALL.as_bytes(), "small.trc", None).unwrap();
    let ts = rec.stream("markers").unwrap();
    assert_eq!(ts.len, 4);
    assert_eq!(ts.rate_hz, 119.5);
    assert_eq!(ts.start_s, 0.0);
    let a = ts.channel("A b").unwrap();
    assert_eq!(a.unit, "m");
    assert_eq!(a.source_unit, "cm");
    let Samples::Point(p) = &a.samples else { panic!("point channel") };
    assert!((p[0][0] - 0.015).abs() < 1e-15 && (p[0][2] + 0.035).abs() < 1e-15);
    assert_eq!(a.n_missing(), 1);
    assert!(ts.provenance.iter().any(|p| p.contains("assumed")));
    assert!(rec.facts.iter().any(|(k, v)| k == "frame" && v.starts_with("assumed")));
}

use crate::series::Samples;

#[test]
fn axis_map_is_applied() {
    // Z-up lab with X forward: ISB Y = +Z_src, ISB Z = -Y_src.
    let map = AxisMap::from_forward_up((0, 1.0), (2, 1.0)).unwrap();
    let rec = read(SMALL.as_bytes(), "small.trc", Some(map)).unwrap();
    let Samples::Point(p) = &rec.streams[0].channels[0].samples else { panic!() };
    let want = [0.015, -0.035, -0.025];
    for k in 0..3 {
        assert!((p[0][k] - want[k]).abs() < 1e-15, "{:?}", p[0]);
    }
}

#[test]
fn truncated_header_and_bad_units_are_errors_with_lines() {
    let e = parse(b"PathFileType\t4\t(X/Y/Z)\tBTK\t\nDataRate\tCameraRate\n", "t.trc").unwrap_err();
    assert_eq!(e.at, "line 3");
    assert!(e.message.contains("unexpected end of file"), "{e}");
    let bad = SMALL.replace("\tcm\t", "\tinch\t");
    let e = parse(bad.as_bytes(), "u.trc").unwrap_err();
    assert_eq!(e.at, "line 3");
    assert!(e.message.contains("inch"), "{e}");
    let bad = SMALL.replace("119.5\t119.5", "0\t119.5");
    assert_eq!(parse(bad.as_bytes(), "r.trc").unwrap_err().at, "line 3");
    let bad = SMALL.replace("\r\n3\t", "\r\nthree\t");
    assert_eq!(parse(bad.as_bytes(), "f.trc").unwrap_err().at, "line 9");
    assert_eq!(parse(b"Frame#,Time\n1,2\n3\n4\n5\n", "x.csv").unwrap_err().at, "line 1");
}

#[test]
fn time_column_offset_and_disagreeing_rate() {
    // Time = Frame# / rate: consistent spacing, the file's first time is kept.
    let off = SMALL.replace("0.000\t", "0.00837\t").replace("0.008\t", "0.01674\t");
    let off = off.replace("0.017\t", "0.02510\t").replace("0.025\t", "0.03347\t");
    let tb = time_base(&parse(off.as_bytes(), "o.trc").unwrap());
    assert_eq!(tb.rate_hz, 119.5);
    assert!((tb.start_s - 0.00837).abs() < 1e-12);
    // Rows 0.04 s apart although DataRate says 119.5: the rate comes from the Time column.
    let ds = SMALL.replace("0.008\t", "0.04\t").replace("0.017\t", "0.08\t").replace("0.025\t", "0.12\t");
    let tb = time_base(&parse(ds.as_bytes(), "d.trc").unwrap());
    assert!((tb.rate_hz - 25.0).abs() < 1e-9, "{}", tb.rate_hz);
    assert_eq!(tb.len, 4);
}

#[test]
fn frame_gaps_are_filled_with_nan() {
    let gap = SMALL.replace("\r\n3\t0.017", "\r\n5\t0.0335").replace("\r\n4\t0.025", "\r\n6\t0.0418");
    let rec = read(gap.as_bytes(), "g.trc", None).unwrap();
    let ts = &rec.streams[0];
    assert_eq!(ts.len, 6);
    assert_eq!(ts.channels[0].n_missing(), 3); // row 2 and the two filled frames
}

#[test]
fn more_names_than_triplets() {
    let f = "PathFileType\t4\t(X/Y/Z)\tv.trc\n\
        DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n100\t100\t2\t1\tmm\n\
        Frame#\tTime\tA\t\t\tV_virtual\t\t\t\n\t\tX1\tY1\tZ1\t\n\n\
        1\t0\t1\t2\t3\t\n2\t0.01\t4\t5\t6\t7\t8\t9\t\n";
    let t = parse(f.as_bytes(), "v.trc").unwrap();
    assert_eq!(t.labels, vec!["A"]);
    assert_eq!(t.extra_names, vec!["V_virtual"]);
    assert_eq!(t.n_rows_extra_values, 1);
    assert_eq!(t.max_markers_present_in_rows, 2);
    assert_eq!(t.points[0][1], [4.0, 5.0, 6.0]);
}

#[test]
fn repeated_names_become_unique() {
    let names: Vec<String> = ["a", "a_2", "a", "b", "a"].iter().map(|s| s.to_string()).collect();
    assert_eq!(unique_names(&names), (vec!["a".into(), "a_2".into(), "a_3".into(), "b".into(), "a_4".into()], 2));
    for t in ["NaN", "nan", "-NAN", "nan(ind)", "-1.#IND", "1.#QNAN"] {
        assert_eq!(classify(t), Tok::Nan, "{t}");
    }
    assert_eq!(classify(" -2.73E-01 "), Tok::Num(-0.273));
    assert_eq!((classify("inf"), classify("1,5"), classify(" \t")), (Tok::Bad, Tok::Bad, Tok::Blank));
}

#[test]
fn huge_header_counts_do_not_allocate() {
    // Without names the header count is not used (no markers, a warning).
    let f = "PathFileType\t4\n\
        DataRate\tNumMarkers\tUnits\n100\t999999999999\tmm\nFrame#\tTime\n\n1\t0\n2\t0.01\n";
    let t = parse(f.as_bytes(), "h.trc").unwrap();
    assert_eq!((t.n_markers(), t.points.len(), t.n_rows()), (0, 0, 2));
    assert!(t.warnings[0].contains("NumMarkers 999999999999"), "{:?}", t.warnings);
    // A huge axis row is bounded by the input: it is only as long as the line.
    let axis: String = (1..=2000).map(|k| format!("X{k}\tY{k}\tZ{k}\t")).collect();
    let f = format!("PathFileType\t4\nDataRate\tUnits\n100\tmm\nFrame#\tTime\tA\n\t\t{axis}\n1\t0\n");
    let t = parse(f.as_bytes(), "h.trc").unwrap();
    assert_eq!(t.n_markers(), 2000);
}

/// An empty name row (line 4 is only `Frame#` and `Time`): no labels, no markers
/// and no invented `Marker<k>` names, but a warning in the parse result, the
/// recording's `warnings` fact and its provenance. Rows and times are kept.
#[test]
fn empty_label_row_gives_no_labels_and_a_warning() {
    let f = "PathFileType\t4\t(X/Y/Z)\tu.trc\n\
        DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n100\t100\t2\t2\tmm\n\
        Frame#\tTime\t\t\t\t\t\t\t\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n\
        1\t0\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t2\t3\t4\t5\t6\n";
    let t = parse(f.as_bytes(), "u.trc").unwrap();
    assert!(t.names.is_empty());
    assert!(t.labels.is_empty(), "invented labels {:?}", t.labels);
    assert_eq!((t.n_markers(), t.points.len(), t.n_rows()), (0, 0, 2));
    assert_eq!(t.max_markers_present_in_rows, 2);
    assert_eq!(t.warnings.len(), 1, "{:?}", t.warnings);
    assert!(t.warnings[0].starts_with("line 4 names no markers"), "{:?}", t.warnings);
    assert!(t.warnings[0].contains("NumMarkers 2") && t.warnings[0].contains("axis-row triplets 2"));
    let rec = to_recording(&t, "u.trc", None);
    let ts = rec.stream("markers").unwrap();
    assert!(ts.channels.is_empty(), "{:?}", ts.channels.iter().map(|c| &c.name).collect::<Vec<_>>());
    assert_eq!(ts.len, 2);
    assert!(ts.provenance.iter().any(|p| p.starts_with("warning: line 4 names no markers")), "{:?}", ts.provenance);
    assert!(rec.facts.iter().any(|(k, v)| k == "warnings" && v.contains("line 4 names no markers")), "{:?}", rec.facts);
    // Names present: no warning.
    assert!(small().warnings.is_empty(), "{:?}", small().warnings);
}

/// OpenSim Moco writes the header value row with doubled tabs
/// (`100.0<TAB><TAB>100.0<TAB><TAB>3...`); OpenSim reads it (whitespace tokens,
/// empty tokens skipped), so the keys get their values, not `Units "3"`. The data
/// rows stay positional: the empty cells of row 2 are a missing marker.
#[test]
fn header_value_row_with_doubled_tabs_is_read_like_opensim() {
    let f = "PathFileType\t4\t(X/Y/Z)\tmoco.trc\n\
        DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n\
        100.0\t\t100.0\t\t3\t\t2\t\tm\t\t100.0\t\t1\t\t3\n\
        Frame#\tTime\tA\t\t\tB\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n\
        1\t0\t1\t2\t3\t4\t5\t6\n2\t0.01\t\t\t\t4\t5\t6\n3\t0.02\t7\t8\t9\t\t\t\n";
    let t = parse(f.as_bytes(), "moco.trc").unwrap_or_else(|e| panic!("{e}"));
    let h: Vec<(&str, &str)> = t.header.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
    assert_eq!(
        h,
        [
            ("DataRate", "100.0"),
            ("CameraRate", "100.0"),
            ("NumFrames", "3"),
            ("NumMarkers", "2"),
            ("Units", "m"),
            ("OrigDataRate", "100.0"),
            ("OrigDataStartFrame", "1"),
            ("OrigNumFrames", "3")
        ]
    );
    assert_eq!(
        (t.data_rate, t.camera_rate, t.num_frames_header, t.num_markers_header),
        (100.0, Some(100.0), Some(3), Some(2))
    );
    assert_eq!((t.units.as_str(), t.unit_scale), ("m", 1.0));
    assert_eq!(t.labels, ["A", "B"]);
    assert_eq!(t.points[0][0], [1.0, 2.0, 3.0]);
    assert!(t.points[0][1].iter().all(|c| c.is_nan()));
    assert_eq!(t.points[1][1], [4.0, 5.0, 6.0]);
    assert_eq!(t.points[0][2], [7.0, 8.0, 9.0]);
    assert!(t.points[1][2].iter().all(|c| c.is_nan()));
    assert_eq!((t.n_blank_cells, t.n_missing_samples), (6, 2));
    // A value row with an empty cell (different token counts) pairs by position.
    let f = "PathFileType\t4\nDataRate\tCameraRate\tUnits\n100\t\tmm\nFrame#\tTime\tA\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n";
    let t = parse(f.as_bytes(), "gap.trc").unwrap();
    assert_eq!((t.header_value("CameraRate"), t.header_value("Units")), (Some(""), Some("mm")));
}

#[test]
fn prefixes_and_mutations_never_panic() {
    let bytes = SMALL.as_bytes();
    for end in 0..=bytes.len() {
        let _ = read(&bytes[..end], "p.trc", None);
    }
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    for _ in 0..2000 {
        let mut b = bytes.to_vec();
        for _ in 0..4 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let pos = (state >> 33) as usize % b.len();
            let choices = b"\t\r\n0123456789.eE-+NaXYZ ";
            b[pos] = choices[(state >> 20) as usize % choices.len()];
        }
        let _ = read(&b, "m.trc", None);
    }
}

fn fei(rel: &str) -> Option<Vec<u8>> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/fei-nta-propulsion").join(rel);
    match std::fs::read(&p) {
        Ok(b) => Some(b),
        Err(_) => {
            eprintln!("skipped: {} not available", p.display());
            None
        }
    }
}

const VIRTUAL: [&str; 6] =
    ["V_mid_elbow_r", "V_mid_elbow_l", "V_mid_wrist_r", "V_mid_wrist_l", "V_mid_trunk_low", "V_mid_trunk_upp"];

fn point(ts: &TimeSeries, name: &str) -> Vec<[f64; 3]> {
    match &ts.channel(name).unwrap().samples {
        Samples::Point(p) => p.clone(),
        Samples::Scalar(_) => panic!("{name} is not a point channel"),
    }
}

fn median_of(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn fei_nta_wc2_facts_from_the_dataset_readme() {
    let Some(b) = fei("day2/trial-02/wc2.trc") else { return };
    let t = parse(&b, "wc2.trc").unwrap();
    assert_eq!(t.n_markers(), 28);
    assert_eq!(t.extra_names, VIRTUAL);
    assert_eq!(t.num_markers_header, Some(28));
    let rec = to_recording(&t, "wc2.trc", None);
    let ts = rec.stream("markers").unwrap();
    assert_eq!(ts.len, 1389);
    assert_eq!(ts.rate_hz, 150.0);
    assert_eq!(ts.start_s, 0.0);
    assert!((ts.time(1388) - 1388.0 / 150.0).abs() < 1e-12);
    // README: all 28 markers present in 594 frames, frames 436..1029.
    let full: Vec<usize> = (0..ts.len).filter(|&i| ts.channels.iter().all(|c| c.samples.present(i))).collect();
    assert_eq!(full.len(), 594);
    assert_eq!((full[0] + 1, full[full.len() - 1] + 1), (436, 1029));
    // README: axle markers at Y ~ 300 mm, RW Z ~ +315, LW Z ~ -317, RW-LW 629 mm (median).
    let rw = point(ts, "RW");
    let lw = point(ts, "LW");
    let y: Vec<f64> = rw.iter().filter(|p| p[1].is_finite()).map(|p| p[1]).collect();
    assert!((median_of(y) - 0.300).abs() < 0.02);
    let rz: Vec<f64> = rw.iter().filter(|p| p[2].is_finite()).map(|p| p[2]).collect();
    let lz: Vec<f64> = lw.iter().filter(|p| p[2].is_finite()).map(|p| p[2]).collect();
    assert!((median_of(rz) - 0.315).abs() < 0.03 && (median_of(lz) + 0.317).abs() < 0.03);
    let d: Vec<f64> = rw
        .iter()
        .zip(&lw)
        .filter(|(a, b)| a[0].is_finite() && b[0].is_finite())
        .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
        .collect();
    assert!((median_of(d) - 0.629).abs() < 0.002);
    assert!(rec.facts.iter().any(|(k, v)| k == "names without coordinates" && v.contains("V_mid_trunk_upp")));
}

#[test]
fn fei_nta_day1_files_load_with_28_markers() {
    for k in 1..=4 {
        let Some(b) = fei(&format!("day1/propulsion{k}.trc")) else { return };
        let t = parse(&b, "p.trc").unwrap();
        assert_eq!((t.n_markers(), t.data_rate, t.units.as_str()), (28, 150.0, "mm"), "propulsion{k}");
        assert_eq!(t.extra_names, VIRTUAL);
        assert_eq!(t.num_frames_header, Some(t.n_rows()));
        let tb = time_base(&t);
        assert_eq!((tb.rate_hz, tb.len), (150.0, t.n_rows()));
        if k == 2 {
            // Rows of 93, 96, 99 or 105 cells carry numbers for the virtual markers.
            assert!(t.n_rows_extra_values > 600, "{}", t.n_rows_extra_values);
            assert_eq!(t.max_markers_present_in_rows, 34);
            assert_eq!(t.max_fields_per_row, 105);
        } else {
            assert_eq!(t.n_rows_extra_values, 0);
        }
    }
}
