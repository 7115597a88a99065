//! The preprocess stage against independent facts of the generated sample: the lever
//! angle recorded by the force sensor, once synchronised, must agree with the angle
//! seen by the lever marker; short gaps are filled and long ones left; chunked
//! processing of a long trial equals whole-trial processing.

use crate::util::{pipeline, sample_project};
use propel::parquet_io::read_timeseries;
use propel::series::Samples;

fn angle_rms_deg(dir: &std::path::Path) -> f64 {
    let ts = read_timeseries(&dir.join("derived/S01/preprocess/propulsion.parquet")).unwrap();
    let Samples::Point(lever) = &ts.channel("RLEVER").unwrap().samples else { panic!() };
    let Samples::Scalar(angle) = &ts.channel("lever_angle").unwrap().samples else { panic!() };
    // The lever marker sits on the lever, 0.05 m below the handle; the pivot is the
    // axle at (0, 0.30) m in the sample: angle from vertical, positive forward.
    let mut se = 0.0;
    let mut n = 0;
    for (p, a) in lever.iter().zip(angle) {
        if p[0].is_finite() && a.is_finite() {
            let from_marker = p[0].atan2(p[1] - 0.30);
            se += (from_marker - a).powi(2);
            n += 1;
        }
    }
    assert!(n > 300, "{n} samples compared");
    (se / n as f64).sqrt().to_degrees()
}

#[test]
fn synchronised_lever_angle_matches_the_lever_marker() {
    let dir = sample_project("pre-sync");
    let o = pipeline(&dir, &["run", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let synced = angle_rms_deg(&dir);
    assert!(synced < 0.5, "RMS difference {synced}° between sensor and marker lever angle");

    // Without the sync event the 0.25 s clock offset shows as a large disagreement.
    let cfg = std::fs::read_to_string(dir.join("pipeline.toml")).unwrap();
    std::fs::write(dir.join("pipeline.toml"), cfg.replace("sync_event = \"sync\"", "sync_offset_s = 0.0")).unwrap();
    let o = pipeline(&dir, &["run", "--quiet"]);
    assert!(o.status.success());
    let unsynced = angle_rms_deg(&dir);
    assert!(unsynced > 5.0 * synced && unsynced > 3.0, "unsynced {unsynced}° vs synced {synced}°");

    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("derived/S01/preprocess/propulsion.report.json")).unwrap())
            .unwrap();
    assert_eq!(report["sync_offset_s"], 0.0);
}

#[test]
fn short_gaps_are_filled_and_long_gaps_left() {
    let dir = sample_project("pre-gaps");
    assert!(pipeline(&dir, &["run", "--quiet"]).status.success());
    let raw = read_timeseries(&dir.join("derived/S01/ingest/propulsion.markers.parquet")).unwrap();
    let out = read_timeseries(&dir.join("derived/S01/preprocess/propulsion.parquet")).unwrap();
    assert_eq!(out.rate_hz, raw.rate_hz);
    assert_eq!(out.len, raw.len);
    let max_gap = (0.1 * raw.rate_hz).round() as usize;
    let (mut short, mut long) = (0, 0);
    for ch in &raw.channels {
        let o = out.channel(&ch.name).unwrap();
        for (start, len) in ch.gaps() {
            let interior = start > 0 && start + len < raw.len;
            let filled = (start..start + len).all(|i| o.samples.present(i));
            if interior && len <= max_gap {
                assert!(filled, "{} gap at {start} ({len} samples) not filled", ch.name);
                short += 1;
            } else {
                assert!((start..start + len).all(|i| !o.samples.present(i)), "{} long gap at {start} filled", ch.name);
                long += 1;
            }
        }
    }
    assert!(short > 5 && long > 5, "sample has {short} short and {long} long gaps");
}

#[test]
fn chunked_processing_equals_whole_trial_processing() {
    let dir = sample_project("pre-chunk");
    assert!(pipeline(&dir, &["run", "--quiet", "--stage", "ingest"]).status.success());
    let cfg = propel::config::Config::load(&dir.join("pipeline.toml")).unwrap();
    let trial = cfg.subjects[0].trials.iter().find(|t| t.name == "propulsion").unwrap();
    let m = dir.join("derived/S01/ingest/propulsion.markers.parquet");
    let f = dir.join("derived/S01/ingest/propulsion.forces.parquet");
    let whole = dir.join("whole.parquet");
    let chunked = dir.join("chunked.parquet");
    use propel::stages::preprocess::preprocess_trial_chunked;
    preprocess_trial_chunked(Some(&m), Some(&f), trial, &cfg.preprocess, &Default::default(), &whole, 1000.0, 5.0)
        .unwrap();
    // 0.5 s chunks with a 1.5 s margin on a 4 s trial: the sources are read in
    // slices, and chunk boundaries fall inside finite runs and near gaps.
    preprocess_trial_chunked(Some(&m), Some(&f), trial, &cfg.preprocess, &Default::default(), &chunked, 0.5, 1.5)
        .unwrap();
    let a = read_timeseries(&whole).unwrap();
    let b = read_timeseries(&chunked).unwrap();
    assert_eq!(a.len, b.len);
    let mut worst: f64 = 0.0;
    for (ca, cb) in a.channels.iter().zip(&b.channels) {
        let (va, vb): (Vec<f64>, Vec<f64>) = match (&ca.samples, &cb.samples) {
            (Samples::Point(x), Samples::Point(y)) => {
                (x.iter().flatten().copied().collect(), y.iter().flatten().copied().collect())
            }
            (Samples::Scalar(x), Samples::Scalar(y)) => (x.clone(), y.clone()),
            _ => panic!("channel types differ"),
        };
        for (x, y) in va.iter().zip(&vb) {
            assert_eq!(x.is_nan(), y.is_nan(), "{}: NaN pattern differs", ca.name);
            if x.is_finite() {
                worst = worst.max((x - y).abs() / (1.0 + x.abs()));
            }
        }
    }
    assert!(worst < 1e-9, "chunked vs whole: worst relative difference {worst}");
}

#[test]
fn residual_analysis_option_picks_cutoffs_in_range() {
    let dir = sample_project("pre-residual");
    let cfg = std::fs::read_to_string(dir.join("pipeline.toml")).unwrap();
    std::fs::write(dir.join("pipeline.toml"), cfg.replace("cutoff_method = \"fixed\"", "cutoff_method = \"residual\""))
        .unwrap();
    let o = pipeline(&dir, &["run", "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("derived/S01/preprocess/propulsion.report.json")).unwrap())
            .unwrap();
    let chans = report["channels"].as_object().unwrap();
    // Channels without a filter (the sync trigger, cutoff 0) are not part of the check.
    let cutoffs: Vec<f64> = chans.values().map(|c| c["cutoff_hz"].as_f64().unwrap()).filter(|&f| f > 0.0).collect();
    assert!(cutoffs.len() >= 30, "{cutoffs:?}");
    // Markers carry a ~1.1 Hz movement plus 0.5 mm noise: Winter's method lands well
    // above the movement frequency and below the 20 Hz scan limit, and not on the
    // fixed 6 Hz default for every channel.
    assert!(cutoffs.iter().all(|&f| (1.0..=20.0).contains(&f)), "{cutoffs:?}");
    assert!(cutoffs.iter().any(|&f| (f - 6.0).abs() > 0.25), "{cutoffs:?}");
    let ts = read_timeseries(&dir.join("derived/S01/preprocess/propulsion.parquet")).unwrap();
    assert!(ts.provenance.iter().any(|p| p.contains("residual analysis")), "{:?}", ts.provenance);
}
