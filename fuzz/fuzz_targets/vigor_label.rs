//! VIGOR label lines and file names: any bytes give a sample or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rewag_data::vigor::{parse_label, parse_panorama_name, parse_satellite_name};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    for (n, line) in text.lines().enumerate() {
        let _ = parse_label("Chicago", line, 0.111262, Path::new("fuzz.txt"), n + 1);
        let _ = parse_panorama_name(line);
        let _ = parse_satellite_name(line);
    }
});
