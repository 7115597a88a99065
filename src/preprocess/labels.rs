//! Marker label checks: swapped labels within a segment's marker group, found from the rigid
//! inter-marker distances.
//!
//! Markers on one segment (a cluster plate and the segment's bony landmarks) keep their mutual
//! distances, so a label swap shows as a distance matrix that matches the right one only after
//! permuting the labels. Per configured group (`[preprocess.segment_markers]`, 3 to
//! [`MAX_GROUP`] labels) and per trial:
//!
//! 1. **Whole-trial swaps.** The trial's robust distance matrix (per pair, the median over the
//!    frames where both markers are present) is compared with the subject's consensus (per pair,
//!    the median over the subject's trials); every permutation of the group's labels is tried.
//!    A swap is reported when the best permutation's RMS misfit is at least `min_gain_mm` below
//!    the labels-as-recorded misfit and at most half of it. Needs 3 trials or more (with 2, the
//!    median is their mean and cannot say which one is wrong).
//! 2. **Mid-trial swaps.** Per frame, the distances (after any whole-trial fix) against the
//!    consensus (or, with fewer than 3 trials, against the trial's own median matrix, which the
//!    majority of its frames sets); frames whose recorded labels misfit by at least
//!    `min_gain_mm` are tried against every permutation with the same criterion. A run of at
//!    least `min_run_s` seconds of frames best fitted by one same permutation is a swap from its
//!    first to its last frame (frames where it cannot be told, e.g. markers missing, do not end a
//!    run).
//!
//! A permutation `σ` maps "the data recorded under label `i`" to "the marker `σ(i)` it really
//! is". Distance-invariant swaps (a rectangular plate turned by 180° without landmarks in the
//! group) cannot be found: [`GroupCheck::ambiguous`] lists the permutations that leave the
//! consensus distances within `min_gain_mm`, so the report says what a group cannot resolve.
//! Positions in m; the report in mm.

use crate::series::{Samples, TimeSeries};
use crate::signal::window::median;
use serde::Serialize;
use std::collections::BTreeMap;
use std::ops::Range;

/// Most labels in one group (8! = 40320 permutations).
pub const MAX_GROUP: usize = 8;

/// Thresholds of the check.
#[derive(Debug, Clone, Copy)]
pub struct LabelCheckParams {
    /// Least improvement of the RMS distance misfit (mm) a permutation must bring.
    pub min_gain_mm: f64,
    /// Shortest mid-trial swap, s.
    pub min_run_s: f64,
}

/// One pair's distances, mm.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PairEvidence {
    pub a: String,
    pub b: String,
    /// The reference (consensus, or the trial's own median for a mid-trial check).
    pub reference_mm: f64,
    /// As recorded.
    pub before_mm: f64,
    /// After relabelling.
    pub after_mm: f64,
}

/// A suspected swap in one trial.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SuspectedSwap {
    pub group: String,
    /// "whole trial" or "mid-trial".
    pub kind: &'static str,
    /// The relabelling: (recorded label, the marker it really is), moved labels only.
    pub relabel: Vec<(String, String)>,
    /// Frames (from, to exclusive) and times (s) it covers.
    pub frames: (usize, usize),
    pub from_s: f64,
    pub to_s: f64,
    /// RMS misfit against the reference before and after relabelling, mm.
    pub rms_before_mm: f64,
    pub rms_after_mm: f64,
    /// The pairs the relabelling changes (reference, before, after).
    pub evidence: Vec<PairEvidence>,
    /// "consensus of N trials" or "this trial's median".
    pub reference: String,
}

/// What to do to one trial's marker channels: over `frames`, the data of `from` goes to `to`
/// (applied in order, each on the result of the previous).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Relabel {
    pub frames: Range<usize>,
    pub moves: Vec<(String, String)>,
}

