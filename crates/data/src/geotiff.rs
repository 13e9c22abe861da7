//! GeoTIFF orthophotos in pure Rust: strip and tiled layouts, uncompressed,
//! deflate and LZW (via the `tiff` crate) and JPEG (via [`crate::jpeg`]), georeferenced by
//! ModelTiepoint + ModelPixelScale and the GeoKey directory's EPSG code.

use crate::error::DataError;
use crate::jpeg;
use crate::projection::Crs;
use std::path::{Path, PathBuf};
use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::Tag;

/// A decoded GeoTIFF (first image, full resolution) and its georeferencing.
#[derive(Debug, Clone)]
pub struct GeoTiff {
    pub path: PathBuf,
    pub width: usize,
    pub height: usize,
    /// Interleaved samples, `bands` per pixel, 8-bit.
    pub samples: Vec<u8>,
    pub bands: usize,
    pub crs: Crs,
    /// CRS coordinates of the raster's outer top-left corner.
    pub origin: (f64, f64),
    /// CRS units per pixel (x, y), both positive (y grows downwards in rows).
    pub pixel_size: (f64, f64),
}

const GEO_KEY_MODEL_TYPE: u16 = 1024;
const GEO_KEY_RASTER_TYPE: u16 = 1025;
const GEO_KEY_GEOGRAPHIC_TYPE: u16 = 2048;
const GEO_KEY_PROJECTED_TYPE: u16 = 3072;

impl GeoTiff {
    pub fn open(path: &Path) -> Result<Self, DataError> {
        let err = |why: String| DataError::file(path, why);
        let file = std::fs::File::open(path).map_err(DataError::io(path))?;
        let mut dec = Decoder::new(std::io::BufReader::new(file))
            .map_err(|e| err(format!("not a readable TIFF: {e}")))?;
        let (w, h) = dec.dimensions().map_err(|e| err(e.to_string()))?;
        let colour = dec.colortype().map_err(|e| err(e.to_string()))?;
        let bands = match colour {
            tiff::ColorType::Gray(8) => 1,
            tiff::ColorType::RGB(8) | tiff::ColorType::YCbCr(8) => 3,
            tiff::ColorType::RGBA(8) => 4,
            tiff::ColorType::Multiband {
                bit_depth: 8,
                num_samples,
            } => usize::from(num_samples),
            other => {
                return Err(err(format!(
                    "unsupported pixel type {other:?} (8-bit gray, RGB, RGBA or multiband are)"
                )))
            }
        };
        let tag_f64 = |dec: &mut Decoder<_>, tag: Tag, what: &str| -> Result<Vec<f64>, DataError> {
            match dec.find_tag(tag).map_err(|e| err(format!("{what}: {e}")))? {
                Some(v) => v.into_f64_vec().map_err(|e| err(format!("{what}: {e}"))),
                None => Err(err(format!("no {what} tag: not a georeferenced GeoTIFF"))),
            }
        };
        let scale = tag_f64(&mut dec, Tag::ModelPixelScaleTag, "ModelPixelScale")?;
        let tie = tag_f64(&mut dec, Tag::ModelTiepointTag, "ModelTiepoint")?;
        if scale.len() < 2 || tie.len() < 6 {
            return Err(err("ModelPixelScale or ModelTiepoint is too short".into()));
        }
        let keys: Vec<u16> = match dec
            .find_tag(Tag::GeoKeyDirectoryTag)
            .map_err(|e| err(e.to_string()))?
        {
            Some(v) => v
                .into_u16_vec()
                .map_err(|e| err(format!("GeoKeyDirectory: {e}")))?,
            None => return Err(err("no GeoKeyDirectory tag: not a GeoTIFF".into())),
        };
        let key = |id: u16| {
            keys.get(4..)
                .unwrap_or(&[])
                .chunks_exact(4)
                .find(|k| k[0] == id && k[1] == 0)
                .map(|k| k[3])
        };
        let code = match key(GEO_KEY_MODEL_TYPE) {
            Some(2) => key(GEO_KEY_GEOGRAPHIC_TYPE).unwrap_or(4326),
            _ => key(GEO_KEY_PROJECTED_TYPE)
                .ok_or_else(|| err("the GeoKey directory names no projected CRS".into()))?,
        };
        let crs = Crs::from_epsg(u32::from(code)).ok_or_else(|| {
            err(format!(
                "EPSG:{code} is not supported (3857, 4326 and UTM 326xx/327xx are)"
            ))
        })?;
        // PixelIsPoint ties the point to a pixel centre; PixelIsArea to its corner.
        let half = if key(GEO_KEY_RASTER_TYPE) == Some(2) {
            0.5
        } else {
            0.0
        };
        let pixel_size = (scale[0], scale[1]);
        let origin = (
            tie[3] - (tie[0] + half) * pixel_size.0,
            tie[4] + (tie[1] + half) * pixel_size.1,
        );
        let compression = dec
            .find_tag_unsigned::<u16>(Tag::Compression)
            .map_err(|e| err(e.to_string()))?
            .unwrap_or(1);
        let samples = if compression == 7 && bands == 3 {
            // JPEG: decoded here as GDAL's libjpeg 9 decodes it (see
            // `jpeg`); the `tiff` crate's decoder returns raw YCbCr.
            let colour = if matches!(colour, tiff::ColorType::YCbCr(_)) {
                jpeg::Colour::YCbCr
            } else {
                jpeg::Colour::AsStored
            };
            read_jpeg_chunks(&mut dec, (w as usize, h as usize), colour).map_err(err)?
        } else {
            match dec
                .read_image()
                .map_err(|e| err(format!("decoding the image failed: {e}")))?
            {
                DecodingResult::U8(v) => v,
                _ => return Err(err("only 8-bit samples are supported".into())),
            }
        };
        let (width, height) = (w as usize, h as usize);
        if samples.len() != width * height * bands {
            return Err(err(format!(
                "decoded {} samples, expected {}",
                samples.len(),
                width * height * bands
            )));
        }
        Ok(Self {
            path: path.to_path_buf(),
            width,
            height,
            samples,
            bands,
            crs,
            origin,
            pixel_size,
        })
    }

