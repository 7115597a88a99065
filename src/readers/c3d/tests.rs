//! Tests of the C3D reader as a whole (all three processor formats, labels and
//! events across groups, mutated inputs, a real file), and the hand-written C3D
//! builder the per-file tests share.

use super::*;

fn e16(p: Processor, v: i16) -> [u8; 2] {
    match p {
        Processor::Mips => v.to_be_bytes(),
        _ => v.to_le_bytes(),
    }
}

/// IEEE -> VAX F bytes: VAX value = IEEE bit pattern / 4 (checked independently in
/// `dec_floats_decode_from_their_bit_layout`), words swapped.
fn e32(p: Processor, v: f32) -> [u8; 4] {
    match p {
        Processor::Intel => v.to_le_bytes(),
        Processor::Mips => v.to_be_bytes(),
        Processor::Dec => {
            if v == 0.0 {
                return [0; 4];
            }
            let bits = (v * 4.0).to_bits();
            let hi = ((bits >> 16) as u16).to_le_bytes();
            let lo = (bits as u16).to_le_bytes();
            [hi[0], hi[1], lo[0], lo[1]]
        }
    }
}

pub(super) struct Builder {
    p: Processor,
    pub(super) recs: Vec<u8>,
}

impl Builder {
    pub(super) fn new(p: Processor) -> Self {
        Builder { p, recs: Vec::new() }
    }
    pub(super) fn group(&mut self, id: u8, name: &str) {
        self.recs.push(name.len() as u8);
        self.recs.push((-(id as i8)) as u8);
        self.recs.extend(name.as_bytes());
        self.recs.extend(e16(self.p, 3));
        self.recs.push(0);
    }
    pub(super) fn raw(&mut self, gid: u8, name: &str, ty: i8, dims: &[u8], data: &[u8]) {
        self.recs.push(name.len() as u8);
        self.recs.push(gid);
        self.recs.extend(name.as_bytes());
        let off = 2 + 1 + 1 + dims.len() + data.len() + 1;
        self.recs.extend(e16(self.p, off as i16));
        self.recs.push(ty as u8);
        self.recs.push(dims.len() as u8);
        self.recs.extend(dims);
        self.recs.extend(data);
        self.recs.push(0);
    }
    pub(super) fn int(&mut self, gid: u8, name: &str, v: &[i16], dims: &[u8]) {
        let d: Vec<u8> = v.iter().flat_map(|&x| e16(self.p, x)).collect();
        self.raw(gid, name, 2, dims, &d);
    }
    pub(super) fn float(&mut self, gid: u8, name: &str, v: &[f32], dims: &[u8]) {
        let d: Vec<u8> = v.iter().flat_map(|&x| e32(self.p, x)).collect();
        self.raw(gid, name, 4, dims, &d);
    }
    pub(super) fn chars(&mut self, gid: u8, name: &str, v: &[&str], width: u8) {
        let mut d = Vec::new();
        for s in v {
            let mut b = s.as_bytes().to_vec();
            b.resize(usize::from(width), b' ');
            d.extend(b);
        }
        self.raw(gid, name, -1, &[width, v.len() as u8], &d);
    }
    pub(super) fn text(&mut self, gid: u8, name: &str, s: &str) {
        self.raw(gid, name, -1, &[s.len() as u8], s.as_bytes());
    }
    /// Header (parameter block 2) + parameter section + data.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn file(
        self,
        points: u16,
        aw: u16,
        first: u16,
        last: u16,
        scale: f32,
        spf: u16,
        rate: f32,
        data: &[u8],
    ) -> Vec<u8> {
        let p = self.p;
        let mut sec = vec![1u8, 0x50, 0, p.byte()];
        sec.extend(&self.recs);
        sec.extend([0, 0]);
        let nblocks = sec.len().div_ceil(512);
        sec[2] = nblocks as u8;
        sec.resize(nblocks * 512, 0);
        let ds = 2 + nblocks as u16;
        let mut h = vec![0u8; 512];
        h[0] = 2;
        h[1] = 0x50;
        let mut w = |word: usize, b: &[u8]| h[(word - 1) * 2..(word - 1) * 2 + b.len()].copy_from_slice(b);
        w(2, &e16(p, points as i16));
        w(3, &e16(p, aw as i16));
        w(4, &e16(p, first as i16));
        w(5, &e16(p, last as i16));
        w(7, &e32(p, scale));
        w(9, &e16(p, ds as i16));
        w(10, &e16(p, spf as i16));
        w(11, &e32(p, rate));
        let mut out = h;
        out.extend(sec);
        out.extend(data);
        out
    }
}