/// One group over the subject.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct GroupCheck {
    pub group: String,
    pub markers: Vec<String>,
    /// Trials with the group (at least 3 pairs measured).
    pub trials: usize,
    /// Consensus distance matrix, mm (NaN → null where no trial measured the pair).
    pub consensus_mm: Vec<Vec<Option<f64>>>,
    /// Relabellings the consensus distances do not change by `min_gain_mm` (undetectable swaps).
    pub ambiguous: Vec<Vec<(String, String)>>,
    pub notes: Vec<String>,
}

/// One trial's result.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct TrialLabelCheck {
    pub trial: String,
    pub swaps: Vec<SuspectedSwap>,
    /// The fix of every swap, in order.
    pub relabels: Vec<Relabel>,
    /// Per group, the trial's median distance matrix as recorded, mm.
    pub distances_mm: BTreeMap<String, Vec<Vec<Option<f64>>>>,
}

/// The subject's result.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct SubjectLabelCheck {
    pub groups: Vec<GroupCheck>,
    pub trials: Vec<TrialLabelCheck>,
}

type Matrix = Vec<Vec<f64>>;

/// Every permutation of `0..k` (Heap's algorithm), the identity first.
fn permutations(k: usize) -> Vec<Vec<usize>> {
    let mut a: Vec<usize> = (0..k).collect();
    let mut out = vec![a.clone()];
    let mut c = vec![0usize; k];
    let mut i = 0;
    while i < k {
        if c[i] < i {
            if i % 2 == 0 {
                a.swap(0, i);
            } else {
                a.swap(c[i], i);
            }
            out.push(a.clone());
            c[i] += 1;
            i = 0;
        } else {
            c[i] = 0;
            i += 1;
        }
    }
    out
}

fn dist(p: [f64; 3], q: [f64; 3]) -> f64 {
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}

/// The group's positions in `ts` (None for a label the trial lacks).
fn group_points<'a>(ts: &'a TimeSeries, markers: &[String]) -> Vec<Option<&'a [[f64; 3]]>> {
    markers.iter().map(|m| ts.point(m)).collect()
}

/// The distance matrix of one frame (m); NaN where a marker is missing.
fn frame_matrix(pts: &[Option<&[[f64; 3]]>], t: usize) -> Matrix {
    let k = pts.len();
    let mut d = vec![vec![f64::NAN; k]; k];
    for i in 0..k {
        for j in (i + 1)..k {
            if let (Some(p), Some(q)) = (pts[i].and_then(|s| s.get(t)), pts[j].and_then(|s| s.get(t))) {
                let v = dist(*p, *q);
                d[i][j] = v;
                d[j][i] = v;
            }
        }
    }
    d
}

/// Per pair, the median over frames `frames` of the distance (m).
fn median_matrix(pts: &[Option<&[[f64; 3]]>], frames: Range<usize>) -> Matrix {
    let k = pts.len();
    let mut d = vec![vec![f64::NAN; k]; k];
    for i in 0..k {
        for j in (i + 1)..k {
            if let (Some(p), Some(q)) = (pts[i], pts[j]) {
                let r = frames.start.min(p.len())..frames.end.min(p.len()).min(q.len());
                let v = median(r.map(|t| dist(p[t], q[t])).collect());
                d[i][j] = v;
                d[j][i] = v;
            }
        }
    }
    d
}

/// RMS (m) of `m[i][j] - r[σ(i)][σ(j)]` over the pairs finite in both, and the pair count.
fn misfit(m: &Matrix, r: &Matrix, sigma: &[usize]) -> (f64, usize) {
    let (mut s, mut n) = (0.0, 0);
    for i in 0..m.len() {
        for j in (i + 1)..m.len() {
            let e = m[i][j] - r[sigma[i]][sigma[j]];
            if e.is_finite() {
                s += e * e;
                n += 1;
            }
        }
    }
    if n == 0 { (f64::NAN, 0) } else { ((s / n as f64).sqrt(), n) }
}

