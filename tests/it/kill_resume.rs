//! Kill `pipeline run` at random points (SIGKILL), rerun, and get outputs identical to
//! an uninterrupted run: outputs are committed by rename and the manifest last.

use crate::util::{data_files, pipeline, sample_project};
use rand::{RngExt, SeedableRng};
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn killed_runs_resume_to_identical_outputs() {
    let reference = sample_project("kill-ref");
    let t = Instant::now();
    let o = pipeline(&reference, &["run", "--quiet"]);
    let full = t.elapsed();
    assert_eq!(o.status.code(), Some(0));
    let ref_files = data_files(&reference.join("derived"));
    assert!(ref_files.len() >= 6, "{ref_files:?}");

    let victim = sample_project("kill-victim");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20261214);
    let mut kills = 0;
    for i in 0..24 {
        // Cycle through: start from nothing, re-write everything, resume what is left.
        let args: &[&str] = match i % 3 {
            0 => {
                let _ = pipeline(&victim, &["clean", "--quiet"]);
                &["run", "--quiet", "--jobs", "2"]
            }
            1 => &["run", "--quiet", "--force", "--jobs", "2"],
            _ => &["run", "--quiet", "--jobs", "2"],
        };
        let delay = Duration::from_micros(rng.random_range(0..full.as_micros().max(1000) as u64));
        let mut child = Command::new(env!("CARGO_BIN_EXE_pipeline")).current_dir(&victim).args(args).spawn().unwrap();
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap();
            kills += 1;
        }
        child.wait().unwrap();
    }
    let o = pipeline(&victim, &["run", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let got = data_files(&victim.join("derived"));
    assert_eq!(got, ref_files, "same set of outputs, no leftover temporaries");
    for f in &ref_files {
        let a = std::fs::read(reference.join("derived").join(f)).unwrap();
        let b = std::fs::read(victim.join("derived").join(f)).unwrap();
        assert!(a == b, "{} differs after {kills} kills", f.display());
    }
    println!("{kills} runs killed mid-way; outputs identical to the uninterrupted run");
    assert!(kills >= 5, "only {kills} runs were killed before finishing: the test did not exercise resumption");
    let o = pipeline(&victim, &["run"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("everything is fresh"));
}