/// 2 points x 3 frames, int storage (scale 0.5), 1 analog channel at 2 samples
/// per frame (offset 2048, scale 0.01, gen scale 2), in processor format `p`.
pub(super) fn int_file(p: Processor) -> Vec<u8> {
    let mut b = Builder::new(p);
    b.group(1, "POINT");
    b.group(2, "ANALOG");
    b.int(1, "USED", &[2], &[]);
    b.float(1, "SCALE", &[0.5], &[]);
    b.float(1, "RATE", &[50.0], &[]);
    b.int(1, "DATA_START", &[3], &[]);
    b.int(1, "FRAMES", &[3], &[]);
    b.chars(1, "LABELS", &[" L1", "R 2"], 4);
    b.text(1, "UNITS", "mm");
    b.text(1, "X_SCREEN", "+X");
    b.text(1, "Y_SCREEN", "+Z");
    b.int(2, "USED", &[1], &[]);
    b.float(2, "RATE", &[100.0], &[]);
    b.float(2, "GEN_SCALE", &[2.0], &[]);
    b.float(2, "SCALE", &[0.01], &[1]);
    b.int(2, "OFFSET", &[2048], &[1]);
    b.chars(2, "LABELS", &["EMG"], 4);
    b.chars(2, "UNITS", &["V"], 2);
    let mut data = Vec::new();
    for f in 0..3i16 {
        // point 1: (10f, 20, -30) raw, 4th word 0x0305 (cameras 3, residual 5)
        for v in [10 * f, 20, -30, 0x0305] {
            data.extend(e16(p, v));
        }
        // point 2: invalid in frame 1 (4th word -1)
        let w4 = if f == 1 { -1 } else { 2 };
        for v in [100, 200, 300, w4] {
            data.extend(e16(p, v));
        }
        for s in 0..2i16 {
            data.extend(e16(p, 2048 + 100 * f + s));
        }
    }
    data.resize(512, 0);
    b.file(2, 2, 1, 3, 0.5, 2, 50.0, &data)
}

#[test]
fn int_file_values_in_all_three_processor_formats() {
    for p in [Processor::Intel, Processor::Dec, Processor::Mips] {
        let c = parse(&int_file(p), "t.c3d").unwrap();
        assert_eq!(c.processor, p);
        assert_eq!(c.storage, Storage::Int);
        assert_eq!(c.point_labels, vec![" L1".to_string(), "R 2".to_string()]);
        assert_eq!(c.frames_stored, 3);
        assert_eq!(c.point_rate, 50.0);
        let t = &c.points[0];
        assert_eq!(t.xyz[2], [10.0, 10.0, -15.0]); // (20, 20, -30) x 0.5
        assert_eq!(t.residual[2], 2.5); // low byte 5 x 0.5
        assert_eq!(t.cameras[2], 3);
        assert!(t.valid(2));
        let t2 = &c.points[1];
        assert!(!t2.valid(1) && t2.xyz[1][0].is_nan() && t2.residual[1] == -1.0);
        assert_eq!(t2.residual[0], 1.0);
        // analog: (2048 + 100 f + s - 2048) x 0.01 x 2
        assert_eq!(c.analog_samples_per_frame, 2);
        assert_eq!(c.analog_rate, 100.0);
        let a = &c.analog[0];
        assert_eq!(a.len(), 6);
        for (i, v) in a.iter().enumerate() {
            let (f, s) = (i / 2, i % 2);
            let want = (100 * f + s) as f64 * 0.01f32 as f64 * 2.0;
            assert!((v - want).abs() < 1e-9, "{p:?} sample {i}: {v} vs {want}");
        }
        assert_eq!(c.analog_units, vec!["V".to_string()]);
        assert!(c.warnings.is_empty(), "{:?}", c.warnings);
    }
}

