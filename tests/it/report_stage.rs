//! The report stage on the small generated sample: every figure is a well-formed SVG with drawn
//! data and a PNG of the right size, and the HTML page references only files that exist.

use crate::util::{pipeline, sample_project, text};

#[test]
fn report_figures_are_valid_and_the_html_references_existing_files() {
    let d = sample_project("report");
    let o = pipeline(&d, &["run", "--subject", "S01", "--stage", "report"]);
    assert!(o.status.success(), "{}", text(&o));
    let dir = d.join("reports/S01");
    let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
    assert!(!html.contains("http://") && !html.contains("https://") && !html.contains("<script"), "self-contained");
    let mut refs = Vec::new();
    for attr in ["src=\"", "href=\""] {
        for part in html.split(attr).skip(1) {
            refs.push(part.split('"').next().unwrap().to_string());
        }
    }
    assert!(refs.len() >= 6, "{refs:?}");
    for r in &refs {
        assert!(dir.join(r).is_file(), "index.html references {r}, which does not exist");
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    let joints =
        ["shoulder_elv_plane", "shoulder_elv", "shoulder_rot", "elbow_flex", "pro_sup", "wrist_flex", "wrist_dev"];
    let joint_figs: Vec<String> = joints.iter().map(|j| format!("joint_{j}")).collect();
    for f in ["lever_angle", "convergence", "tuning"].into_iter().chain(joint_figs.iter().map(String::as_str)) {
        assert!(md.contains(&format!("figures/{f}.svg")), "{md}");
        let svg = std::fs::read_to_string(dir.join(format!("figures/{f}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "{f}.svg");
        // Drawn data: polylines (lines) or circles (points) beyond the axes' own paths.
        let marks = svg.matches("<polyline").count() + svg.matches("<circle").count();
        assert!(marks >= 1, "{f}.svg has no data marks");
        let png = std::fs::read(dir.join(format!("figures/{f}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{f}.png");
        let w = u32::from_be_bytes([png[16], png[17], png[18], png[19]]);
        assert_eq!(w, 3 * 356, "{f}.png width");
        assert!(png.len() > 5000, "{f}.png is {} bytes", png.len());
    }
    // Rerunning with nothing changed redoes nothing.
    let o = pipeline(&d, &["run", "--subject", "S01", "--stage", "report"]);
    assert!(text(&o).contains("fresh"), "{}", text(&o));
}
