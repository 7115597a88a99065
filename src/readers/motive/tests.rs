//! Tests of the Motive CSV reader: marker and rigid-body files, rotations, axis
//! maps, errors naming the place, rate fallbacks, mutations and the conformance file.

use super::*;

const MARKERS: &str = "Format Version,1.23,Take Name,t1,Take Notes,,Capture Frame Rate,120.000000,\
Export Frame Rate,100.000000,Rotation Type,XYZ,Length Units,Millimeters,Coordinate Space,Global\r\n\
\r\n\
,Type,Marker,Marker,Marker\r\n\
,Name,S:a,S:a,S:a\r\n\
,ID,\"1:1\",\"1:1\",\"1:1\"\r\n\
,,Position,Position,Position\r\n\
Frame,Time (Seconds),X,Y,Z\r\n\
0,0.000000,1000.0,2000.0,-500.0\r\n\
1,0.010000,,,\r\n\
2,0.020000,10,20,30\r\n";

#[test]
fn marker_file_is_read_and_converted() {
    let m = parse(MARKERS.as_bytes(), "m.csv").unwrap();
    assert_eq!(m.meta("Take Name"), Some("t1"));
    assert_eq!(m.meta("Take Notes"), Some(""));
    assert_eq!(m.metadata.len(), 8);
    assert_eq!(m.n_columns, 5);
    assert_eq!(m.n_header_lines, 7);
    assert_eq!(m.header_rows, vec!["Type", "Name", "ID"]);
    assert_eq!(m.assets.len(), 1);
    let a = &m.assets[0];
    assert_eq!((a.kind.clone(), a.id.as_str(), a.first_column), (AssetKind::Marker, "1:1", 2));
    assert_eq!(a.n_present_rows(), 2);
    assert_eq!(m.n_blank_cells, 3);
    assert_eq!(m.frames, vec![0, 1, 2]);
    assert_eq!(m.line_endings, "CRLF");
    assert_eq!(m.rate_hz, 100.0);
    let r = to_recording(&m, "m.csv", None);
    let s = r.stream("markers").unwrap();
    assert_eq!(s.rate_hz, 100.0);
    assert_eq!(s.len, 3);
    let c = s.channel("S:a").unwrap();
    assert_eq!(c.kind, ChannelKind::Marker);
    let crate::series::Samples::Point(p) = &c.samples else { panic!() };
    assert_eq!(p[0], [1.0, 2.0, -0.5]);
    assert!(p[1][0].is_nan());
    assert!((p[2][2] - 0.03).abs() < 1e-15);
    assert!(s.provenance.iter().any(|p| p.contains("assumed")));
}

#[test]
fn axis_map_is_applied_to_positions() {
    let z_up = AxisMap::from_forward_up((0, 1.0), (2, 1.0)).unwrap();
    let r = read(MARKERS.as_bytes(), "m.csv", Some(z_up)).unwrap();
    let s = r.stream("markers").unwrap();
    let crate::series::Samples::Point(p) = &s.channel("S:a").unwrap().samples else { panic!() };
    // (x, y, z) = (1, 2, -0.5) in a Z-up lab -> ISB (x, z, -y)
    assert_eq!(p[0], [1.0, -0.5, -2.0]);
    assert!(!s.provenance.iter().any(|p| p.contains("assumed")));
}

#[test]
fn rigid_body_with_quaternion_and_ragged_axis_row() {
    // Layout as Motive 1.23 writes rigid bodies (LF, padded line 1, line of commas).
    let t = "Format Version,1.23,Take Name,x,Export Frame Rate,100,Rotation Type,Quaternion,Length Units,Meters,,,\n\
,,,,,,,,,,,\n\
,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Marker,Marker,Marker\n\
,Name,rb,rb,rb,rb,rb,rb,rb,rb,m1,m1,m1\n\
,ID,A1,A1,A1,A1,A1,A1,A1,A1,B2,B2,B2\n\
,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,Position,Position,Position\n\
Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z\n\
0,0,0.1,0.2,0.3,0.9,1,2,3,0.0001,4,5,6\n\
1,0.01,0.1,0.2,0.3,0.9,1,2,3,,4,5\n";
    let m = parse(t.as_bytes(), "rb.csv").unwrap();
    assert_eq!(m.assets.len(), 2);
    assert_eq!(m.assets[0].kind, AssetKind::RigidBody);
    assert_eq!(m.assets[0].columns.len(), 8);
    assert_eq!(m.assets[0].columns[7].group, "Mean Marker Error");
    assert_eq!(m.assets[0].columns[7].axis, "");
    assert_eq!(m.n_blank_cells, 1);
    assert_eq!(m.n_absent_cells, 1);
    assert_eq!(m.row_field_counts, vec![12, 13]);
    let r = to_recording(&m, "rb.csv", None);
    let s = &r.streams[0];
    let names: Vec<&str> = s.channels.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, vec!["rb.qx", "rb.qy", "rb.qz", "rb.qw", "rb", "rb.mean_marker_error", "m1"]);
    assert_eq!(s.channel("rb.qw").unwrap().samples, crate::series::Samples::Scalar(vec![0.9, 0.9]));
    assert_eq!(s.channel("m1").unwrap().n_missing(), 1);
}