#[test]
fn labels2_and_events_are_read() {
    let mut b = Builder::new(Processor::Intel);
    b.group(1, "POINT");
    b.group(3, "EVENT");
    b.int(1, "USED", &[257], &[]);
    let names: Vec<String> = (0..257).map(|i| format!("P{i}")).collect();
    let first: Vec<&str> = names[..255].iter().map(String::as_str).collect();
    let rest: Vec<&str> = names[255..].iter().map(String::as_str).collect();
    b.chars(1, "LABELS", &first, 4);
    b.chars(1, "LABELS2", &rest, 4);
    b.int(3, "USED", &[2], &[]);
    b.chars(3, "LABELS", &["Foot Strike", "Foot Off"], 12);
    b.chars(3, "CONTEXTS", &["Left", "Right"], 6);
    b.float(3, "TIMES", &[0.0, 1.5, 1.0, 2.25], &[2, 2]);
    let c = parse(&b.file(257, 0, 1, 0, -1.0, 0, 100.0, &[]), "e.c3d").unwrap();
    assert_eq!(c.point_labels.len(), 257);
    assert_eq!(c.point_labels[256], "P256");
    assert_eq!(c.events.len(), 2);
    assert_eq!(c.events[1].time_s, 62.25);
    assert_eq!(c.events[0].context.as_deref(), Some("Left"));
    let r = to_recording(&c, "e.c3d", None);
    let ev = &r.stream("markers").unwrap().events;
    assert_eq!(ev[0].name, "Left Foot Strike");
    assert_eq!(ev[1].name, "Right Foot Off");
}

/// Deterministic xorshift for the mutation test.
pub(super) fn next(s: &mut u64) -> u64 {
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    *s
}

#[test]
fn truncated_and_mutated_inputs_never_panic() {
    let base = int_file(Processor::Dec);
    for n in 0..base.len() {
        let _ = parse(&base[..n], "t.c3d");
    }
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    for _ in 0..3000 {
        let mut f = base.clone();
        for _ in 0..1 + next(&mut s) % 4 {
            let i = (next(&mut s) % f.len() as u64) as usize;
            f[i] = next(&mut s) as u8;
        }
        if let Ok(c) = parse(&f, "m.c3d") {
            let _ = to_recording(&c, "m.c3d", None);
        }
    }
}

#[test]
fn kineticstoolkit_racing_file() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/kineticstoolkit/kinematics_racing_full.c3d");
    let Ok(bytes) = std::fs::read(path) else {
        eprintln!("skipped: {path} not present");
        return;
    };
    let c = parse(&bytes, path).unwrap();
    // Facts from the data set's README.
    assert_eq!((c.processor, c.storage), (Processor::Intel, Storage::Float));
    assert_eq!(c.header.parameter_block, 2);
    assert_eq!(c.point_count(), 46);
    assert!((c.point_rate - 69.9926).abs() < 1e-3);
    assert_eq!((c.frames_stored, c.header.first_frame, c.header.last_frame), (700, 1, 700));
    assert_eq!(c.point_units.as_deref(), Some("m"));
    assert_eq!(c.analog_count(), 0);
    assert!(c.group("EZC3D").is_some());
    let idx = |n: &str| c.point_labels.iter().position(|l| l == n).unwrap();
    assert_eq!(c.point_labels[0], "Probe1");
    assert!((0..700).all(|i| !c.points[idx("Probe1")].valid(i)));
    assert!((0..700).all(|i| c.points[idx("AcromionR")].valid(i)));
    let front = c.points[idx("WheelchairFront")].xyz[0][0];
    let rear = c.points[idx("WheelchairRearR")].xyz[0][0];
    assert!((front - 0.26).abs() < 0.05 && (rear + 0.93).abs() < 0.05, "{front} {rear}");
    let (a, e) = (&c.points[idx("AcromionR")], &c.points[idx("LateralEpicondyleR")]);
    let mut d: Vec<f64> = (0..700)
        .filter(|&i| a.valid(i) && e.valid(i))
        .map(|i| (0..3).map(|k| (a.xyz[i][k] - e.xyz[i][k]).powi(2)).sum::<f64>().sqrt())
        .collect();
    d.sort_by(f64::total_cmp);
    assert!((d[d.len() / 2] - 0.253).abs() < 0.003, "median {}", d[d.len() / 2]);
    let r = to_recording(&c, path, None);
    let m = r.stream("markers").unwrap();
    assert!(m.provenance.iter().any(|l| l.contains("x 1")));
    assert!((m.duration_s() - 699.0 / c.point_rate).abs() < 1e-9);
}

