//! Image helpers shared by the backends: decoding (JPEG as libjpeg-turbo decodes it), bilinear resizing, letterboxing and
//! conversion to planar float tensors.

use std::path::Path;

use image::RgbImage;

use crate::error::{ModelError, Result};

/// Reads and decodes an image file (PNG, JPEG) to 8-bit RGB.
pub fn load_image(path: &Path) -> Result<RgbImage> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::ImageDecode {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    decode_image(&bytes, path)
}

/// Decodes an encoded image held in memory; `name` is used in errors. JPEGs go through
/// libjpeg-turbo's decoder ([`decode_jpeg`]), so the pixels are the ones OpenCV and Pillow
/// give; other formats through the `image` crate.
pub fn decode_image(bytes: &[u8], name: &Path) -> Result<RgbImage> {
    if bytes.starts_with(&[0xff, 0xd8]) {
        return decode_jpeg(bytes, name);
    }
    let img = image::load_from_memory(bytes).map_err(|e| ModelError::ImageDecode {
        path: name.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(img.to_rgb8())
}

/// Decodes a JPEG to 8-bit RGB with libjpeg-turbo's decoder (through `mozjpeg`, whose
/// decoder is libjpeg-turbo's) at its defaults, the ones OpenCV's `imdecode` and Pillow use:
/// the accurate integer IDCT and "fancy" (triangle-filter) chroma upsampling. The `image`
/// crate's decoder rounds its chroma upsampling and colour conversion differently (pixels
/// up to 4 levels apart on 4:2:0 camera frames), which moves detector scores.
pub fn decode_jpeg(bytes: &[u8], name: &Path) -> Result<RgbImage> {
    let fail = |message: String| ModelError::ImageDecode {
        path: name.to_path_buf(),
        message,
    };
    // libjpeg reports fatal errors by unwinding; the closure keeps them inside.
    let decoded = std::panic::catch_unwind(|| -> std::io::Result<(usize, usize, Vec<u8>)> {
        let d = mozjpeg::Decompress::new_mem(bytes)?;
        let mut d = d.rgb()?;
        let (w, h) = (d.width(), d.height());
        let px: Vec<[u8; 3]> = d.read_scanlines()?;
        d.finish()?;
        Ok((w, h, px.concat()))
    });
    let (w, h, data) = match decoded {
        Ok(Ok(v)) => v,
        Ok(Err(e)) => return Err(fail(format!("JPEG: {e}"))),
        Err(p) => {
            let why = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "libjpeg failed".into());
            return Err(fail(format!("JPEG: {why}")));
        }
    };
    if data.len() != w * h * 3 {
        return Err(fail(format!(
            "JPEG: {w}x{h} image gave {} bytes of RGB (truncated data)",
            data.len()
        )));
    }
    RgbImage::from_raw(w as u32, h as u32, data)
        .ok_or_else(|| fail("JPEG: pixel buffer does not match the image size".into()))
}

/// Builds an RGB image from a raw interleaved buffer, checking its length.
pub fn rgb_from_raw(width: u32, height: u32, data: Vec<u8>) -> Result<RgbImage> {
    let want = width as usize * height as usize * 3;
    if data.len() != want {
        return Err(ModelError::BadImage {
            what: "raw RGB buffer".into(),
            message: format!(
                "{width}x{height} RGB needs {want} bytes, got {}",
                data.len()
            ),
        });
    }
    RgbImage::from_raw(width, height, data).ok_or_else(|| ModelError::BadImage {
        what: "raw RGB buffer".into(),
        message: "buffer does not match dimensions".into(),
    })
}

/// Rejects empty images (every backend needs at least one pixel).
pub fn check_nonempty(img: &RgbImage, what: &str) -> Result<()> {
    if img.width() == 0 || img.height() == 0 {
        return Err(ModelError::BadImage {
            what: what.into(),
            message: format!("image is {}x{}", img.width(), img.height()),
        });
    }
    Ok(())
}

/// Per-axis sample positions for bilinear resizing with half-pixel centres (as OpenCV's
/// `INTER_LINEAR`): for each destination index, (left source index, right index, weight of right).
fn axis_taps(src: u32, dst: u32) -> Vec<(usize, usize, f32)> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|d| {
            let f = ((d as f64 + 0.5) * scale - 0.5).max(0.0);
            let i0 = (f.floor() as usize).min(src as usize - 1);
            let i1 = (i0 + 1).min(src as usize - 1);
            (i0, i1, (f - i0 as f64) as f32)
        })
        .collect()
}