#[test]
fn euler_rotations_become_radians() {
    let t = "Format Version,1.23,Export Frame Rate,50,Rotation Type,XYZ,Length Units,Centimeters\n\n\
,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body\n\
,Name,b,b,b,b,b,b\n\
,,Rotation,Rotation,Rotation,Position,Position,Position\n\
Frame,Time (Seconds),X,Y,Z,X,Y,Z\n\
5,0.1,90,-180,0,100,0,0\n";
    let r = read(t.as_bytes(), "e.csv", None).unwrap();
    let s = &r.streams[0];
    assert_eq!(s.start_s, 0.1);
    assert_eq!(s.channel("b.rx").unwrap().samples, crate::series::Samples::Scalar(vec![std::f64::consts::FRAC_PI_2]));
    assert_eq!(s.channel("b.ry").unwrap().samples, crate::series::Samples::Scalar(vec![-std::f64::consts::PI]));
    assert_eq!(s.channel("b").unwrap().samples, crate::series::Samples::Point(vec![[1.0, 0.0, 0.0]]));
}

#[test]
fn errors_name_the_place() {
    let bad = MARKERS.replace("10,20,30", "10,x,30");
    let e = parse(bad.as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 10, column 4");
    assert!(e.message.contains("S:a"), "{}", e.message);
    let e = parse(MARKERS.replace("2,0.020000", "2,abc").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 10, column 2");
    let e = parse(MARKERS.replace("Millimeters", "Furlongs").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 1");
    let trunc: String = MARKERS.lines().take(5).collect::<Vec<_>>().join("\n");
    let e = parse(trunc.as_bytes(), "t.csv").unwrap_err();
    assert!(e.message.contains("truncated"), "{}", e.message);
    assert!(parse(b"", "e.csv").is_err());
    assert!(parse(b"hello,world\n", "e.csv").is_err());
    let e = parse(MARKERS.replace("10,20,30", "10,20,30,7").as_bytes(), "b.csv").unwrap_err();
    assert_eq!(e.at, "line 10, column 6");
}

#[test]
fn rate_falls_back_to_time_steps() {
    let t = MARKERS.replace("Export Frame Rate,100.000000,", "").replace("Capture Frame Rate,120.000000,", "");
    let m = parse(t.as_bytes(), "r.csv").unwrap();
    assert!((m.rate_hz - 100.0).abs() < 1e-9);
    assert!(m.rate_source.contains("median"));
    let t = MARKERS.replace("Export Frame Rate,100.000000,", "");
    assert_eq!(parse(t.as_bytes(), "r.csv").unwrap().rate_hz, 120.0);
}

#[test]
fn no_panic_on_prefixes_and_mutations() {
    let b = MARKERS.as_bytes();
    for i in 0..b.len() {
        let _ = parse(&b[..i], "p.csv");
        let mut m = b.to_vec();
        m[i] = b"\",\n\r0x\xff"[i % 7];
        let _ = read(&m, "p.csv", None);
    }
}

#[test]
fn conformance_file_when_present() {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/conformance/files/motive_csv/pathviewr/projectile_vel_test.csv"
    );
    let Ok(b) = std::fs::read(p) else { return };
    let m = parse(&b, p).unwrap();
    // Values from the corpus README/expected.json (generated with Python csv + pandas).
    assert_eq!((m.n_rows(), m.n_columns, m.n_blank_cells), (826, 17, 11529));
    assert_eq!(m.assets.len(), 5);
    assert_eq!(m.assets[0].first_present(), Some(94));
    assert_eq!(m.assets[0].columns[0].values[94], -0.053677);
}