    /// CRS coordinates of the outer corners: (top-left, bottom-right).
    pub fn corners(&self) -> ((f64, f64), (f64, f64)) {
        let (x0, y0) = self.origin;
        (
            (x0, y0),
            (
                x0 + self.width as f64 * self.pixel_size.0,
                y0 - self.height as f64 * self.pixel_size.1,
            ),
        )
    }

    /// Fractional pixel (column, row) of CRS coordinates, pixel centres at integers.
    pub fn pixel_of(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x - self.origin.0) / self.pixel_size.0 - 0.5,
            (self.origin.1 - y) / self.pixel_size.1 - 0.5,
        )
    }

    /// RGB of pixel (col, row) (gray is repeated; extra bands are ignored).
    pub fn rgb(&self, col: usize, row: usize) -> [u8; 3] {
        let i = (row * self.width + col) * self.bands;
        if self.bands >= 3 {
            [self.samples[i], self.samples[i + 1], self.samples[i + 2]]
        } else {
            [self.samples[i]; 3]
        }
    }

    /// Bilinear RGB at fractional pixel coordinates (clamped at the edges).
    pub fn sample(&self, col: f64, row: f64) -> [u8; 3] {
        let (w, h) = (self.width as i64, self.height as i64);
        let fetch = |c: i64, r: i64| {
            Ok::<_, std::convert::Infallible>(
                self.rgb(c.clamp(0, w - 1) as usize, r.clamp(0, h - 1) as usize),
            )
        };
        match crate::crop::bilinear_with(col, row, fetch) {
            Ok(rgb) => rgb,
            Err(never) => match never {},
        }
    }
}

