#![no_main]
//! Fuzz the motive reader: any bytes must give Ok or a ReadError, never a panic or hang.
use libfuzzer_sys::fuzz_target;
use propel::readers::{Format, ReadOptions, read_bytes};

fuzz_target!(|data: &[u8]| {
    let _ = read_bytes(data, "fuzz-input", Format::MotiveCsv, &ReadOptions::default());
});
