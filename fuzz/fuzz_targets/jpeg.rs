//! The baseline JPEG decoder: any bytes give an image or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rewag_data::jpeg::{decode, Colour};

fuzz_target!(|data: &[u8]| {
    if let Ok(img) = decode(data, Colour::YCbCr) {
        assert_eq!(img.pixels.len(), img.width * img.height * img.components);
    }
});
