//! KITTI oxts records and timestamps: any bytes give a value or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rewag_data::kitti::{parse_oxts, parse_timestamp};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(o) = parse_oxts(&text, Path::new("fuzz.txt")) {
        let _ = o.heading();
    }
    for (n, line) in text.lines().enumerate() {
        let _ = parse_timestamp(line, Path::new("timestamps.txt"), n + 1);
    }
});
