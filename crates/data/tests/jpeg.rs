//! `rewag_data::jpeg` against IJG libjpeg 9's decode of the same files
//! (the decoder GDAL uses; fixtures made by tools/fixtures/jpeg.py).

use rewag_data::jpeg::{decode, Colour, JpegError};

fn fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("tests/fixtures/jpeg/{name}"))
}

fn jpeg(name: &str) -> Vec<u8> {
    std::fs::read(fixture(&format!("{name}.jpg"))).unwrap()
}

/// libjpeg 9's decode of `<name>.jpg`, as interleaved samples.
fn libjpeg9(name: &str) -> (u32, u32, Vec<u8>) {
    let img = image::open(fixture(&format!("{name}.libjpeg9.png"))).unwrap();
    (img.width(), img.height(), img.into_bytes())
}

fn max_diff(a: &[u8], b: &[u8]) -> u8 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0)
}

#[test]
fn every_sampling_layout_matches_libjpeg9_within_two_levels() {
    for name in ["420", "422", "444", "420_restart", "gray"] {
        let img = decode(&jpeg(name), Colour::YCbCr).unwrap_or_else(|e| panic!("{name}: {e}"));
        let (w, h, reference) = libjpeg9(name);
        assert_eq!((img.width, img.height), (w as usize, h as usize), "{name}");
        assert_eq!(img.components, if name == "gray" { 1 } else { 3 }, "{name}");
        let d = max_diff(&img.pixels, &reference);
        assert!(d <= 2, "{name}: max difference {d} levels");
    }
}

#[test]
fn the_fixture_tells_libjpeg9_upsampling_from_the_triangle_filter() {
    // jpeg-decoder interpolates chroma as libjpeg-turbo does; on the colour
    // bars of the fixture that is visibly not libjpeg 9's result, so the
    // test above does check the upsampling.
    let data = jpeg("420");
    let mut other = jpeg_decoder::Decoder::new(&data[..]);
    let pixels = other.decode().unwrap();
    let (_, _, reference) = libjpeg9("420");
    assert!(max_diff(&pixels, &reference) > 4);
}

#[test]
fn progressive_jpeg_is_unsupported_not_misread() {
    let err = decode(&jpeg("progressive"), Colour::YCbCr).unwrap_err();
    assert!(matches!(err, JpegError::Unsupported(_)), "{err}");
}

#[test]
fn truncated_or_damaged_streams_are_errors_not_panics() {
    let data = jpeg("420_restart");
    // Everything but the EOI marker is needed.
    for len in 0..data.len() - 2 {
        assert!(
            decode(&data[..len], Colour::YCbCr).is_err(),
            "a stream cut at byte {len} of {} decoded",
            data.len()
        );
    }
    // Flipped bytes: any result but a panic.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for _ in 0..2000 {
        let mut bad = data.clone();
        for _ in 0..3 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let i = (state % bad.len() as u64) as usize;
            bad[i] ^= (state >> 32) as u8 | 1;
        }
        let _ = decode(&bad, Colour::YCbCr);
    }
}
