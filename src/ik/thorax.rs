//! Markers re-expressed in the subject's thorax frame, built per frame from four trunk
//! landmarks, so that a model whose thorax is fixed to the world (propel's arm model,
//! [`crate::anthro::arm_urdf`]) can be fitted to a subject who moves through the lab (a
//! wheelchair user propelling over ground: the whole body travels metres per trial).
//!
//! # The thorax frame (ISB recommendation, Wu et al. 2005, J Biomech 38:981-992)
//!
//! From IJ (incisura jugularis), PX (xiphoid process), C7 and T8 (spinous processes):
//!
//! * origin at IJ;
//! * Y from the midpoint of PX and T8 to the midpoint of IJ and C7 (up);
//! * Z perpendicular to the plane of IJ, C7 and the PX/T8 midpoint, pointing right
//!   (`(C7 − IJ) × (mid(PX, T8) − IJ)` in a right-handed lab such as the ISB one);
//! * X = Y × Z (forward).
//!
//! This is the same construction as [`crate::anthro::static_refine::thorax_frame`], applied
//! frame by frame. The rotation is returned as `R_lab_thorax` (row-major; its columns are the
//! thorax X, Y, Z axes in lab coordinates), as in [`crate::anthro::arm_urdf::ArmModelParams`];
//! a lab point `p` has thorax coordinates `Rᵀ (p − IJ)`.
//!
//! # Missing data
//!
//! A frame where any of the four landmarks is missing (a non-finite coordinate), or where they
//! are degenerate (the PX/T8 and IJ/C7 midpoints within 10⁻³ × the landmarks' spread of each
//! other, or IJ, C7 and the PX/T8 midpoint nearly collinear), has no thorax frame: every marker
//! is NaN in that frame. Nothing is interpolated.

use super::IkError;
use super::trial::marker_label;
use crate::series::{Channel, ChannelKind, Samples, TimeSeries};

/// The ISB thorax landmarks in the order [`to_thorax_frame`] takes them: IJ, PX, C7, T8.
pub const ISB_THORAX_MARKERS: [&str; 4] = ["IJ", "PX", "C7", "T8"];

/// The `frame` string of a series re-expressed by [`to_thorax_frame`].
pub const THORAX_FRAME: &str = "thorax (ISB, Wu et al. 2005: origin IJ, X forward, Y up, Z right), built per frame";

/// A rotation matrix, row-major.
pub type Rotation = [[f64; 3]; 3];