/// The best non-identity permutation of `m` against `r` if it passes the criterion: (σ, misfit
/// as recorded, misfit after), m. Among equal misfits (within 1e-9 m) the one moving fewest labels.
fn best_swap(m: &Matrix, r: &Matrix, perms: &[Vec<usize>], min_gain_m: f64) -> Option<(Vec<usize>, f64, f64)> {
    let (e0, n0) = misfit(m, r, &perms[0]);
    if n0 < 3 || e0 < min_gain_m {
        return None;
    }
    let moved = |s: &[usize]| s.iter().enumerate().filter(|(i, v)| i != *v).count();
    let mut best: Option<(&Vec<usize>, f64)> = None;
    for s in &perms[1..] {
        let (e, n) = misfit(m, r, s);
        if n < 3 || !e.is_finite() {
            continue;
        }
        let better = match best {
            None => true,
            Some((b, eb)) => e < eb - 1e-9 || (e <= eb + 1e-9 && moved(s) < moved(b)),
        };
        if better {
            best = Some((s, e));
        }
    }
    let (s, e) = best?;
    (e0 - e >= min_gain_m && e <= 0.5 * e0).then(|| (s.clone(), e0, e))
}

fn moves(markers: &[String], sigma: &[usize]) -> Vec<(String, String)> {
    sigma.iter().enumerate().filter(|(i, s)| i != *s).map(|(i, &s)| (markers[i].clone(), markers[s].clone())).collect()
}

fn to_mm(m: &Matrix) -> Vec<Vec<Option<f64>>> {
    m.iter().map(|r| r.iter().map(|v| v.is_finite().then(|| (v * 1e4).round() / 10.0)).collect()).collect()
}

/// The pairs whose distance a relabelling changes: reference, as recorded, after (mm).
fn evidence(markers: &[String], m: &Matrix, r: &Matrix, sigma: &[usize]) -> Vec<PairEvidence> {
    let k = markers.len();
    let mut out = Vec::new();
    // After relabelling, the pair (σ(i), σ(j)) has the recorded m[i][j].
    let mut after = vec![vec![f64::NAN; k]; k];
    for i in 0..k {
        for j in 0..k {
            after[sigma[i]][sigma[j]] = m[i][j];
        }
    }
    for i in 0..k {
        for j in (i + 1)..k {
            let (b, a) = (m[i][j], after[i][j]);
            if (b - a).abs() > 1e-4 || (b.is_finite() != a.is_finite()) {
                out.push(PairEvidence {
                    a: markers[i].clone(),
                    b: markers[j].clone(),
                    reference_mm: (r[i][j] * 1e4).round() / 10.0,
                    before_mm: (b * 1e4).round() / 10.0,
                    after_mm: (a * 1e4).round() / 10.0,
                });
            }
        }
    }
    out
}

/// `m` with the data of label `i` moved to `σ(i)`.
fn permuted(m: &Matrix, sigma: &[usize]) -> Matrix {
    let k = m.len();
    let mut out = vec![vec![f64::NAN; k]; k];
    for i in 0..k {
        for j in 0..k {
            out[sigma[i]][sigma[j]] = m[i][j];
        }
    }
    out
}

