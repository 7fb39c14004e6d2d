//! GeoTIFF decoding: one grey band (uint8 or uint16) and its georeferencing (ModelTiepoint,
//! ModelPixelScale and the GeoKey directory's raster type).
//!
//! Georeferencing: with a tie point `(i, j) → (X, Y)` and pixel scale `(Sx, Sy)`, the
//! continuous pixel coordinates of a model point are `col = i + (X' − X) / Sx` and
//! `row = j + (Y − Y') / Sy` for `PixelIsArea` rasters (the tie point is a pixel corner);
//! for `PixelIsPoint` rasters the tie point is a pixel centre and half a pixel is added.

use std::io::Cursor;

use tiff::decoder::{Decoder, DecodingResult};
use tiff::tags::Tag;

use super::{Result, bad};

/// The pixels of a one-band image.
#[derive(Debug, Clone, PartialEq)]
pub enum GeoPixels {
    /// 8-bit grey, row-major.
    U8(Vec<u8>),
    /// 16-bit grey, row-major.
    U16(Vec<u16>),
}

/// The affine georeferencing of a north-up GeoTIFF.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoReference {
    /// Tie point raster coordinates `(i, j)`.
    pub tie_pixel: [f64; 2],
    /// Tie point model coordinates `(X, Y)` (lon/lat degrees for geographic rasters).
    pub tie_model: [f64; 2],
    /// Pixel size in model units `(Sx, Sy)`.
    pub pixel_scale: [f64; 2],
    /// `true` for `PixelIsPoint` (GTRasterTypeGeoKey = 2), `false` for `PixelIsArea`.
    pub pixel_is_point: bool,
    /// The EPSG code of the geographic (2048) or projected (3072) CRS, when given.
    pub epsg: Option<u16>,
}

impl GeoReference {
    /// Continuous pixel coordinates `(col, row)` of a model point (`(0, 0)` is the raster's
    /// top-left corner).
    pub fn pixel_from_model(&self, x: f64, y: f64) -> [f64; 2] {
        let half = if self.pixel_is_point { 0.5 } else { 0.0 };
        [
            self.tie_pixel[0] + (x - self.tie_model[0]) / self.pixel_scale[0] + half,
            self.tie_pixel[1] + (self.tie_model[1] - y) / self.pixel_scale[1] + half,
        ]
    }

    /// The model point at continuous pixel coordinates `(col, row)`.
    pub fn model_from_pixel(&self, col: f64, row: f64) -> [f64; 2] {
        let half = if self.pixel_is_point { 0.5 } else { 0.0 };
        [
            self.tie_model[0] + (col - half - self.tie_pixel[0]) * self.pixel_scale[0],
            self.tie_model[1] - (row - half - self.tie_pixel[1]) * self.pixel_scale[1],
        ]
    }
}

/// A decoded one-band GeoTIFF.
#[derive(Debug, Clone, PartialEq)]
pub struct GeoImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The pixels.
    pub pixels: GeoPixels,
    /// The georeferencing, when the file has tie point and pixel scale tags.
    pub georef: Option<GeoReference>,
}

impl GeoImage {
    /// Decodes TIFF bytes; `what` names the source in errors. Only one-band uint8/uint16
    /// images are accepted.
    pub fn decode(bytes: &[u8], what: &str) -> Result<GeoImage> {
        let err = |e: tiff::TiffError| bad(what, format!("not a readable TIFF: {e}"));
        let mut dec = Decoder::new(Cursor::new(bytes)).map_err(err)?;
        let (width, height) = dec.dimensions().map_err(err)?;
        let georef = read_georef(&mut dec);
        let pixels = match dec.read_image().map_err(err)? {
            DecodingResult::U8(v) => GeoPixels::U8(v),
            DecodingResult::U16(v) => GeoPixels::U16(v),
            _ => return Err(bad(what, "only uint8 and uint16 rasters are supported")),
        };
        let n = match &pixels {
            GeoPixels::U8(v) => v.len(),
            GeoPixels::U16(v) => v.len(),
        };
        if n != width as usize * height as usize {
            return Err(bad(
                what,
                format!(
                    "{n} samples for {width}×{height} pixels: only one-band images are supported"
                ),
            ));
        }
        Ok(GeoImage {
            width,
            height,
            pixels,
            georef,
        })
    }

    /// The pixels as 8-bit grey, linearly stretched between the 1st and 99th percentile
    /// (uint16 imagery) or as they are (uint8).
    pub fn to_grey8(&self) -> Vec<u8> {
        match &self.pixels {
            GeoPixels::U8(v) => v.clone(),
            GeoPixels::U16(v) => {
                let mut sorted = v.clone();
                sorted.sort_unstable();
                let lo = sorted[sorted.len() / 100] as f64;
                let hi = (sorted[sorted.len() * 99 / 100] as f64).max(lo + 1.0);
                v.iter()
                    .map(|&p| ((p as f64 - lo) / (hi - lo) * 255.0).clamp(0.0, 255.0) as u8)
                    .collect()
            }
        }
    }
}

fn read_georef<R: std::io::Read + std::io::Seek>(dec: &mut Decoder<R>) -> Option<GeoReference> {
    let tie = dec.get_tag_f64_vec(Tag::ModelTiepointTag).ok()?;
    let scale = dec.get_tag_f64_vec(Tag::ModelPixelScaleTag).ok()?;
    if tie.len() < 6 || scale.len() < 2 || !(scale[0] > 0.0 && scale[1] > 0.0) {
        return None;
    }
    let mut pixel_is_point = false;
    let mut epsg = None;
    if let Ok(keys) = dec.get_tag_u16_vec(Tag::GeoKeyDirectoryTag) {
        // Header of 4 shorts, then (key, location, count, value) entries.
        for entry in keys.get(4..).unwrap_or(&[]).chunks_exact(4) {
            let (key, location, value) = (entry[0], entry[1], entry[3]);
            if location != 0 {
                continue;
            }
            match key {
                1025 => pixel_is_point = value == 2,
                2048 | 3072 if value != 32767 => epsg = Some(value),
                _ => {}
            }
        }
    }
    Some(GeoReference {
        tie_pixel: [tie[0], tie[1]],
        tie_model: [tie[3], tie[4]],
        pixel_scale: [scale[0], scale[1]],
        pixel_is_point,
        epsg,
    })
}
