//! The real public recordings in ../shared/data load, and `pipeline inspect` shows the
//! facts their READMEs list.

use crate::util::{pipeline, shared_dir, text};
use propel::readers::{ReadOptions, read_path};
use propel::series::Samples;

fn data(rel: &str) -> std::path::PathBuf {
    shared_dir().join("data").join(rel)
}

#[test]
fn fei_nta_trc_files_load_as_150_hz_28_markers_in_metres() {
    for f in [
        "day1/propulsion1.trc",
        "day1/propulsion2.trc",
        "day1/propulsion3.trc",
        "day1/propulsion4.trc",
        "day2/trial-02/wc2.trc",
    ] {
        let rec = read_path(&data(&format!("fei-nta-propulsion/{f}")), &ReadOptions::default()).unwrap();
        let m = rec.stream("markers").unwrap();
        assert_eq!(m.rate_hz, 150.0, "{f}");
        assert_eq!(m.channels.len(), 28, "{f}");
        assert!(m.channels.iter().all(|c| c.unit == "m" && c.source_unit == "mm"), "{f}");
    }
    let rec = read_path(&data("fei-nta-propulsion/day2/trial-02/wc2.trc"), &ReadOptions::default()).unwrap();
    let m = rec.stream("markers").unwrap();
    assert_eq!(m.len, 1389);
    // Axle marker height ~300 mm -> 0.300 m (README), Z of the right axle ~ +0.315 m.
    let Samples::Point(rw) = &m.channel("RW").unwrap().samples else { panic!() };
    let ys: Vec<f64> = rw.iter().filter(|p| p[1].is_finite()).map(|p| p[1]).collect();
    let y = ys[ys.len() / 2];
    assert!((y - 0.300).abs() < 0.02, "RW y = {y}");
    // Right axle at +Z (subject's right), left at -Z, 629 mm apart (median, README).
    let Samples::Point(lw) = &m.channel("LW").unwrap().samples else { panic!() };
    let mut d: Vec<f64> = rw
        .iter()
        .zip(lw)
        .filter(|(a, b)| a[2].is_finite() && b[2].is_finite())
        .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
        .collect();
    d.sort_by(f64::total_cmp);
    assert!((d[d.len() / 2] - 0.629).abs() < 0.005, "RW-LW {}", d[d.len() / 2]);
    assert!(
        rw.iter().zip(lw).filter(|(a, b)| a[2].is_finite() && b[2].is_finite()).all(|(a, b)| a[2] > 0.2 && b[2] < -0.2)
    );
    // All 28 markers present on frames 436..=1029 (README), a stretch of 594 frames.
    let all_present = (0..m.len).filter(|&i| m.channels.iter().all(|c| c.samples.present(i))).count();
    assert_eq!(all_present, 594);

    let s = text(&pipeline(&shared_dir(), &["inspect", "data/fei-nta-propulsion/day2/trial-02/wc2.trc"]));
    for needle in ["TRC", "150", "28", "V_mid_elbow_r", "mm", "m <- mm"] {
        assert!(s.contains(needle), "inspect lacks {needle:?}:\n{s}");
    }
}

#[test]
fn smartwheel_files_load_at_240_hz() {
    for (f, rows) in [
        ("kineticstoolkit/timeseries_example.csv", 15741usize),
        ("fei-nta-propulsion/day2/trial-02/SW1-02.csv", 0),
        ("fei-nta-propulsion/day2/trial-02/SW2-02.csv", 0),
    ] {
        let rec = read_path(&data(f), &ReadOptions::default()).unwrap();
        let k = rec.stream("kinetics").unwrap();
        assert_eq!(k.rate_hz, 240.0, "{f}");
        if rows > 0 {
            assert_eq!(k.len, rows);
            assert!((k.duration_s() - 65.6).abs() < 0.05, "{}", k.duration_s());
        }
        assert!(k.channel("force").is_some() && k.channel("moment").is_some(), "{f}");
    }
    // kineticstoolkit: during pushes Fy < 0 and Mz > 0 (README); check over the first
    // hand-marked push (8.56 .. 9.93 s).
    let rec = read_path(&data("kineticstoolkit/timeseries_example.csv"), &ReadOptions::default()).unwrap();
    let k = rec.stream("kinetics").unwrap();
    let (Samples::Point(m), Samples::Point(f)) =
        (&k.channel("moment").unwrap().samples, &k.channel("force").unwrap().samples)
    else {
        panic!()
    };
    let (a, b) = ((8.56 * 240.0) as usize, (9.93 * 240.0) as usize);
    let mz = m[a..b].iter().map(|v| v[2]).sum::<f64>() / (b - a) as f64;
    let fy = f[a..b].iter().map(|v| v[1]).sum::<f64>() / (b - a) as f64;
    assert!(mz > 2.0 && fy < -5.0, "mean Mz {mz}, mean Fy {fy}");
    let s = text(&pipeline(&shared_dir(), &["inspect", "data/fei-nta-propulsion/day2/trial-02/SW2-02.csv"]));
    assert!(s.contains("SmartWheel") && s.contains("240"), "{s}");
}

#[test]
fn kineticstoolkit_racing_c3d_loads() {
    let rec = read_path(&data("kineticstoolkit/kinematics_racing_full.c3d"), &ReadOptions::default()).unwrap();
    let m = rec.stream("markers").unwrap();
    assert_eq!(m.channels.len(), 46);
    assert_eq!(m.len, 700);
    assert!((m.rate_hz - 69.9926).abs() < 1e-3, "{}", m.rate_hz);
    // Units already m: AcromionR-LateralEpicondyleR median ~0.253 m (README).
    let (Samples::Point(a), Samples::Point(e)) =
        (&m.channel("AcromionR").unwrap().samples, &m.channel("LateralEpicondyleR").unwrap().samples)
    else {
        panic!()
    };
    let mut d: Vec<f64> = a
        .iter()
        .zip(e)
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
        .filter(|x| x.is_finite())
        .collect();
    d.sort_by(f64::total_cmp);
    assert!((d[d.len() / 2] - 0.253).abs() < 0.005, "{}", d[d.len() / 2]);
    let s = text(&pipeline(&shared_dir(), &["inspect", "data/kineticstoolkit/kinematics_racing_full.c3d"]));
    assert!(s.contains("C3D") && s.contains("69.99") && s.contains("Probe1"), "{s}");
}
