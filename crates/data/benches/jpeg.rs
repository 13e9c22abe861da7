//! JPEG decoding of real GeoTIFF tiles: the four 512 × 512 YCbCr 4:2:0
//! tiles of `../shared/data/geotiff/cogeo.tif`, by `rewag_data::jpeg`
//! (libjpeg 9's upsampling, GDAL's pixels) and, as the reference in the same
//! process, by the `jpeg-decoder` crate (triangle-filter upsampling); and
//! the whole `GeoTiff::open` of the file.

use criterion::{criterion_group, criterion_main, Criterion};
use rewag_data::geotiff::GeoTiff;
use rewag_data::jpeg::{decode, Colour};
use std::hint::black_box;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;
use tiff::decoder::Decoder;
use tiff::tags::Tag;

fn cogeo() -> PathBuf {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/geotiff/cogeo.tif");
    assert!(p.exists(), "benchmark input missing: {}", p.display());
    p
}

/// Each tile as a self-contained JPEG stream (shared tables + tile).
fn tile_streams() -> Vec<Vec<u8>> {
    let mut dec = Decoder::new(std::fs::File::open(cogeo()).unwrap()).unwrap();
    let offsets = dec
        .find_tag_unsigned_vec::<u64>(Tag::TileOffsets)
        .unwrap()
        .unwrap();
    let counts = dec
        .find_tag_unsigned_vec::<u64>(Tag::TileByteCounts)
        .unwrap()
        .unwrap();
    let tables = dec
        .find_tag(Tag::JPEGTables)
        .unwrap()
        .unwrap()
        .into_u8_vec()
        .unwrap();
    let file = dec.inner();
    offsets
        .iter()
        .zip(&counts)
        .map(|(&off, &len)| {
            let mut chunk = vec![0u8; len as usize];
            file.seek(SeekFrom::Start(off)).unwrap();
            file.read_exact(&mut chunk).unwrap();
            [&tables[..tables.len() - 2], &chunk[2..]].concat()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let streams = tile_streams();
    let mut g = c.benchmark_group("jpeg");
    g.bench_function("cogeo-4-tiles/rewag", |b| {
        b.iter(|| {
            for s in &streams {
                black_box(decode(s, Colour::YCbCr).unwrap());
            }
        })
    });
    g.bench_function("cogeo-4-tiles/reference-jpeg-decoder", |b| {
        b.iter(|| {
            for s in &streams {
                let mut d = jpeg_decoder::Decoder::new(&s[..]);
                d.set_color_transform(jpeg_decoder::ColorTransform::YCbCr);
                black_box(d.decode().unwrap());
            }
        })
    });
    g.bench_function("cogeo-open", |b| {
        b.iter(|| black_box(GeoTiff::open(&cogeo()).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