/// Bilinear resize (half-pixel centres, no antialiasing), rounding to u8.
pub fn resize_bilinear(img: &RgbImage, w: u32, h: u32) -> RgbImage {
    if img.width() == w && img.height() == h {
        return img.clone();
    }
    let xs = axis_taps(img.width(), w);
    let ys = axis_taps(img.height(), h);
    let src = img.as_raw();
    let stride = img.width() as usize * 3;
    let row_of = |sy: usize| &src[sy * stride..(sy + 1) * stride];
    let mut out = vec![0u8; w as usize * h as usize * 3];
    // The two source rows of the current output row, resized across; an output row whose
    // source rows the previous one used takes them over instead of resizing them again.
    let mut rows = [vec![0f32; w as usize * 3], vec![0f32; w as usize * 3]];
    let mut have = [usize::MAX; 2];
    for (y, &(y0, y1, wy)) in ys.iter().enumerate() {
        if have[0] != y0 && have[1] == y0 {
            rows.swap(0, 1);
            have.swap(0, 1);
        }
        for (k, sy) in [(0, y0), (1, y1)] {
            if have[k] != sy {
                resize_row(row_of(sy), &xs, &mut rows[k]);
                have[k] = sy;
            }
        }
        let o = &mut out[y * w as usize * 3..(y + 1) * w as usize * 3];
        for ((o, &r0), &r1) in o.iter_mut().zip(&rows[0]).zip(&rows[1]) {
            let v = r0 + (r1 - r0) * wy;
            // `v` lies in 0..=255 (a convex combination of bytes), so the float-to-int cast
            // (truncating, saturating at 255) is `floor(v + 0.5)` clamped to the byte range.
            *o = (v + 0.5) as u8;
        }
    }
    RgbImage::from_raw(w, h, out).expect("buffer sized for dimensions")
}

/// One source row resized across to `xs.len()` pixels (interleaved RGB, unrounded).
fn resize_row(row: &[u8], xs: &[(usize, usize, f32)], out: &mut [f32]) {
    for (o, &(x0, x1, wx)) in out.chunks_exact_mut(3).zip(xs) {
        let (a, b) = (&row[x0 * 3..x0 * 3 + 3], &row[x1 * 3..x1 * 3 + 3]);
        for c in 0..3 {
            let (a, b) = (a[c] as f32, b[c] as f32);
            o[c] = a + (b - a) * wx;
        }
    }
}

/// Channel order of a planar tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelOrder {
    /// Red, green, blue planes.
    Rgb,
    /// Blue, green, red planes (OpenCV-trained models such as YOLOX).
    Bgr,
}

/// Pixel normalisation: `(v * scale - mean[c]) / std[c]` with `v` in 0..=255.
#[derive(Debug, Clone, Copy)]
pub struct Normalize {
    /// Multiplier applied first (1.0 or 1/255).
    pub scale: f32,
    /// Per-channel mean, in planar channel order.
    pub mean: [f32; 3],
    /// Per-channel standard deviation, in planar channel order.
    pub std: [f32; 3],
}

impl Normalize {
    /// No normalisation: raw 0..255 values.
    pub const RAW: Normalize = Normalize {
        scale: 1.0,
        mean: [0.0; 3],
        std: [1.0; 3],
    };
    /// ImageNet mean/std on 0..1 values (RGB order).
    pub const IMAGENET: Normalize = Normalize {
        scale: 1.0 / 255.0,
        mean: [0.485, 0.456, 0.406],
        std: [0.229, 0.224, 0.225],
    };
    /// CLIP mean/std on 0..1 values (RGB order), used by OWL-ViT/OWLv2.
    pub const CLIP: Normalize = Normalize {
        scale: 1.0 / 255.0,
        mean: [0.481_454_66, 0.457_827_5, 0.408_210_73],
        std: [0.268_629_54, 0.261_302_6, 0.275_777_1],
    };
}