/// A frame in the lab: `(R_lab_frame, origin)` (origin in m).
pub type Pose = (Rotation, [f64; 3]);

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn mid(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// The ISB thorax frame from the four landmarks (lab coordinates, any length unit; m in
/// propel): `(R_lab_thorax, origin)`, the rotation row-major with the thorax X, Y, Z axes as its
/// columns and the origin at IJ (same unit as the input). None when a coordinate is not finite
/// or the landmarks are degenerate (see the module docs).
pub fn thorax_frame(ij: [f64; 3], px: [f64; 3], c7: [f64; 3], t8: [f64; 3]) -> Option<Pose> {
    let pts = [ij, px, c7, t8];
    if !pts.iter().flatten().all(|c| c.is_finite()) {
        return None;
    }
    let mut spread: f64 = 0.0;
    for a in &pts {
        for b in &pts {
            spread = spread.max(norm(sub(*a, *b)));
        }
    }
    if !(spread > 0.0 && spread.is_finite()) {
        return None;
    }
    let upper = mid(ij, c7);
    let lower = mid(px, t8);
    let y = sub(upper, lower);
    let (a, b) = (sub(c7, ij), sub(lower, ij));
    let n = cross(a, b);
    let (ly, la, lb, ln) = (norm(y), norm(a), norm(b), norm(n));
    // |n| = |a| |b| sin(angle): below 1e-6 the three points are collinear for all purposes.
    if !(ly > 1e-3 * spread && la > 1e-3 * spread && lb > 1e-3 * spread && ln > 1e-6 * la * lb) {
        return None;
    }
    let y = scale(y, 1.0 / ly);
    let z = scale(n, 1.0 / ln);
    // y lies in the plane whose normal is n (upper and lower are in it), so y ⟂ z up to rounding;
    // re-orthogonalise z against y all the same.
    let z = sub(z, scale(y, dot(z, y)));
    let lz = norm(z);
    if lz.is_nan() || lz <= 0.5 {
        return None;
    }
    let z = scale(z, 1.0 / lz);
    let x = cross(y, z);
    Some(([[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]], ij))
}

/// Coordinates in a frame `(R, origin)` (as [`thorax_frame`] returns) of the lab point `p`:
/// `Rᵀ (p − origin)`, same unit as `p`.
pub fn to_local(r: &Rotation, origin: [f64; 3], p: [f64; 3]) -> [f64; 3] {
    let d = sub(p, origin);
    [
        r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
        r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
        r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
    ]
}

/// The index of the 3-D channel of `ts` named `name` (or `Subject:name`).
fn point_channel(ts: &TimeSeries, name: &str) -> Option<usize> {
    let is_point = |c: &Channel| matches!(c.samples, Samples::Point(_));
    ts.channels
        .iter()
        .position(|c| is_point(c) && c.name == name)
        .or_else(|| ts.channels.iter().position(|c| is_point(c) && marker_label(&c.name) == name))
}

/// The thorax frame of every frame of `ts` (marker channels in m, lab frame), from the channels
/// named `names` = [IJ, PX, C7, T8] (exactly, or as `Subject:Name`): `(R_lab_thorax, origin in
/// m)` per frame, None where the frame has none. Errors when one of the four channels is not in
/// `ts` (or is not 3-D).
pub fn thorax_poses(ts: &TimeSeries, names: [&str; 4]) -> Result<Vec<Option<Pose>>, IkError> {
    let mut cols: Vec<&[[f64; 3]]> = Vec::with_capacity(4);
    for n in names {
        let idx = point_channel(ts, n)
            .ok_or_else(|| IkError::NoThoraxMarker { name: n.to_string(), stream: ts.name.clone() })?;
        match &ts.channels[idx].samples {
            Samples::Point(v) => cols.push(v),
            Samples::Scalar(_) => return Err(IkError::ThoraxNot3d(n.to_string())),
        }
    }
    let nan = [f64::NAN; 3];
    Ok((0..ts.len)
        .map(|i| {
            let at = |k: usize| cols.get(k).and_then(|c| c.get(i)).copied().unwrap_or(nan);
            thorax_frame(at(0), at(1), at(2), at(3))
        })
        .collect())
}

/// Where a series has no thorax frame, and why: the frames without one, per landmark the frames
/// in which it is missing (not finite), and the frames where all four are present but degenerate.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ThoraxCoverage {
    /// The landmark labels, IJ, PX, C7, T8 order.
    pub markers: Vec<String>,
    pub frames: usize,
    pub frames_without: usize,
    /// Per landmark (same order): frames in which it is missing.
    pub missing: Vec<usize>,
    pub degenerate: usize,
}

impl ThoraxCoverage {
    /// Counts the frames of `ts` (lab frame) without a thorax frame from `names`; errors as
    /// [`thorax_poses`].
    pub fn of(ts: &TimeSeries, names: [&str; 4]) -> Result<ThoraxCoverage, IkError> {
        let poses = thorax_poses(ts, names)?;
        let mut c =
            ThoraxCoverage { markers: names.map(String::from).to_vec(), missing: vec![0; 4], ..Default::default() };
        let cols: Vec<&[[f64; 3]]> = names
            .iter()
            .filter_map(|n| point_channel(ts, n))
            .filter_map(|i| match &ts.channels[i].samples {
                Samples::Point(v) => Some(v.as_slice()),
                Samples::Scalar(_) => None,
            })
            .collect();
        c.add(&poses, &cols);
        Ok(c)
    }

    fn add(&mut self, poses: &[Option<Pose>], cols: &[&[[f64; 3]]]) {
        for (i, p) in poses.iter().enumerate() {
            self.frames += 1;
            if p.is_some() {
                continue;
            }
            self.frames_without += 1;
            let mut any = false;
            for (k, col) in cols.iter().enumerate() {
                if !col.get(i).is_some_and(|p| p.iter().all(|x| x.is_finite())) {
                    self.missing[k] += 1;
                    any = true;
                }
            }
            if !any {
                self.degenerate += 1;
            }
        }
    }

    /// Adds another chunk's counts.
    pub fn merge(&mut self, o: &ThoraxCoverage) {
        if self.missing.len() < o.missing.len() {
            self.missing.resize(o.missing.len(), 0);
        }
        if self.markers.is_empty() {
            self.markers = o.markers.clone();
        }
        self.frames += o.frames;
        self.frames_without += o.frames_without;
        for (a, b) in self.missing.iter_mut().zip(&o.missing) {
            *a += b;
        }
        self.degenerate += o.degenerate;
    }