/// A processor byte of 0 or another unknown value is read as Intel (ezc3d / BTK
/// default) with a warning that names the byte, instead of refusing the file.
#[test]
fn unknown_processor_byte_is_read_as_intel_with_a_warning() {
    let mut spec = C3dWriteSpec::new(vec!["A".into(), "B".into()], 100.0, 3);
    spec.point_units = "m".into();
    let pts: Vec<Vec<[f64; 3]>> =
        vec![(0..3).map(|i| [i as f64, 0.5, -0.25]).collect(), (0..3).map(|i| [0.0, 1.0, i as f64 * 0.125]).collect()];
    let intel = write_c3d(&spec, &pts, &[]).unwrap();
    assert_eq!(intel[512 + 3], 84);
    let want = parse(&intel, "w.c3d").unwrap();
    assert!(want.warnings.is_empty(), "{:?}", want.warnings);
    for byte in [0u8, 1, 83, 87, 255] {
        let mut f = intel.clone();
        f[512 + 3] = byte;
        let (h, p) = parse_header(&f, "p.c3d").unwrap();
        assert_eq!((h.processor_byte, p), (byte, Processor::Intel));
        let c = parse(&f, "p.c3d").unwrap_or_else(|e| panic!("processor byte {byte}: {e}"));
        assert_eq!(c.processor, Processor::Intel);
        assert_eq!(c.points, want.points, "processor byte {byte}");
        assert_eq!(c.point_labels, want.point_labels);
        let w = format!("unknown processor type {byte} ");
        assert!(c.warnings.iter().any(|x| x.starts_with(&w) && x.ends_with("read as Intel")), "{:?}", c.warnings);
        let r = to_recording(&c, "p.c3d", None);
        assert!(r.facts.iter().any(|(k, v)| k == "warnings" && v.contains(&w)), "{:?}", r.facts);
    }
}

/// FORCE_PLATFORM:CAL_MATRIX (6 x 6 per type-4 plate) is kept with its dimensions
/// as the "force platform CAL_MATRIX" fact (which `pipeline inspect` prints with the others), row by row.
#[test]
fn force_platform_cal_matrix_is_reported() {
    let fp_file = |cal: Option<&[f32]>| {
        let mut b = Builder::new(Processor::Intel);
        b.group(1, "POINT");
        b.group(5, "FORCE_PLATFORM");
        b.int(1, "USED", &[0], &[]);
        b.float(1, "RATE", &[100.0], &[]);
        b.int(5, "USED", &[2], &[]);
        b.int(5, "TYPE", &[4, 4], &[2]);
        if let Some(v) = cal {
            b.float(5, "CAL_MATRIX", v, &[6, 6, 2]);
        }
        b.file(0, 0, 1, 0, -1.0, 0, 100.0, &[])
    };
    let values: Vec<f32> = (1..=72).map(|v| v as f32).collect();
    let c = parse(&fp_file(Some(&values)), "fp.c3d").unwrap();
    let fp = c.force_platforms.as_ref().unwrap();
    assert!(fp.has_cal_matrix);
    assert_eq!(fp.cal_matrix_dims, vec![6, 6, 2]);
    assert_eq!(fp.cal_matrix.len(), 72);
    assert_eq!(fp.cal_matrix_of(0).unwrap(), &values[..36].iter().map(|&v| f64::from(v)).collect::<Vec<_>>()[..]);
    assert_eq!(fp.cal_matrix_of(1).unwrap()[0], 37.0);
    assert!(fp.cal_matrix_of(2).is_none());
    let r = to_recording(&c, "fp.c3d", None);
    let fact = r.facts.iter().find(|(k, _)| k == "force platform CAL_MATRIX").map(|(_, v)| v.as_str());
    let fact = fact.unwrap_or_else(|| panic!("no CAL_MATRIX fact in {:?}", r.facts));
    assert!(fact.starts_with("dims [6, 6, 2], 72 values"), "{fact}");
    // Stored column-major: row 1 of plate 1 is elements 0, 6, 12, ... .
    assert!(fact.contains("plate 1: [1 7 13 19 25 31; 2 8 14"), "{fact}");
    assert!(fact.contains("plate 2: [37 43 49"), "{fact}");

    let c = parse(&fp_file(None), "fp.c3d").unwrap();
    let fp = c.force_platforms.as_ref().unwrap();
    assert!(!fp.has_cal_matrix && fp.cal_matrix.is_empty() && fp.cal_matrix_dims.is_empty());
    let r = to_recording(&c, "fp.c3d", None);
    assert!(!r.facts.iter().any(|(k, _)| k == "force platform CAL_MATRIX"));
}