/// Writes `img` into a planar `[3, out_h, out_w]` buffer at offset (0, 0), filling the rest
/// with `fill` (raw 0..255 value, normalised like the pixels).
pub fn to_planar(
    img: &RgbImage,
    out_w: usize,
    out_h: usize,
    order: ChannelOrder,
    norm: Normalize,
    fill: [f32; 3],
) -> Vec<f32> {
    let plane = out_w * out_h;
    let mut out = vec![0f32; 3 * plane];
    let src_c = match order {
        ChannelOrder::Rgb => [0usize, 1, 2],
        ChannelOrder::Bgr => [2usize, 1, 0],
    };
    for c in 0..3 {
        let mul = norm.scale / norm.std[c];
        let add = -norm.mean[c] / norm.std[c];
        let fill_v = fill[src_c[c]] * mul + add;
        let p = &mut out[c * plane..(c + 1) * plane];
        p.fill(fill_v);
        let w = (img.width() as usize).min(out_w);
        let h = (img.height() as usize).min(out_h);
        let raw = img.as_raw();
        let stride = img.width() as usize * 3;
        for y in 0..h {
            let row = &raw[y * stride..];
            let dst = &mut p[y * out_w..y * out_w + w];
            for (x, d) in dst.iter_mut().enumerate() {
                *d = row[x * 3 + src_c[c]] as f32 * mul + add;
            }
        }
    }
    out
}

/// Letterbox geometry: the image is scaled by `ratio` and placed at the top-left.
#[derive(Debug, Clone, Copy)]
pub struct Letterbox {
    /// Scale factor from original to network pixels.
    pub ratio: f32,
    /// Resized width (network pixels).
    pub width: u32,
    /// Resized height (network pixels).
    pub height: u32,
}

/// Scales `img` to fit `(net_w, net_h)` keeping its aspect ratio (top-left placement).
pub fn letterbox(img: &RgbImage, net_w: u32, net_h: u32) -> (RgbImage, Letterbox) {
    let r = (net_w as f32 / img.width() as f32).min(net_h as f32 / img.height() as f32);
    let w = ((img.width() as f32 * r) as u32).clamp(1, net_w);
    let h = ((img.height() as f32 * r) as u32).clamp(1, net_h);
    (
        resize_bilinear(img, w, h),
        Letterbox {
            ratio: r,
            width: w,
            height: h,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resize_keeps_constant_images_and_letterbox_fits() {
        let img = RgbImage::from_pixel(30, 20, image::Rgb([10, 200, 33]));
        let r = resize_bilinear(&img, 7, 5);
        assert!(r.pixels().all(|p| p.0 == [10, 200, 33]));
        let (r, lb) = letterbox(&RgbImage::new(1242, 375), 416, 416);
        assert_eq!((r.width(), r.height()), (416, 125));
        assert!((lb.ratio - 416.0 / 1242.0).abs() < 1e-6);
    }

    /// Bilinear resizing pixel by pixel: both source rows across, then down, rounded.
    fn resize_reference(img: &RgbImage, w: u32, h: u32) -> RgbImage {
        let (xs, ys) = (axis_taps(img.width(), w), axis_taps(img.height(), h));
        RgbImage::from_fn(w, h, |x, y| {
            let (x0, x1, wx) = xs[x as usize];
            let (y0, y1, wy) = ys[y as usize];
            let across = |sy: usize, c: usize| {
                let a = img.get_pixel(x0 as u32, sy as u32).0[c] as f32;
                let b = img.get_pixel(x1 as u32, sy as u32).0[c] as f32;
                a + (b - a) * wx
            };
            image::Rgb(std::array::from_fn(|c| {
                let (r0, r1) = (across(y0, c), across(y1, c));
                (r0 + (r1 - r0) * wy + 0.5).floor().clamp(0.0, 255.0) as u8
            }))
        })
    }

    #[test]
    fn resize_equals_the_pixel_by_pixel_formula() {
        let mut seed = 12345u32;
        let img = RgbImage::from_fn(64, 48, |_, _| {
            image::Rgb(std::array::from_fn(|_| {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (seed >> 24) as u8
            }))
        });
        for (w, h) in [(41, 31), (64, 20), (100, 77), (7, 48), (1, 1), (128, 96)] {
            assert_eq!(
                resize_bilinear(&img, w, h),
                resize_reference(&img, w, h),
                "{w}x{h}"
            );
        }
    }

    #[test]
    fn planar_bgr_with_fill() {
        let img = RgbImage::from_pixel(1, 1, image::Rgb([1, 2, 3]));
        let p = to_planar(&img, 2, 1, ChannelOrder::Bgr, Normalize::RAW, [114.0; 3]);
        assert_eq!(p, vec![3.0, 114.0, 2.0, 114.0, 1.0, 114.0]);
    }
}
