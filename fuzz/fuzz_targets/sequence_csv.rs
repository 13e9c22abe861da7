//! Image-sequence CSVs: any bytes give rows or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = rewag_data::sequence::parse(&text, Path::new("/fuzz/sequence.csv"));
});
