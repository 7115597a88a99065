//! Marker label checks (preprocess) on the fei-nta day-1 recordings
//! (../shared/data/fei-nta-propulsion/day1, four passes of one subject, markers only).
//! day1/propulsion2.trc has the left upper-arm cluster's anterior and posterior labels swapped
//! at both levels (LAS<->LPS, LAI<->LPI) for the whole trial; the other three are labelled
//! right (tests/it/ik_real.rs shows it independently: in propulsion2 the cluster offsets
//! calibrated by IK put LAS behind LPS). The check must report that swap in propulsion2 only, and
//! with `fix_label_swaps = true` the fixed trial's distances must match the other trials'.

use crate::util::{pipeline, scratch, shared_or_skip, text};
use propel::parquet_io::read_timeseries;
use propel::signal::window::median;

const LEFT: [&str; 6] = ["LAS", "LPS", "LAI", "LPI", "LLE", "LME"];
const RIGHT: [&str; 6] = ["RAS", "RPS", "RAI", "RPI", "RLE", "RME"];

/// Per pair (i < j), the median over frames with both markers of their distance, mm.
fn matrix(path: &std::path::Path, labels: &[&str]) -> Vec<f64> {
    let ts = read_timeseries(path).unwrap();
    let pts: Vec<&[[f64; 3]]> = labels.iter().map(|l| ts.point(l).unwrap()).collect();
    let mut out = Vec::new();
    for i in 0..labels.len() {
        for j in (i + 1)..labels.len() {
            let d: Vec<f64> = pts[i]
                .iter()
                .zip(pts[j])
                .filter(|(p, q)| p.iter().chain(q.iter()).all(|v| v.is_finite()))
                .map(|(p, q)| 1e3 * ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
                .collect();
            out.push(median(d));
        }
    }
    out
}

fn pair_names(labels: &[&str]) -> Vec<String> {
    (0..labels.len())
        .flat_map(|i| ((i + 1)..labels.len()).map(move |j| format!("{}-{}", labels[i], labels[j])))
        .collect()
}

#[test]
fn day1_left_cluster_swap_reported_and_fixed() {
    let Some(data) = shared_or_skip("data/fei-nta-propulsion/day1") else { return };
    let dir = scratch("labels-day1");
    let mut toml = String::from(
        r#"[project]
name = "fei-nta day 1"

[preprocess]
fix_label_swaps = false

[preprocess.segment_markers]
humerus_l = ["LAS", "LPS", "LAI", "LPI", "LLE", "LME"]
humerus_r = ["RAS", "RPS", "RAI", "RPI", "RLE", "RME"]

[[subject]]
id = "F01"
sex = "male"
height_m = 1.75
mass_kg = 70.0
handle_distance_m = 0.375
"#,
    );
    for k in 1..=4 {
        toml += &format!(
            "\n  [[subject.trial]]\n  name = \"p{k}\"\n  kind = \"propulsion\"\n  interface = \"handrim\"\n  markers = \"{}\"\n",
            data.join(format!("propulsion{k}.trc")).display()
        );
    }
    let report = |k: usize| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join(format!("derived/F01/preprocess/p{k}.report.json"))).unwrap())
            .unwrap()
    };
    std::fs::write(dir.join("pipeline.toml"), &toml).unwrap();
    let o = pipeline(&dir, &["run", "--quiet", "--stage", "preprocess"]);
    assert!(o.status.success(), "{}", text(&o));
    for k in 1..=4 {
        let r = report(k);
        let swaps = r["label_check"]["suspected_swaps"].as_array().unwrap().clone();
        eprintln!("p{k}: {} suspected swap(s)", swaps.len());
        for s in &swaps {
            eprintln!(
                "  {} {} {:?}: RMS {:.1} -> {:.1} mm vs {}",
                s["kind"],
                s["group"],
                s["relabel"],
                s["rms_before_mm"].as_f64().unwrap(),
                s["rms_after_mm"].as_f64().unwrap(),
                s["reference"]
            );
            for e in s["evidence"].as_array().unwrap() {
                eprintln!(
                    "    {}-{}: reference {} mm, recorded {} mm, relabelled {} mm",
                    e["a"], e["b"], e["reference_mm"], e["before_mm"], e["after_mm"]
                );
            }
        }
        if k == 2 {
            assert_eq!(swaps.len(), 1, "{swaps:?}");
            let s = &swaps[0];
            assert_eq!((s["kind"].as_str(), s["group"].as_str()), (Some("whole trial"), Some("humerus_l")));
            let mut moves: Vec<(String, String)> = serde_json::from_value(s["relabel"].clone()).unwrap();
            moves.sort();
            let want: Vec<(String, String)> = [("LAI", "LPI"), ("LAS", "LPS"), ("LPI", "LAI"), ("LPS", "LAS")]
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect();
            assert_eq!(moves, want);
            assert!(!s["evidence"].as_array().unwrap().is_empty());
            assert_eq!(r["label_check"]["fixed"], false);
        } else {
            assert!(swaps.is_empty(), "p{k}: {swaps:?}");
        }
    }
    for g in report(1)["label_check"]["groups"].as_array().unwrap() {
        eprintln!(
            "group {}: {} trials, ambiguous relabellings {}, notes {}",
            g["group"], g["trials"], g["ambiguous"], g["notes"]
        );
    }

    // Fixed: the relabelled trial's distances match the consensus of the other three.
    let raw2 = matrix(&dir.join("derived/F01/ingest/p2.markers.parquet"), &LEFT);
    std::fs::write(dir.join("pipeline.toml"), toml.replace("fix_label_swaps = false", "fix_label_swaps = true"))
        .unwrap();
    let o = pipeline(&dir, &["run", "--quiet", "--stage", "preprocess"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(report(2)["label_check"]["fixed"], true);
    assert_eq!(report(1)["label_check"]["fixed"], false);
    let out = |k: usize| dir.join(format!("derived/F01/preprocess/p{k}.parquet"));
    let fixed2 = matrix(&out(2), &LEFT);
    let others: Vec<Vec<f64>> = [1, 3, 4].iter().map(|&k| matrix(&out(k), &LEFT)).collect();
    let cons: Vec<f64> = (0..raw2.len()).map(|p| median(others.iter().map(|m| m[p]).collect())).collect();
    let (mut worst_before, mut worst_after) = (0.0f64, 0.0f64);
    for (p, name) in pair_names(&LEFT).iter().enumerate() {
        eprintln!("  {name}: others {:.1} mm, p2 recorded {:.1} mm, p2 fixed {:.1} mm", cons[p], raw2[p], fixed2[p]);
        worst_before = worst_before.max((raw2[p] - cons[p]).abs());
        worst_after = worst_after.max((fixed2[p] - cons[p]).abs());
    }
    eprintln!("p2 vs the other trials: worst pair {worst_before:.1} mm as recorded, {worst_after:.1} mm fixed");
    assert!(worst_before > 10.0 && worst_after < 4.0, "{worst_before} -> {worst_after}");
    // The right side was untouched.
    let r_raw = matrix(&dir.join("derived/F01/ingest/p2.markers.parquet"), &RIGHT);
    let r_out = matrix(&out(2), &RIGHT);
    assert!(r_raw.iter().zip(&r_out).all(|(a, b)| (a - b).abs() < 2.0));
    let prov = read_timeseries(&out(2)).unwrap().provenance;
    assert!(prov.iter().any(|p| p.contains("label swap") && p.contains("relabelled")), "{prov:?}");
}
