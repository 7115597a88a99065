//! Tests of the lever-force CSV reader and writer: a hand-written file with unit conversions, rate and
//! jitter, errors naming line and column, a writer round trip, separators, mutations.

use super::*;
use crate::series::Samples;

const HAND: &str = "\u{feff}# sensor: Nitta IFS-67M25T50-140-ANA\r\n\
# Serial: A-17\r\n\
# side: Right\r\n\
# frame: sensor +Z = lever x\r\n\
# event: push start 0.010\r\n\
# a plain comment\r\n\
\r\n\
time[ms];Fx[kN];Fy[kgf];Fz[N];Mx[Nmm];My[N*mm];Mz[kgf*m];lever_angle[deg];sync[V];temp[C]\r\n\
0;0,001;1;-2.5;1000;-500;0.1;90;0.0;21\r\n\
10;0.002;;2.5;2000;NaN;0.2;-45;0.2;21\r\n\
20;0.003;2;0;0;0;0;180;4.8;21\r\n\
30;0.004;2;0;0;0;0;0;5.0;21\r\n";

#[test]
fn hand_written_file_with_unit_conversions() {
    let lf = parse(HAND.as_bytes(), "h.csv").unwrap();
    assert_eq!(lf.separator, ';');
    for (a, b) in lf.time.iter().zip([0.0, 0.01, 0.02, 0.03]) {
        assert!((a - b).abs() < 1e-15, "{a} {b}");
    }
    // kN -> N, kgf -> N (9.80665), N
    assert_eq!(lf.force[0], [1.0, 9.80665, -2.5]);
    assert_eq!(lf.force[3][0], 4.0);
    assert!(lf.force[1][1].is_nan());
    // Nmm -> N·m, kgf*m -> N·m
    assert_eq!(lf.moment[0][0], 1.0);
    assert_eq!(lf.moment[1][0], 2.0);
    assert_eq!(lf.moment[0][1], -0.5);
    assert!(lf.moment[1][1].is_nan());
    assert!((lf.moment[1][2] - 0.2 * 9.80665).abs() < 1e-12);
    // deg -> rad
    assert!((lf.lever_angle[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!((lf.lever_angle[1] + std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    assert!((lf.lever_angle[2] - std::f64::consts::PI).abs() < 1e-15);
    assert_eq!(lf.decimal_commas, 1);
    assert_eq!(lf.n_missing, 2);
    assert_eq!(lf.ignored_columns, vec!["temp[C]"]);
    assert_eq!(lf.meta("serial"), Some("A-17"));
    assert_eq!(lf.meta("side"), Some("right"));
    assert_eq!(lf.events, vec![Event { name: "push start".into(), time_s: 0.01 }]);

    let r = to_recording(&lf, "h.csv");
    let s = r.stream("lever").unwrap();
    assert!((s.rate_hz - 100.0).abs() < 1e-9);
    assert_eq!(s.frame, LEVER_FRAME);
    assert_eq!(s.channel("force").unwrap().source_unit, "kN/kgf/N");
    assert_eq!(s.channel("sync").unwrap().samples, Samples::Scalar(vec![0.0, 0.2, 4.8, 5.0]));
    // threshold 2.5 V: first crossing between rows 1 and 2 -> the time of row 2 (20 ms)
    let names: Vec<(&str, f64)> = s.events.iter().map(|e| (e.name.as_str(), e.time_s)).collect();
    assert_eq!(names, vec![("push start", 0.01), ("sync", lf.time[2])]);
    assert!((lf.time[2] - 0.02).abs() < 1e-15);
    assert!(r.facts.iter().any(|(k, v)| k == "rate" && v.contains("median")));
}

#[test]
fn rate_comment_and_jitter() {
    let t = "# rate_hz: 100\ntime[s],Fx[N],Fy[N],Fz[N],Mx[Nm],My[Nm],Mz[Nm]\n0,1,2,3,4,5,6\n0.01,1,2,3,4,5,6\n0.025,1,2,3,4,5,6\n0.03,1,2,3,4,5,6\n";
    let lf = parse(t.as_bytes(), "j.csv").unwrap();
    let tm = lf.timing().unwrap();
    assert_eq!(tm.rate_hz, 100.0);
    assert!(tm.non_uniform);
    // steps 0.01, 0.015, 0.005; median 0.01; max deviation 50 %
    assert!((tm.max_step_deviation - 0.5).abs() < 1e-9);
    assert!(!lf.has_lever_angle && lf.lever_angle.iter().all(|a| a.is_nan()));
    let r = to_recording(&lf, "j.csv");
    assert!(r.facts.iter().any(|(k, v)| k == "time step jitter" && v.contains("not resampled")));
    assert_eq!(r.streams[0].rate_hz, 100.0);
}

#[test]
fn bad_input_names_line_and_column() {
    let e = parse(HAND.replace("0.003", "x3").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 11, column 2 (Fx)");
    let e = parse(HAND.replace("2;0;0;0;0;180", "2;0;0;0;zz;180").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 11, column 7 (Mz)");
    let e = parse(HAND.replace("Fy[kgf]", "Fy[lbf]").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 8, column 3");
    assert!(e.message.contains("kgf"), "{}", e.message);
    let e = parse(HAND.replace("Fz[N]", "Fz").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 8, column 4");
    let e = parse(HAND.replace(";Mz[kgf*m]", ";Mq[kgf*m]").as_bytes(), "b.csv").unwrap_err();
    assert!(e.message.contains("Mz"), "{}", e.message);
    let e = parse(HAND.replace("\r\n20;", "\r\n5;").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 11");
    let e = parse(HAND.replace("30;0.004;2;0;0;0;0;0;5.0;21", "30;0.004").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 12");
    let e = parse(HAND.replace("side: Right", "side: middle").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 3");
    let e = parse(HAND.replace("push start 0.010", "push").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 5");
    assert!(parse(b"# only: comments\n", "b.csv").is_err());
    assert!(parse(b"time[s],Fx[N],Fy[N],Fz[N],Mx[Nm],My[Nm],Mz[Nm]\n0,1,2,3,4,5,6\n", "b.csv").is_err());
    assert!(parse(b"", "b.csv").is_err());
}

#[test]
fn writer_round_trip() {
    let n = 50;
    let lf = LeverForce {
        meta: vec![("sensor".into(), "Nitta IFS-67M25T50-140-ANA".into()), ("rate_hz".into(), "100".into())],
        time: (0..n).map(|i| i as f64 / 100.0).collect(),
        force: (0..n).map(|i| [0.1 * i as f64, -1.0 / 3.0, if i == 7 { f64::NAN } else { 1e-9 * i as f64 }]).collect(),
        moment: (0..n).map(|i| [(i as f64).sin(), 2.5, -0.125 * i as f64]).collect(),
        lever_angle: (0..n).map(|i| 0.01 * i as f64 - 0.2).collect(),
        has_lever_angle: true,
        sync: Some((0..n).map(|i| if i >= 20 { 5.0 } else { 0.0 }).collect()),
        events: vec![Event { name: "start".into(), time_s: 0.05 }],
        ..Default::default()
    };
    let mut buf = Vec::new();
    write_csv(&lf, &mut buf).unwrap();
    let back = parse(&buf, "w.csv").unwrap();
    assert_eq!(back.meta, lf.meta);
    assert_eq!(back.time, lf.time);
    assert_eq!(back.moment, lf.moment);
    assert_eq!(back.lever_angle, lf.lever_angle);
    assert_eq!(back.sync, lf.sync);
    assert_eq!(back.events, lf.events);
    for (a, b) in back.force.iter().zip(&lf.force) {
        for k in 0..3 {
            assert!(a[k] == b[k] || (a[k].is_nan() && b[k].is_nan()));
        }
    }
    let r = to_recording(&back, "w.csv");
    let s = &r.streams[0];
    assert_eq!(s.rate_hz, 100.0);
    assert_eq!(s.events.iter().find(|e| e.name == "sync").unwrap().time_s, 0.2);
}

#[test]
fn tab_separator_and_trailing_field() {
    let t =
        "Time[s]\tFX[N]\tFy[N]\tFz[N]\tMx[N·m]\tMy[N·m]\tMz[N·m]\t\n0\t1,5\t0\t0\t0\t0\t0\t\n0.5\t2\t0\t0\t0\t0\t0\n";
    let lf = parse(t.as_bytes(), "t.csv").unwrap();
    assert_eq!(lf.separator, '\t');
    assert_eq!(lf.force[0][0], 1.5);
    assert_eq!(lf.timing().unwrap().rate_hz, 2.0);
}

#[test]
fn no_panic_on_mutations() {
    let b = HAND.as_bytes();
    for i in 0..b.len() {
        let _ = read(&b[..i], "p.csv");
        let mut m = b.to_vec();
        m[i] = b"#;,\n[]:\xff"[i % 8];
        let _ = read(&m, "p.csv");
    }
}
