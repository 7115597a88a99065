//! Shared test helpers: a scratch folder with a generated sample project, and the binary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The shared data and corpora beside the checkout (not shipped with the repository):
/// PROPEL_SHARED when set, else ../shared.
pub fn shared_dir() -> PathBuf {
    match std::env::var_os("PROPEL_SHARED") {
        Some(d) => PathBuf::from(d),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared"),
    }
}

/// `shared_dir()/rel` when it exists. When it does not, the test that needs it is skipped
/// (None, saying so on stderr), except under CI (`CI=true`, as .ci/run and CI services set it),
/// where the test fails: a CI run without ../shared must not pass by skipping.
pub fn shared_or_skip(rel: &str) -> Option<PathBuf> {
    let p = shared_dir().join(rel);
    if p.exists() {
        return Some(p);
    }
    let ci = std::env::var("CI").is_ok_and(|v| v.eq_ignore_ascii_case("true") || v == "1");
    assert!(
        !ci,
        "{} not found, and CI is set: this test needs ../shared beside the checkout (or PROPEL_SHARED)",
        p.display()
    );
    eprintln!("skipped: {} not found (the shared data are not shipped with the repository)", p.display());
    None
}

/// A fresh empty folder under the target dir (kept on failure for inspection).
pub fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A scratch project with the generated sample (small) and its pipeline.toml.
pub fn sample_project(name: &str) -> PathBuf {
    let d = scratch(name);
    propel::synth::write_sample(&d, &propel::synth::SampleOptions::small()).expect("sample generation");
    d
}

pub fn pipeline(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pipeline")).current_dir(dir).args(args).output().expect("run pipeline")
}

pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// All files under `dir`, relative, sorted, except manifests.
pub fn data_files(dir: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.file_name().unwrap() != "manifest.json" {
                out.push(p.strip_prefix(root).unwrap().to_path_buf());
            }
        }
    }
    let mut v = Vec::new();
    if dir.exists() {
        walk(dir, dir, &mut v);
    }
    v.sort();
    v
}

/// A Python interpreter that imports each `(module, pip requirement)` of `modules`:
/// PROPEL_PYTHON when set (.ci/run points it at a venv with every test package), else
/// target/pyenv, created and pip-installed here when a module is missing.
pub fn python_with(modules: &[(&str, &str)]) -> PathBuf {
    if let Some(p) = std::env::var_os("PROPEL_PYTHON") {
        return PathBuf::from(p);
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/pyenv");
    let py = venv.join("bin/python");
    if !py.exists() {
        let st = Command::new("python3").args(["-m", "venv"]).arg(&venv).status().expect("python3 -m venv");
        assert!(st.success(), "cannot create {}", venv.display());
    }
    for (module, req) in modules {
        let ok = Command::new(&py).args(["-c", &format!("import {module}")]).status().is_ok_and(|s| s.success());
        if !ok {
            let st = Command::new(venv.join("bin/pip")).args(["install", "--quiet", req]).status().expect("pip");
            assert!(st.success(), "pip install {req} failed");
        }
    }
    py
}

/// The JSON-schema index (dist/jsonschema/index.js) of the npm package @foxglove/schemas:
/// PROPEL_FOXGLOVE_SCHEMAS when set (.ci/run), else target/node, npm-installed here when missing.
pub fn foxglove_schemas() -> PathBuf {
    if let Some(p) = std::env::var_os("PROPEL_FOXGLOVE_SCHEMAS") {
        return PathBuf::from(p);
    }
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/node");
    let index = dir.join("node_modules/@foxglove/schemas/dist/jsonschema/index.js");
    if !index.exists() {
        std::fs::create_dir_all(&dir).unwrap();
        let st = Command::new("npm")
            .current_dir(&dir)
            .args(["install", "--no-audit", "--no-fund", "@foxglove/schemas@2.1.0"])
            .status()
            .expect("npm");
        assert!(st.success(), "npm install @foxglove/schemas failed");
    }
    index
}
