//! Bounded mutation test: thousands of truncated and bit-flipped copies of the
//! conformance files (and the real SmartWheel/lever files) go to every reader. No
//! reader may panic or hang, and none may allocate more than a bound proportional to
//! its input.

use crate::alloc_count::peak_during;
use propel::readers::{self, Format, ReadOptions};
use rand::{RngExt, SeedableRng};
use std::sync::mpsc;
use std::time::Duration;

/// Memory bound for one read of `n` input bytes.
fn bound(n: usize) -> usize {
    64 << 20 | (48 * n)
}

/// Small samples of the formats not in the conformance corpus, built here.
fn own_samples() -> Vec<(Format, String, Vec<u8>)> {
    let lever = "# sensor: Nitta IFS-67M25T50-140-ANA\n# rate_hz: 100\ntime[s],Fx[N],Fy[N],Fz[N],Mx[N*m],My[N*m],Mz[N*m],lever_angle[deg],sync[V]\n\
        0.00,1.0,2.0,3.0,0.1,0.2,0.3,-5.0,0\n0.01,1.5,2.5,3.5,0.1,0.2,0.3,-4.0,5\n0.02,2.0,3.0,4.0,0.1,0.2,0.3,-3.0,5\n";
    let mut sw = String::new();
    for i in 0..40 {
        let row: Vec<String> =
            (0..24).map(|c| if c < 2 { i.to_string() } else { format!("{}.5", c * i % 97) }).collect();
        sw.push_str(&row.join(","));
        sw.push_str("\r\n");
    }
    vec![
        (Format::LeverForceCsv, "lever.csv".into(), lever.as_bytes().to_vec()),
        (Format::SmartWheelCsv, "sw.csv".into(), sw.into_bytes()),
    ]
}

fn corpus() -> Vec<(Format, String, Vec<u8>)> {
    let dir = crate::conformance::corpus_dir();
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let mut out = own_samples();
    for e in doc["files"].as_array().unwrap() {
        let rel = e["file"].as_str().unwrap();
        let fmt = match e["format"].as_str().unwrap() {
            "c3d" => Format::C3d,
            "trc" => Format::Trc,
            "mot" | "sto" => Format::Mot,
            "motive_csv" => Format::MotiveCsv,
            _ => continue,
        };
        let bytes = std::fs::read(dir.join(rel)).unwrap();
        out.push((fmt, rel.to_string(), bytes));
    }
    if let Some(sw) = crate::util::shared_or_skip("data/fei-nta-propulsion/day2/trial-02/SW1-02.csv") {
        let b = std::fs::read(&sw).unwrap();
        out.push((Format::SmartWheelCsv, "SW1-02.csv".into(), b[..b.len().min(20000)].to_vec()));
    }
    out
}

fn mutate(rng: &mut rand_chacha::ChaCha8Rng, src: &[u8]) -> Vec<u8> {
    let mut b = src.to_vec();
    match rng.random_range(0..4) {
        0 => {
            let n = rng.random_range(0..=b.len());
            b.truncate(n);
        }
        1 => {
            for _ in 0..rng.random_range(1..16) {
                if b.is_empty() {
                    break;
                }
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
            }
        }
        2 => {
            // Headers and parameters are where the counts live: hit the first 2 KiB hard.
            for _ in 0..rng.random_range(1..8) {
                if b.is_empty() {
                    break;
                }
                let i = rng.random_range(0..b.len().min(2048));
                b[i] = rng.random::<u8>();
            }
        }
        _ => {
            let n = rng.random_range(0..=b.len());
            b.truncate(n);
            if !b.is_empty() {
                let i = rng.random_range(0..b.len());
                b[i] = 0xff;
            }
        }
    }
    b
}

#[test]
fn mutated_inputs_never_panic_hang_or_blow_up_memory() {
    let files = corpus();
    let per_file = 120;
    let (tx, rx) = mpsc::channel::<Result<(String, usize, usize), String>>();
    let worker = std::thread::spawn(move || {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (fmt, name, bytes) in &files {
            // Large files get fewer mutations to keep the test time bounded.
            let n = if bytes.len() > 400_000 { per_file / 6 } else { per_file };
            for k in 0..n {
                let m = mutate(&mut rng, bytes);
                let len = m.len();
                let r = std::panic::catch_unwind(|| {
                    peak_during(|| {
                        let _ = readers::read_bytes(&m, name, *fmt, &ReadOptions::default());
                    })
                    .1
                });
                match r {
                    Ok(peak) => {
                        if tx.send(Ok((format!("{name} #{k}"), len, peak))).is_err() {
                            return;
                        }
                    }
                    Err(_) => {
                        let _ = tx.send(Err(format!("{name} mutation #{k} ({len} bytes): reader panicked")));
                        return;
                    }
                }
            }
        }
    });
    let mut n = 0;
    let mut worst = (String::new(), 0usize, 0usize);
    loop {
        match rx.recv_timeout(Duration::from_secs(20)) {
            Ok(Ok((what, len, peak))) => {
                n += 1;
                assert!(peak <= bound(len), "{what}: {peak} bytes allocated for a {len}-byte input");
                if peak > worst.2 {
                    worst = (what, len, peak);
                }
            }
            Ok(Err(e)) => panic!("{e}"),
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
            Err(mpsc::RecvTimeoutError::Timeout) => panic!("a reader hung (> 20 s) after {n} mutations"),
        }
    }
    worker.join().unwrap();
    println!(
        "mutation test: {n} mutated inputs, no panic, no hang; peak {} bytes for {} ({} bytes)",
        worst.2, worst.0, worst.1
    );
    assert!(n >= 2000, "only {n} mutations ran");
}