    /// "no thorax frame in N of M frames: missing IJ (n), PX (n) ...; degenerate (n)".
    pub fn describe(&self) -> String {
        let parts: Vec<String> = self
            .markers
            .iter()
            .zip(&self.missing)
            .filter(|(_, n)| **n > 0)
            .map(|(m, n)| format!("{m} ({n})"))
            .collect();
        let mut s = format!("no thorax frame in {} of {} frames", self.frames_without, self.frames);
        if !parts.is_empty() {
            s.push_str(": missing ");
            s.push_str(&parts.join(", "));
        }
        if self.degenerate > 0 {
            s.push_str(&format!("; landmarks degenerate (collinear or coincident) in {} frames", self.degenerate));
        }
        s
    }
}

/// `ts` with every marker channel (3-D, kind [`ChannelKind::Marker`]) re-expressed in the thorax
/// frame of its own frame (m; see the module docs), `frame` set to [`THORAX_FRAME`]. Frames
/// without a thorax frame are NaN in every marker channel. Scalar channels are kept as they are;
/// 3-D channels of other kinds (forces, moments: free vectors, not points) are dropped. What was
/// done, and how many frames had no thorax frame, goes into `provenance` and `meta`
/// (`thorax_frame.markers`, `thorax_frame.frames_without`). Errors as [`thorax_poses`].
pub fn to_thorax_frame(ts: &TimeSeries, names: [&str; 4]) -> Result<TimeSeries, IkError> {
    let poses = thorax_poses(ts, names)?;
    let without = poses.iter().filter(|p| p.is_none()).count();
    let mut out = TimeSeries::new(ts.name.clone(), ts.rate_hz, ts.start_s, ts.len);
    out.events = ts.events.clone();
    out.meta = ts.meta.clone();
    out.provenance = ts.provenance.clone();
    let mut dropped = Vec::new();
    for c in &ts.channels {
        match &c.samples {
            Samples::Point(v) if c.kind == ChannelKind::Marker => {
                let local: Vec<[f64; 3]> = (0..ts.len)
                    .map(|i| match (poses.get(i).copied().flatten(), v.get(i)) {
                        (Some((r, o)), Some(p)) => to_local(&r, o, *p),
                        _ => [f64::NAN; 3],
                    })
                    .collect();
                out.push(Channel {
                    name: c.name.clone(),
                    kind: c.kind,
                    unit: c.unit.clone(),
                    source_unit: c.source_unit.clone(),
                    samples: Samples::Point(local),
                });
            }
            Samples::Point(_) => dropped.push(c.name.clone()),
            Samples::Scalar(_) => out.push(c.clone()),
        }
    }
    out.frame = THORAX_FRAME.to_string();
    let mut note = format!(
        "thorax frame: marker positions re-expressed per frame in the ISB thorax frame (Wu et al. 2005) built \
         from {} (origin IJ; Y from mid(PX, T8) to mid(IJ, C7); Z normal to the plane of IJ, C7 and mid(PX, T8), \
         right; X = Y x Z), from frame {:?}; {without} of {} frames without a thorax frame (a landmark missing or \
         degenerate) are NaN",
        names.join(", "),
        ts.frame,
        ts.len
    );
    if !dropped.is_empty() {
        note.push_str(&format!("; non-marker 3-D channels dropped: {}", dropped.join(", ")));
    }
    out.provenance.push(note);
    out.meta.insert("thorax_frame.markers".into(), names.join(","));
    out.meta.insert("thorax_frame.frames_without".into(), without.to_string());
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lab point of a point given in a frame: o + R p (R row-major), written out by hand.
    fn place(r: &Rotation, o: [f64; 3], p: [f64; 3]) -> [f64; 3] {
        [
            o[0] + r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2],
            o[1] + r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2],
            o[2] + r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2],
        ]
    }

    /// Landmarks in thorax coordinates for which the ISB construction gives the thorax axes
    /// exactly: mid(IJ, C7) = (-0.07, 0.025, 0) and mid(PX, T8) = (-0.07, -0.16, 0) differ only
    /// in y, and all four lie in z = 0.
    const IJ: [f64; 3] = [0.0, 0.0, 0.0];
    const PX: [f64; 3] = [0.04, -0.17, 0.0];
    const C7: [f64; 3] = [-0.14, 0.05, 0.0];
    const T8: [f64; 3] = [-0.18, -0.15, 0.0];

    const I3: Rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    /// Rotation by +90° about Y: thorax X (forward) -> lab -Z, thorax Z (right) -> lab +X.
    const RY90: Rotation = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]];

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() < tol)
    }

    fn close_r(a: &Rotation, b: &Rotation, tol: f64) -> bool {
        (0..3).all(|i| (0..3).all(|j| (a[i][j] - b[i][j]).abs() < tol))
    }

    #[test]
    fn upright_thorax_at_the_origin_is_the_lab_frame() {
        let (r, o) = thorax_frame(IJ, PX, C7, T8).unwrap();
        assert!(close_r(&r, &I3, 1e-15), "{r:?}");
        assert_eq!(o, IJ);
    }

    #[test]
    fn turned_and_moved_thorax_gives_its_axes_and_origin() {
        // The subject faces lab -Z, right side towards lab +X, IJ at (2.5, 1.2, -0.4).
        let o = [2.5, 1.2, -0.4];
        let lab = |p| place(&RY90, o, p);
        let (r, origin) = thorax_frame(lab(IJ), lab(PX), lab(C7), lab(T8)).unwrap();
        // Columns: X = (0, 0, -1), Y = (0, 1, 0), Z = (1, 0, 0).
        assert!(close_r(&r, &RY90, 1e-12), "{r:?}");
        assert!(close(origin, o, 1e-15));
        // 0.1 m in front of IJ in the lab is lab o + (0, 0, -0.1); 0.2 m to the right is
        // o + (0.2, 0, 0); 0.3 m up is o + (0, 0.3, 0).
        assert!(close(to_local(&r, origin, [2.5, 1.2, -0.5]), [0.1, 0.0, 0.0], 1e-12));
        assert!(close(to_local(&r, origin, [2.7, 1.2, -0.4]), [0.0, 0.0, 0.2], 1e-12));
        assert!(close(to_local(&r, origin, [2.5, 1.5, -0.4]), [0.0, 0.3, 0.0], 1e-12));
    }

    #[test]
    fn leaning_thorax_tilts_y_towards_the_lean() {
        // Trunk leaning forward by 30°: a rotation by -30° about Z takes the up axis (0, 1, 0)
        // to (sin 30°, cos 30°, 0) = (0.5, 0.866.., 0) and the forward axis to (cos 30°, -sin 30°, 0).
        let (s, c) = (0.5, 3f64.sqrt() / 2.0);
        let rz: Rotation = [[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]];
        let lab = |p| place(&rz, [0.0, 0.9, 0.0], p);
        let (r, _) = thorax_frame(lab(IJ), lab(PX), lab(C7), lab(T8)).unwrap();
        let y = [r[0][1], r[1][1], r[2][1]];
        let x = [r[0][0], r[1][0], r[2][0]];
        assert!(close(y, [0.5, c, 0.0], 1e-12) && close(x, [c, -0.5, 0.0], 1e-12), "{r:?}");
    }

    #[test]
    fn y_follows_the_midpoints_even_when_not_along_c7_ij() {
        // mid(IJ, C7) = (-0.05, 0, 0), mid(PX, T8) = (-0.05, -0.2, 0.02): Y along (0, 0.2, -0.02).
        let (ij, c7, px, t8) = ([0.0, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, -0.2, 0.02], [-0.1, -0.2, 0.02]);
        let (r, _) = thorax_frame(ij, px, c7, t8).unwrap();
        let l = (0.2f64 * 0.2 + 0.02 * 0.02).sqrt();
        assert!(close([r[0][1], r[1][1], r[2][1]], [0.0, 0.2 / l, -0.02 / l], 1e-12), "{r:?}");
        // Orthonormal and right-handed.
        let col = |j: usize| [r[0][j], r[1][j], r[2][j]];
        for a in 0..3 {
            for b in 0..3 {
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((dot(col(a), col(b)) - want).abs() < 1e-12);
            }
        }
        assert!(close(cross(col(0), col(1)), col(2), 1e-12));
    }

    #[test]
    fn missing_or_degenerate_landmarks_give_none() {
        assert!(thorax_frame([f64::NAN, 0.0, 0.0], PX, C7, T8).is_none());
        assert!(thorax_frame(IJ, PX, C7, [0.0, f64::INFINITY, 0.0]).is_none());
        assert!(thorax_frame(IJ, IJ, IJ, IJ).is_none());
        // All four on one line.
        assert!(thorax_frame([0.0; 3], [0.0, -0.2, 0.0], [0.0, 0.05, 0.0], [0.0, -0.15, 0.0]).is_none());
        // The two midpoints coincide.
        assert!(thorax_frame([0.0; 3], [0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0; 3]).is_none());
    }

    fn series(frames: &[(Rotation, [f64; 3])], extra_local: [f64; 3]) -> TimeSeries {
        let n = frames.len();
        let mut ts = TimeSeries::new("markers", 100.0, 0.5, n);
        ts.provenance.push("read from x.trc".into());
        for (name, local) in [("S1:IJ", IJ), ("S1:PX", PX), ("S1:C7", C7), ("S1:T8", T8), ("S1:RLE", extra_local)] {
            let v = frames.iter().map(|(r, o)| place(r, *o, local)).collect();
            ts.push(Channel::point(name, ChannelKind::Marker, "m", "mm", v));
        }
        ts.push(Channel::scalar("trigger", ChannelKind::Analog, "V", "V", vec![1.0; n]));
        ts.push(Channel::point("force", ChannelKind::Force, "N", "N", vec![[1.0, 2.0, 3.0]; n]));
        ts
    }

    #[test]
    fn series_is_re_expressed_per_frame() {
        let rle = [0.01, -0.30, 0.20];
        let frames = [(I3, [0.0, 0.0, 0.0]), (RY90, [3.0, 1.1, 0.2]), (I3, [1.0, 1.0, 1.0])];
        let mut ts = series(&frames, rle);
        // Frame 2 loses PX.
        if let Samples::Point(v) = &mut ts.channels[1].samples {
            v[2] = [f64::NAN; 3];
        }
        let out = to_thorax_frame(&ts, ISB_THORAX_MARKERS).unwrap();
        assert_eq!((out.len, out.rate_hz, out.start_s), (3, 100.0, 0.5));
        assert_eq!(out.frame, THORAX_FRAME);
        let Samples::Point(le) = &out.channel("S1:RLE").unwrap().samples else { panic!() };
        assert!(close(le[0], rle, 1e-12) && close(le[1], rle, 1e-12), "{le:?}");
        assert!(le[2].iter().all(|c| c.is_nan()));
        let Samples::Point(px) = &out.channel("S1:PX").unwrap().samples else { panic!() };
        assert!(close(px[1], PX, 1e-12));
        let Samples::Point(ij) = &out.channel("S1:IJ").unwrap().samples else { panic!() };
        assert!(close(ij[1], [0.0; 3], 1e-12));
        assert_eq!(out.channel("S1:RLE").unwrap().source_unit, "mm");
        // Scalars kept, free vectors dropped, and all of it said.
        assert!(out.channel("trigger").is_some() && out.channel("force").is_none());
        assert_eq!(out.provenance[0], "read from x.trc");
        let p = out.provenance.last().unwrap();
        assert!(p.contains("IJ, PX, C7, T8") && p.contains("1 of 3 frames") && p.contains("force"), "{p}");
        assert_eq!(out.meta["thorax_frame.frames_without"], "1");
    }

    #[test]
    fn coverage_says_which_landmarks_are_missing() {
        let frames = [(I3, [0.0; 3]); 5];
        let mut ts = series(&frames, [0.1, -0.3, 0.2]);
        // Frame 1 loses PX, frame 3 loses PX and T8, frame 4 has all four on one point.
        for (ch, f) in [(1, 1), (1, 3), (3, 3)] {
            if let Samples::Point(v) = &mut ts.channels[ch].samples {
                v[f] = [f64::NAN; 3];
            }
        }
        for ch in 0..4 {
            if let Samples::Point(v) = &mut ts.channels[ch].samples {
                v[4] = [0.5, 0.5, 0.5];
            }
        }
        let c = ThoraxCoverage::of(&ts, ISB_THORAX_MARKERS).unwrap();
        assert_eq!((c.frames, c.frames_without, c.missing.clone(), c.degenerate), (5, 3, vec![0, 2, 0, 1], 1));
        assert_eq!(
            c.describe(),
            "no thorax frame in 3 of 5 frames: missing PX (2), T8 (1); landmarks degenerate (collinear or \
             coincident) in 1 frames"
        );
        let mut all = c.clone();
        all.merge(&c);
        assert_eq!((all.frames, all.missing[1]), (10, 4));
    }

    #[test]
    fn a_missing_landmark_channel_is_an_error() {
        let ts = series(&[(I3, [0.0; 3])], [0.0; 3]);
        let e = to_thorax_frame(&ts, ["IJ", "XP", "C7", "T8"]).unwrap_err();
        assert!(e.to_string().contains("\"XP\""), "{e}");
        assert!(to_thorax_frame(&ts, ["IJ", "PX", "C7", "trigger"]).is_err());
    }
}