/// Checks every group over the subject's trials (`(name, marker stream)`, positions in m).
pub fn check_subject(
    trials: &[(&str, &TimeSeries)],
    groups: &BTreeMap<String, Vec<String>>,
    p: &LabelCheckParams,
) -> SubjectLabelCheck {
    let min_gain = p.min_gain_mm * 1e-3;
    let mut out = SubjectLabelCheck {
        groups: Vec::new(),
        trials: trials.iter().map(|(n, _)| TrialLabelCheck { trial: n.to_string(), ..Default::default() }).collect(),
    };
    for (gname, markers) in groups {
        let k = markers.len();
        if !(3..=MAX_GROUP).contains(&k) {
            continue;
        }
        let perms = permutations(k);
        let pts: Vec<Vec<Option<&[[f64; 3]]>>> = trials.iter().map(|(_, ts)| group_points(ts, markers)).collect();
        let mats: Vec<Matrix> = trials.iter().zip(&pts).map(|((_, ts), pt)| median_matrix(pt, 0..ts.len)).collect();
        let measured = |m: &Matrix| {
            (0..k).flat_map(|i| ((i + 1)..k).map(move |j| (i, j))).filter(|&(i, j)| m[i][j].is_finite()).count()
        };
        let with: Vec<usize> = (0..trials.len()).filter(|&t| measured(&mats[t]) >= 3).collect();
        let mut cons = vec![vec![f64::NAN; k]; k];
        for i in 0..k {
            for j in 0..k {
                if i != j {
                    cons[i][j] = median(with.iter().map(|&t| mats[t][i][j]).collect());
                }
            }
        }
        let use_consensus = with.len() >= 3;
        let mut notes = Vec::new();
        if !use_consensus {
            notes.push(format!(
                "{} trial(s) with this group: no consensus (needs 3), whole-trial swaps not checked; mid-trial swaps against each trial's own median",
                with.len()
            ));
        }
        let ambiguous: Vec<Vec<(String, String)>> = if use_consensus {
            perms[1..]
                .iter()
                .filter(|s| {
                    let (e, n) = misfit(&cons, &cons, s);
                    n >= 3 && e < min_gain
                })
                .take(6)
                .map(|s| moves(markers, s))
                .collect()
        } else {
            Vec::new()
        };
        if !ambiguous.is_empty() {
            notes.push(format!(
                "{} relabelling(s) leave the consensus distances within {} mm: such swaps cannot be resolved by this group",
                ambiguous.len(),
                p.min_gain_mm
            ));
        }
        for &t in &with {
            let (tname, ts) = trials[t];
            let res = &mut out.trials[t];
            res.distances_mm.insert(gname.clone(), to_mm(&mats[t]));
            let time = |f: usize| ts.start_s + f as f64 / ts.rate_hz;
            // 1. Whole trial against the consensus.
            let mut sigma_w: Vec<usize> = (0..k).collect();
            if use_consensus && let Some((s, e0, e1)) = best_swap(&mats[t], &cons, &perms, min_gain) {
                res.swaps.push(SuspectedSwap {
                    group: gname.clone(),
                    kind: "whole trial",
                    relabel: moves(markers, &s),
                    frames: (0, ts.len),
                    from_s: time(0),
                    to_s: time(ts.len.saturating_sub(1)),
                    rms_before_mm: e0 * 1e3,
                    rms_after_mm: e1 * 1e3,
                    evidence: evidence(markers, &mats[t], &cons, &s),
                    reference: format!("consensus of {} trials", with.len()),
                });
                res.relabels.push(Relabel { frames: 0..ts.len, moves: moves(markers, &s) });
                sigma_w = s;
            }
            // 2. Frame by frame, in the corrected labels.
            let reference = if use_consensus { cons.clone() } else { mats[t].clone() };
            let ref_name =
                if use_consensus { format!("consensus of {} trials", with.len()) } else { format!("{tname}'s median") };
            let min_run = ((p.min_run_s * ts.rate_hz).ceil() as usize).max(1);
            // Per frame: None = cannot tell, Some(0) = as labelled, Some(p) = permutation index p.
            let state: Vec<Option<usize>> = (0..ts.len)
                .map(|f| {
                    let d = permuted(&frame_matrix(&pts[t], f), &sigma_w);
                    let (e0, n0) = misfit(&d, &reference, &perms[0]);
                    if n0 < 3 {
                        None
                    } else if e0 < min_gain {
                        Some(0)
                    } else {
                        best_swap(&d, &reference, &perms, min_gain)
                            .and_then(|(s, _, _)| perms.iter().position(|q| *q == s))
                    }
                })
                .collect();
            // Runs of one permutation over the known frames.
            let mut f = 0;
            while f < ts.len {
                let Some(Some(pi)) = state.get(f).copied().filter(|s| s.is_some_and(|v| v > 0)) else {
                    f += 1;
                    continue;
                };
                let (start, mut last, mut count, mut g) = (f, f, 0usize, f);
                while g < ts.len {
                    match state[g] {
                        Some(q) if q == pi => {
                            last = g;
                            count += 1;
                        }
                        Some(_) => break,
                        None => {}
                    }
                    g += 1;
                }
                if count >= min_run {
                    let s = &perms[pi];
                    let seg = median_matrix(&pts[t], start..last + 1);
                    let seg = permuted(&seg, &sigma_w);
                    let (e0, _) = misfit(&seg, &reference, &perms[0]);
                    let (e1, _) = misfit(&seg, &reference, s);
                    res.swaps.push(SuspectedSwap {
                        group: gname.clone(),
                        kind: "mid-trial",
                        relabel: moves(markers, s),
                        frames: (start, last + 1),
                        from_s: time(start),
                        to_s: time(last),
                        rms_before_mm: e0 * 1e3,
                        rms_after_mm: e1 * 1e3,
                        evidence: evidence(markers, &seg, &reference, s),
                        reference: ref_name.clone(),
                    });
                    res.relabels.push(Relabel { frames: start..last + 1, moves: moves(markers, s) });
                }
                f = g.max(f + 1);
            }
        }
        out.groups.push(GroupCheck {
            group: gname.clone(),
            markers: markers.clone(),
            trials: with.len(),
            consensus_mm: to_mm(&cons),
            ambiguous,
            notes,
        });
    }
    out
}