/// Decodes every JPEG tile or strip of the current image into RGB.
fn read_jpeg_chunks<R: std::io::Read + std::io::Seek>(
    dec: &mut Decoder<R>,
    (width, height): (usize, usize),
    colour: jpeg::Colour,
) -> Result<Vec<u8>, String> {
    let tag_vec = |dec: &mut Decoder<R>, tag: Tag| -> Result<Option<Vec<u64>>, String> {
        dec.find_tag_unsigned_vec::<u64>(tag)
            .map_err(|e| format!("{tag:?}: {e}"))
    };
    let tiled = tag_vec(dec, Tag::TileOffsets)?.is_some();
    let (offsets, counts, cw, ch) = if tiled {
        let cw = dec
            .find_tag_unsigned::<u32>(Tag::TileWidth)
            .map_err(|e| e.to_string())?
            .ok_or("no TileWidth")? as usize;
        let chh = dec
            .find_tag_unsigned::<u32>(Tag::TileLength)
            .map_err(|e| e.to_string())?
            .ok_or("no TileLength")? as usize;
        (
            tag_vec(dec, Tag::TileOffsets)?.unwrap_or_default(),
            tag_vec(dec, Tag::TileByteCounts)?.ok_or("no TileByteCounts")?,
            cw,
            chh,
        )
    } else {
        let rows = dec
            .find_tag_unsigned::<u32>(Tag::RowsPerStrip)
            .map_err(|e| e.to_string())?
            .map_or(height, |r| r as usize);
        (
            tag_vec(dec, Tag::StripOffsets)?.ok_or("no StripOffsets")?,
            tag_vec(dec, Tag::StripByteCounts)?.ok_or("no StripByteCounts")?,
            width,
            rows.min(height),
        )
    };
    let tables = match dec.find_tag(Tag::JPEGTables).map_err(|e| e.to_string())? {
        Some(v) => v.into_u8_vec().map_err(|e| format!("JPEGTables: {e}"))?,
        None => Vec::new(),
    };
    let across = width.div_ceil(cw);
    if offsets.len() != counts.len() || offsets.len() < across * height.div_ceil(ch) {
        return Err(format!(
            "{} chunk offsets and {} byte counts for a {width}×{height} image",
            offsets.len(),
            counts.len()
        ));
    }
    let mut out = vec![0u8; width * height * 3];
    for (k, (&off, &len)) in offsets
        .iter()
        .zip(&counts)
        .enumerate()
        .take(across * height.div_ceil(ch))
    {
        let reader = dec.inner();
        let mut chunk = vec![0u8; len as usize];
        reader
            .seek(std::io::SeekFrom::Start(off))
            .map_err(|e| format!("chunk {k}: {e}"))?;
        reader
            .read_exact(&mut chunk)
            .map_err(|e| format!("chunk {k} (offset {off}, {len} bytes): {e}"))?;
        // The shared tables (less their EOI) come before the chunk (less its SOI).
        let stream = if tables.len() > 4 && chunk.len() > 2 {
            [&tables[..tables.len() - 2], &chunk[2..]].concat()
        } else {
            chunk
        };
        let (pixels, tw, th) =
            decode_chunk(&stream, colour).map_err(|e| format!("JPEG chunk {k}: {e}"))?;
        let (x0, y0) = ((k % across) * cw, (k / across) * ch);
        for r in 0..th.min(height.saturating_sub(y0)) {
            let n = tw.min(width.saturating_sub(x0)) * 3;
            let dst = ((y0 + r) * width + x0) * 3;
            out[dst..dst + n].copy_from_slice(&pixels[r * tw * 3..r * tw * 3 + n]);
        }
    }
    Ok(out)
}

/// One JPEG chunk as RGB: baseline streams by [`jpeg::decode`] (GDAL's
/// upsampling), anything it does not cover by the `jpeg-decoder` crate.
fn decode_chunk(stream: &[u8], colour: jpeg::Colour) -> Result<(Vec<u8>, usize, usize), String> {
    match jpeg::decode(stream, colour) {
        Ok(img) if img.components == 3 => return Ok((img.pixels, img.width, img.height)),
        Ok(img) => return Err(format!("{} components, expected 3", img.components)),
        Err(jpeg::JpegError::Unsupported(_)) => {}
        Err(e) => return Err(e.to_string()),
    }
    let mut jd = jpeg_decoder::Decoder::new(std::io::Cursor::new(stream));
    jd.set_color_transform(match colour {
        jpeg::Colour::YCbCr => jpeg_decoder::ColorTransform::YCbCr,
        jpeg::Colour::AsStored => jpeg_decoder::ColorTransform::None,
    });
    let pixels = jd.decode().map_err(|e| e.to_string())?;
    let info = jd.info().ok_or("no header")?;
    let (tw, th) = (usize::from(info.width), usize::from(info.height));
    if pixels.len() != tw * th * 3 {
        return Err(format!("{} bytes for {tw}×{th} RGB", pixels.len()));
    }
    Ok((pixels, tw, th))
}
