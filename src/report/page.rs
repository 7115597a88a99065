//! Report pages: one [`Page`] rendered as Markdown (`report.md`) and as a self-contained HTML page
//! (`index.html`: inline style, no scripts, no network; figures and files by relative path, so the
//! folder opens from disk and can be moved as a whole).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A figure on the page: its SVG (the PNG beside it has the same stem) and caption.
#[derive(Debug, Clone)]
pub struct Figure {
    pub svg: PathBuf,
    pub caption: String,
}

impl Figure {
    /// The figure with its caption naming the series left out for having no finite value
    /// (`dropped`, from `drop_empty_series`); unchanged when none was.
    pub fn noting_dropped(mut self, dropped: &[String]) -> Figure {
        if !dropped.is_empty() {
            let names: Vec<String> = dropped
                .iter()
                .map(|l| if l.is_empty() { "an unlabelled series".to_string() } else { format!("\"{l}\"") })
                .collect();
            self.caption = format!("{} Not drawn, no finite values: {}.", self.caption.trim_end(), names.join(", "));
        }
        self
    }
}

/// A small table shown on the page (already formatted cells).
#[derive(Debug, Clone, Default)]
pub struct TextTable {
    pub caption: String,
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
    /// A note printed under the table.
    pub note: String,
}

/// A report page.
#[derive(Debug, Clone, Default)]
pub struct Page {
    pub title: String,
    /// Key numbers, one bullet each.
    pub facts: Vec<String>,
    pub tables: Vec<TextTable>,
    pub figures: Vec<Figure>,
    /// Files offered for download (tables, exports), by path.
    pub files: Vec<PathBuf>,
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// `p` relative to `dir` (or to its parent, as `../…`, for a sibling folder's file), with forward
/// slashes; otherwise `p` as given.
pub fn relative(dir: &Path, p: &Path) -> String {
    let r = match (p.strip_prefix(dir), dir.parent().map(|up| p.strip_prefix(up))) {
        (Ok(r), _) => r.to_path_buf(),
        (Err(_), Some(Ok(r))) => Path::new("..").join(r),
        _ => p.to_path_buf(),
    };
    r.to_string_lossy().replace('\\', "/")
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|")
}

impl Page {
    /// The page as Markdown, paths relative to `dir` (the page's folder).
    pub fn markdown(&self, dir: &Path) -> String {
        let mut md = format!("# {}\n\n", self.title);
        for f in &self.facts {
            let _ = writeln!(md, "- {f}");
        }
        md.push('\n');
        for t in &self.tables {
            let _ = writeln!(md, "### {}\n", t.caption);
            let _ = writeln!(md, "| {} |", t.header.iter().map(|h| md_cell(h)).collect::<Vec<_>>().join(" | "));
            let _ = writeln!(md, "|{}|", vec!["---"; t.header.len()].join("|"));
            for r in &t.rows {
                let _ = writeln!(md, "| {} |", r.iter().map(|c| md_cell(c)).collect::<Vec<_>>().join(" | "));
            }
            if !t.note.is_empty() {
                let _ = writeln!(md, "\n{}", t.note);
            }
            md.push('\n');
        }
        for f in &self.figures {
            let _ = writeln!(md, "![{0}]({1})\n\n*{0}*\n", f.caption, relative(dir, &f.svg));
        }
        if !self.files.is_empty() {
            md.push_str("## Files\n\n");
            for p in &self.files {
                let r = relative(dir, p);
                let _ = writeln!(md, "- [{r}]({r})");
            }
        }
        md
    }

    /// The page as a self-contained HTML document, paths relative to `dir`.
    pub fn html(&self, dir: &Path) -> String {
        let mut h = format!(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{0}</title>\n<style>\
             body{{font-family:sans-serif;max-width:62em;margin:2em auto;padding:0 1em;color:#111;}}\
             figure{{margin:1.5em 0;}}img{{max-width:100%;border:1px solid #ddd;}}\
             figcaption{{font-size:0.9em;color:#333;}}table{{border-collapse:collapse;margin:0.5em 0;}}\
             td,th{{border:1px solid #bbb;padding:0.2em 0.5em;text-align:right;}}\
             td:first-child,th:first-child{{text-align:left;}}caption{{text-align:left;font-weight:bold;}}\
             .note{{font-size:0.85em;color:#444;max-width:55em;}}</style></head><body>\n<h1>{0}</h1>\n<ul>\n",
            esc(&self.title)
        );
        for f in &self.facts {
            let _ = writeln!(h, "<li>{}</li>", esc(f));
        }
        h.push_str("</ul>\n");
        for t in &self.tables {
            let _ = writeln!(h, "<table><caption>{}</caption>\n<tr>", esc(&t.caption));
            for c in &t.header {
                let _ = write!(h, "<th>{}</th>", esc(c));
            }
            h.push_str("</tr>\n");
            for r in &t.rows {
                h.push_str("<tr>");
                for c in r {
                    let _ = write!(h, "<td>{}</td>", esc(c));
                }
                h.push_str("</tr>\n");
            }
            h.push_str("</table>\n");
            if !t.note.is_empty() {
                let _ = writeln!(h, "<p class=\"note\">{}</p>", esc(&t.note));
            }
        }
        for f in &self.figures {
            let _ = writeln!(
                h,
                "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
                esc(&relative(dir, &f.svg)),
                esc(&f.caption),
                esc(&f.caption)
            );
        }
        if !self.files.is_empty() {
            h.push_str("<h2>Files</h2>\n<ul>\n");
            for p in &self.files {
                let _ = writeln!(h, "<li><a href=\"{0}\">{0}</a></li>", esc(&relative(dir, p)));
            }
            h.push_str("</ul>\n");
        }
        h.push_str("</body></html>\n");
        h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The caption names what was left out of a figure, quoted; an unlabelled series by that.
    #[test]
    fn captions_name_the_dropped_series() {
        let f = Figure { svg: PathBuf::from("f.svg"), caption: "Lever angle. ".into() };
        assert_eq!(f.clone().noting_dropped(&[]).caption, "Lever angle. ");
        let g = f.noting_dropped(&["simulated".into(), String::new()]);
        assert_eq!(g.caption, "Lever angle. Not drawn, no finite values: \"simulated\", an unlabelled series.");
    }

    #[test]
    fn pages_escape_text_and_use_relative_paths() {
        let dir = Path::new("/r/S01");
        let p = Page {
            title: "S01 <lever>".into(),
            facts: vec!["I = 3 J/m & more".into()],
            tables: vec![TextTable {
                caption: "Cycle".into(),
                header: vec!["metric".into(), "value".into()],
                rows: vec![vec!["a|b".into(), "0.9".into()]],
                note: String::new(),
            }],
            figures: vec![Figure { svg: dir.join("figures/x.svg"), caption: "X \"q\"".into() }],
            files: vec![dir.join("tables/t.csv"), Path::new("/r/S02/index.html").into()],
        };
        let h = p.html(dir);
        assert!(h.contains("<title>S01 &lt;lever&gt;</title>") && h.contains("I = 3 J/m &amp; more"), "{h}");
        assert!(h.contains("src=\"figures/x.svg\" alt=\"X &quot;q&quot;\"") && h.contains("href=\"tables/t.csv\""));
        assert!(h.contains("href=\"../S02/index.html\""), "{h}");
        assert!(!h.contains("http") && !h.contains("<script"));
        let m = p.markdown(dir);
        assert!(m.contains("![X \"q\"](figures/x.svg)") && m.contains("| a\\|b | 0.9 |"), "{m}");
    }
}