/// Applies `relabels` to the marker channels of `ts`, a chunk whose first row is frame
/// `first_frame` of the trial: within each relabel's frames the samples of `from` move to `to`.
/// Labels the chunk lacks are skipped.
pub fn apply_relabels(ts: &mut TimeSeries, first_frame: usize, relabels: &[Relabel]) {
    for r in relabels {
        let a = r.frames.start.saturating_sub(first_frame).min(ts.len);
        let b = r.frames.end.saturating_sub(first_frame).min(ts.len);
        if a >= b {
            continue;
        }
        let taken: Vec<Option<Vec<[f64; 3]>>> = r
            .moves
            .iter()
            .map(|(from, _)| ts.point(from).and_then(|p| p.get(a..b)).map(<[[f64; 3]]>::to_vec))
            .collect();
        for ((_, to), data) in r.moves.iter().zip(taken) {
            if let (Some(data), Some(ch)) = (data, ts.channel_mut(to))
                && let Samples::Point(p) = &mut ch.samples
                && p.len() >= b
            {
                p[a..b].copy_from_slice(&data);
            }
        }
    }
}

/// One provenance/report line per swap.
pub fn describe(s: &SuspectedSwap) -> String {
    let moves: Vec<String> = s.relabel.iter().map(|(a, b)| format!("{a}->{b}")).collect();
    format!(
        "{} label swap in group {} ({}), {:.2}-{:.2} s: RMS distance misfit vs {} {:.1} mm as recorded, {:.1} mm relabelled",
        s.kind,
        s.group,
        moves.join(", "),
        s.from_s,
        s.to_s,
        s.reference,
        s.rms_before_mm,
        s.rms_after_mm
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::series::{Channel, ChannelKind};

    /// A humerus-like group: a 4-marker plate (50 × 60 mm) and two epicondyles, the medial one
    /// posterior to the plate's mid-plane (as on a real arm, which breaks the plate's front/back
    /// symmetry); the segment moves rigidly with ±1 mm noise per coordinate.
    const LABELS: [&str; 6] = ["AS", "PS", "AI", "PI", "LE", "ME"];
    const LOCAL: [[f64; 3]; 6] = [
        [0.025, -0.10, 0.05],
        [-0.025, -0.10, 0.05],
        [0.025, -0.16, 0.05],
        [-0.025, -0.16, 0.05],
        [0.0, -0.30, 0.045],
        [-0.04, -0.30, -0.04],
    ];

    fn trial(n: usize, local: &[[f64; 3]], seed: u64) -> TimeSeries {
        let mut ts = TimeSeries::new("markers", 100.0, 0.0, n);
        let mut s = seed;
        let mut noise = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2e-3
        };
        let mut chans: Vec<Vec<[f64; 3]>> = vec![Vec::new(); local.len()];
        for f in 0..n {
            let a = 0.8 * (f as f64 * 0.05).sin();
            let (c, sn) = (a.cos(), a.sin());
            let o = [0.1 * f as f64 * 0.01, 1.0, 0.2];
            for (m, l) in local.iter().enumerate() {
                // Rotation about the lateral (z) axis.
                let p = [c * l[0] - sn * l[1], sn * l[0] + c * l[1], l[2]];
                chans[m].push([o[0] + p[0] + noise(), o[1] + p[1] + noise(), o[2] + p[2] + noise()]);
            }
        }
        for (m, v) in chans.into_iter().enumerate() {
            ts.push(Channel::point(LABELS[m], ChannelKind::Marker, "m", "mm", v));
        }
        ts
    }

    fn groups(labels: &[&str]) -> BTreeMap<String, Vec<String>> {
        BTreeMap::from([("humerus_l".to_string(), labels.iter().map(|s| s.to_string()).collect())])
    }

    const P: LabelCheckParams = LabelCheckParams { min_gain_mm: 3.0, min_run_s: 0.1 };

    /// Swaps the data of two channels over `frames`.
    fn swap(ts: &mut TimeSeries, a: &str, b: &str, frames: Range<usize>) {
        let pa = ts.point(a).unwrap().to_vec();
        let pb = ts.point(b).unwrap().to_vec();
        for (name, src) in [(a, &pb), (b, &pa)] {
            if let Samples::Point(p) = &mut ts.channel_mut(name).unwrap().samples {
                p[frames.clone()].copy_from_slice(&src[frames.clone()]);
            }
        }
    }

    #[test]
    fn permutations_are_all_distinct() {
        let p = permutations(4);
        assert_eq!(p.len(), 24);
        assert_eq!(p[0], vec![0, 1, 2, 3]);
        let set: std::collections::BTreeSet<_> = p.iter().collect();
        assert_eq!(set.len(), 24);
    }

    #[test]
    fn whole_trial_swap_found_and_fixed_no_swap_silent() {
        let mut ts: Vec<TimeSeries> = (0..4).map(|s| trial(300, &LOCAL, 7 + s)).collect();
        swap(&mut ts[2], "AS", "PS", 0..300);
        swap(&mut ts[2], "AI", "PI", 0..300);
        let named: Vec<(&str, &TimeSeries)> = ["t0", "t1", "t2", "t3"].iter().copied().zip(ts.iter()).collect();
        let r = check_subject(&named, &groups(&LABELS), &P);
        for (i, t) in r.trials.iter().enumerate() {
            if i == 2 {
                assert_eq!(t.swaps.len(), 1, "{:?}", t.swaps);
                let s = &t.swaps[0];
                assert_eq!(s.kind, "whole trial");
                let mut mv = s.relabel.clone();
                mv.sort();
                let want: Vec<(String, String)> = [("AI", "PI"), ("AS", "PS"), ("PI", "AI"), ("PS", "AS")]
                    .iter()
                    .map(|(a, b)| (a.to_string(), b.to_string()))
                    .collect();
                assert_eq!(mv, want);
                assert!(s.rms_before_mm > 4.0 && s.rms_after_mm < 1.5, "{s:?}");
                // Evidence: e.g. AS–LE is the consensus's PS–LE distance as recorded.
                assert!(
                    s.evidence.iter().any(|e| e.a == "AS" && e.b == "ME" && (e.after_mm - e.reference_mm).abs() < 2.0)
                );
            } else {
                assert!(t.swaps.is_empty(), "{i}: {:?}", t.swaps);
            }
        }
        // The fix: the relabelled trial's distances match the consensus.
        let mut fixed = ts[2].clone();
        apply_relabels(&mut fixed, 0, &r.trials[2].relabels);
        let m = median_matrix(&group_points(&fixed, &groups(&LABELS)["humerus_l"]), 0..300);
        let cons = &r.groups[0].consensus_mm;
        for i in 0..6 {
            for j in (i + 1)..6 {
                assert!((m[i][j] * 1e3 - cons[i][j].unwrap()).abs() < 1.5, "{i} {j}");
            }
        }
        // The chunked application gives the same: frames 100.. in a chunk starting at 100.
        let mut chunk = ts[2].clone();
        chunk.len = 200;
        for c in &mut chunk.channels {
            if let Samples::Point(p) = &mut c.samples {
                p.drain(..100);
            }
        }
        apply_relabels(&mut chunk, 100, &r.trials[2].relabels);
        assert_eq!(chunk.point("AS").unwrap()[0], fixed.point("AS").unwrap()[100]);
    }

    #[test]
    fn mid_trial_swap_found_with_its_times() {
        let mut ts: Vec<TimeSeries> = (0..3).map(|s| trial(400, &LOCAL, 11 + s)).collect();
        swap(&mut ts[1], "AS", "PS", 250..400);
        let named: Vec<(&str, &TimeSeries)> = ["a", "b", "c"].iter().copied().zip(ts.iter()).collect();
        let r = check_subject(&named, &groups(&LABELS), &P);
        assert!(r.trials[0].swaps.is_empty() && r.trials[2].swaps.is_empty());
        let s = &r.trials[1].swaps;
        assert_eq!(s.len(), 1, "{s:?}");
        assert_eq!((s[0].kind, s[0].frames), ("mid-trial", (250, 400)));
        assert!((s[0].from_s - 2.5).abs() < 1e-9);
        assert!(s[0].rms_after_mm < 0.3 * s[0].rms_before_mm);
        // One trial alone: against its own median (the unswapped majority), same finding.
        let r1 = check_subject(&[("b", &ts[1])], &groups(&LABELS), &P);
        assert_eq!(r1.trials[0].swaps.len(), 1);
        assert_eq!(r1.trials[0].swaps[0].frames, (250, 400));
        assert!(r1.groups[0].notes[0].contains("no consensus"));
    }

    /// A rectangular plate alone: turning it by 180° (AS<->PI, PS<->AI) keeps every distance;
    /// the group says so and reports nothing.
    #[test]
    fn symmetric_plate_cannot_resolve() {
        let plate = &LABELS[..4];
        let mut ts: Vec<TimeSeries> = (0..3).map(|s| trial(200, &LOCAL, 3 + s)).collect();
        swap(&mut ts[0], "AS", "PI", 0..200);
        swap(&mut ts[0], "PS", "AI", 0..200);
        let named: Vec<(&str, &TimeSeries)> = ["a", "b", "c"].iter().copied().zip(ts.iter()).collect();
        let r = check_subject(&named, &groups(plate), &P);
        assert!(r.trials.iter().all(|t| t.swaps.is_empty()));
        let amb = &r.groups[0].ambiguous;
        assert!(amb.iter().any(|m| m.contains(&("AS".to_string(), "PI".to_string()))), "{amb:?}");
        assert!(r.groups[0].notes.iter().any(|n| n.contains("cannot be resolved")));
        // With the landmarks in the group the same swap is found.
        let r = check_subject(&named, &groups(&LABELS), &P);
        assert_eq!(r.trials[0].swaps.len(), 1);
        assert!(r.groups[0].ambiguous.is_empty());
    }
}
