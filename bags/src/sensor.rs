//! Unpacking sensor payloads: point cloud fields, raw image encodings, JPEG/PNG.

use crate::error::DecodeError;
use crate::msgs::{CompressedImage, Image, PointCloud2};

/// Points of a [`PointCloud2`] with named fields, one row per point (row-major
/// `height × width`), values widened to `f64`. NaNs are kept as they are.
#[derive(Debug, Clone, PartialEq)]
pub struct PointTable {
    /// Field names; a field with `count > 1` becomes `name[0]`, `name[1]`, …
    pub names: Vec<String>,
    /// Rows of the cloud (1 when unorganised).
    pub height: usize,
    /// Points per row.
    pub width: usize,
    /// `len() × names.len()` values, point-major.
    pub values: Vec<f64>,
}

impl PointTable {
    /// Number of points (`height × width`).
    pub fn len(&self) -> usize {
        self.height * self.width
    }
    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The column index of field `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
    /// Value of field `name` of point `i`.
    pub fn get(&self, i: usize, name: &str) -> Option<f64> {
        let c = self.index(name)?;
        self.values.get(i * self.names.len() + c).copied()
    }
    /// All values of field `name`.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.index(name)?;
        let k = self.names.len();
        Some(self.values.chunks_exact(k).map(|row| row[c]).collect())
    }
    /// `x y z` of every point whose three coordinates are finite.
    pub fn xyz_finite(&self) -> Vec<[f32; 3]> {
        let (Some(x), Some(y), Some(z)) = (self.index("x"), self.index("y"), self.index("z"))
        else {
            return Vec::new();
        };
        let k = self.names.len();
        self.values
            .chunks_exact(k)
            .filter(|r| r[x].is_finite() && r[y].is_finite() && r[z].is_finite())
            .map(|r| [r[x] as f32, r[y] as f32, r[z] as f32])
            .collect()
    }
}

fn datatype_size(dt: u8) -> Option<usize> {
    Some(match dt {
        1 | 2 => 1,
        3 | 4 => 2,
        5..=7 => 4,
        8 => 8,
        _ => return None,
    })
}

fn read_value(b: &[u8], dt: u8, big: bool) -> f64 {
    macro_rules! rd {
        ($t:ty, $n:literal) => {{
            let mut a = [0u8; $n];
            a.copy_from_slice(&b[..$n]);
            (if big {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }) as f64
        }};
    }
    match dt {
        1 => b[0] as i8 as f64,
        2 => b[0] as f64,
        3 => rd!(i16, 2),
        4 => rd!(u16, 2),
        5 => rd!(i32, 4),
        6 => rd!(u32, 4),
        7 => rd!(f32, 4),
        _ => rd!(f64, 8),
    }
}

impl PointCloud2 {
    /// Number of points (`height × width`).
    pub fn point_count(&self) -> usize {
        self.height as usize * self.width as usize
    }

    /// Unpacks every field of every point, honouring offsets, datatypes, endianness, padding,
    /// `point_step` and `row_step`.
    pub fn points(&self) -> Result<PointTable, DecodeError> {
        let bad = |problem: String| DecodeError::Payload {
            what: "PointCloud2 data".into(),
            problem,
        };
        let (h, w) = (self.height as usize, self.width as usize);
        let step = self.point_step as usize;
        let row_step = self.row_step as usize;
        let mut cols: Vec<(String, usize, u8)> = Vec::new();
        for f in &self.fields {
            let size = datatype_size(f.datatype).ok_or_else(|| {
                bad(format!(
                    "field {:?} has unknown datatype {}",
                    f.name, f.datatype
                ))
            })?;
            let count = f.count.max(1) as usize;
            for k in 0..count {
                let off = f.offset as usize + k * size;
                if off + size > step {
                    return Err(bad(format!(
                        "field {:?} at offset {off} (+{size} bytes) does not fit point_step {step}",
                        f.name
                    )));
                }
                let name = if f.count > 1 {
                    format!("{}[{k}]", f.name)
                } else {
                    f.name.clone()
                };
                cols.push((name, off, f.datatype));
            }
        }
        if h * w > 0 {
            if h > 1 && row_step < w * step {
                return Err(bad(format!(
                    "row_step {row_step} is less than width {w} × point_step {step}"
                )));
            }
            let need = (h - 1) * row_step + w * step;
            if self.data.len() < need {
                return Err(bad(format!(
                    "{} bytes of data, but {h}×{w} points with point_step {step} and row_step {row_step} need {need}",
                    self.data.len()
                )));
            }
        }
        let big = self.is_bigendian;
        let mut values = Vec::with_capacity(h * w * cols.len());
        // Fast path: all float32 little endian.
        let all_f32_le = !big && cols.iter().all(|c| c.2 == 7);
        for r in 0..h {
            let row = &self.data[r * row_step..];
            for i in 0..w {
                let p = &row[i * step..i * step + step];
                if all_f32_le {
                    for &(_, off, _) in &cols {
                        values.push(
                            f32::from_le_bytes([p[off], p[off + 1], p[off + 2], p[off + 3]]) as f64,
                        );
                    }
                } else {
                    for &(_, off, dt) in &cols {
                        values.push(read_value(&p[off..], dt, big));
                    }
                }
            }
        }
        Ok(PointTable {
            names: cols.into_iter().map(|c| c.0).collect(),
            height: h,
            width: w,
            values,
        })
    }
}

impl crate::msgs::LaserScan {
    /// Beam endpoints `[x, y]` in the scan frame (m), skipping ranges outside
    /// `[range_min, range_max]` and non-finite ones.
    pub fn points_xy(&self) -> Vec<[f32; 2]> {
        self.ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && **r >= self.range_min && **r <= self.range_max)
            .map(|(i, &r)| {
                let a = self.angle_min + i as f32 * self.angle_increment;
                [r * a.cos(), r * a.sin()]
            })
            .collect()
    }
}

/// Pixels of a decoded [`Image`].
#[derive(Debug, Clone, PartialEq)]
pub enum Pixels {
    /// 8-bit RGB, row-major, 3 bytes a pixel (`rgb8`, `bgr8` swapped, `rgba8`/`bgra8` without alpha).
    Rgb8(Vec<u8>),
    /// 8-bit grey (`mono8`, `8UC1`).
    Mono8(Vec<u8>),
    /// 16-bit grey (`mono16`).
    Mono16(Vec<u16>),
    /// Depth in metres (`16UC1` in mm, `32FC1` in m); 0 or NaN where unknown.
    DepthM(Vec<f32>),
}

/// A decoded image: size and pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The pixels.
    pub pixels: Pixels,
}

impl Image {
    /// Decodes `rgb8`, `bgr8`, `rgba8`, `bgra8`, `mono8`/`8UC1`, `mono16`, `16UC1` (mm → m) and
    /// `32FC1` (m), honouring `step` padding and `is_bigendian`.
    pub fn decode(&self) -> Result<DecodedImage, DecodeError> {
        let bad = |problem: String| DecodeError::Payload {
            what: format!("Image ({})", self.encoding),
            problem,
        };
        let (w, h) = (self.width as usize, self.height as usize);
        let bpp = match self.encoding.as_str() {
            "rgb8" | "bgr8" => 3,
            "rgba8" | "bgra8" => 4,
            "mono8" | "8UC1" => 1,
            "mono16" | "16UC1" => 2,
            "32FC1" => 4,
            other => return Err(bad(format!("unsupported encoding {other:?}"))),
        };
        let step = self.step as usize;
        if step < w * bpp {
            return Err(bad(format!(
                "step {step} is less than width {w} × {bpp} bytes"
            )));
        }
        if h > 0 && self.data.len() < (h - 1) * step + w * bpp {
            return Err(bad(format!(
                "{} bytes of data, {h} rows of step {step} need {}",
                self.data.len(),
                (h - 1) * step + w * bpp
            )));
        }
        let rows = (0..h).map(|r| &self.data[r * step..r * step + w * bpp]);
        let big = self.is_bigendian != 0;
        let pixels = match self.encoding.as_str() {
            "rgb8" => Pixels::Rgb8(rows.flatten().copied().collect()),
            "bgr8" => Pixels::Rgb8(
                rows.flat_map(|r| r.chunks_exact(3).flat_map(|p| [p[2], p[1], p[0]]))
                    .collect(),
            ),
            "rgba8" => Pixels::Rgb8(
                rows.flat_map(|r| r.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]))
                    .collect(),
            ),
            "bgra8" => Pixels::Rgb8(
                rows.flat_map(|r| r.chunks_exact(4).flat_map(|p| [p[2], p[1], p[0]]))
                    .collect(),
            ),
            "mono8" | "8UC1" => Pixels::Mono8(rows.flatten().copied().collect()),
            "mono16" | "16UC1" => {
                let u16_of = |p: &[u8]| {
                    if big {
                        u16::from_be_bytes([p[0], p[1]])
                    } else {
                        u16::from_le_bytes([p[0], p[1]])
                    }
                };
                // Row by row into vectors sized up front (a depth camera's every frame).
                if self.encoding == "16UC1" {
                    let mut v = Vec::with_capacity(w * h);
                    for r in rows {
                        v.extend(r.chunks_exact(2).map(|p| u16_of(p) as f32 / 1000.0));
                    }
                    Pixels::DepthM(v)
                } else {
                    let mut v = Vec::with_capacity(w * h);
                    for r in rows {
                        v.extend(r.chunks_exact(2).map(u16_of));
                    }
                    Pixels::Mono16(v)
                }
            }
            _ => {
                let mut v = Vec::with_capacity(w * h);
                for r in rows {
                    v.extend(r.chunks_exact(4).map(|p| {
                        let a = [p[0], p[1], p[2], p[3]];
                        if big {
                            f32::from_be_bytes(a)
                        } else {
                            f32::from_le_bytes(a)
                        }
                    }));
                }
                Pixels::DepthM(v)
            }
        };
        Ok(DecodedImage {
            width: self.width,
            height: self.height,
            pixels,
        })
    }
}

impl CompressedImage {
    /// Decodes the JPEG or PNG bytes (the format string is checked; the content decides).
    pub fn decode(&self) -> Result<image::DynamicImage, DecodeError> {
        let fmt = self.format.to_ascii_lowercase();
        if fmt.contains("compresseddepth") {
            return Err(DecodeError::Payload {
                what: "CompressedImage".into(),
                problem: format!(
                    "format {:?} (compressedDepth) is not supported",
                    self.format
                ),
            });
        }
        let guess = image::guess_format(&self.data).map_err(|e| DecodeError::Payload {
            what: format!("CompressedImage ({})", self.format),
            problem: format!("not a known image: {e}"),
        })?;
        if !matches!(guess, image::ImageFormat::Jpeg | image::ImageFormat::Png) {
            return Err(DecodeError::Payload {
                what: format!("CompressedImage ({})", self.format),
                problem: format!("{guess:?} is not JPEG or PNG"),
            });
        }
        image::load_from_memory_with_format(&self.data, guess).map_err(|e| DecodeError::Payload {
            what: format!("CompressedImage ({})", self.format),
            problem: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::PointField;

    #[test]
    fn big_endian_cloud_with_mixed_types_and_counts() {
        // int8 a @0, int16 b @2, float64 c @4 (count 2), uint32 d @20, padding to 28.
        let fields = vec![
            PointField {
                name: "a".into(),
                offset: 0,
                datatype: 1,
                count: 1,
            },
            PointField {
                name: "b".into(),
                offset: 2,
                datatype: 3,
                count: 1,
            },
            PointField {
                name: "c".into(),
                offset: 4,
                datatype: 8,
                count: 2,
            },
            PointField {
                name: "d".into(),
                offset: 20,
                datatype: 6,
                count: 1,
            },
        ];
        let mut data = Vec::new();
        for i in 0..4i32 {
            let mut p = vec![0u8; 28];
            p[0] = (-i) as i8 as u8;
            p[2..4].copy_from_slice(&(-300 * i as i16).to_be_bytes());
            p[4..12].copy_from_slice(&(i as f64 + 0.5).to_be_bytes());
            p[12..20].copy_from_slice(&f64::NAN.to_be_bytes());
            p[20..24].copy_from_slice(&(70_000u32 + i as u32).to_be_bytes());
            data.extend(p);
        }
        data.extend([0u8; 8]); // row padding
        let cloud = PointCloud2 {
            height: 2,
            width: 2,
            fields,
            is_bigendian: true,
            point_step: 28,
            row_step: 60,
            data: data_with_rows(&data, 2, 56, 60),
            ..Default::default()
        };
        let t = cloud.points().unwrap();
        assert_eq!(t.names, ["a", "b", "c[0]", "c[1]", "d"]);
        assert_eq!(t.get(3, "a"), Some(-3.0));
        assert_eq!(t.get(2, "b"), Some(-600.0));
        assert_eq!(t.get(1, "c[0]"), Some(1.5));
        assert!(t.get(1, "c[1]").unwrap().is_nan());
        assert_eq!(t.get(3, "d"), Some(70_003.0));
        let mut short = cloud.clone();
        short.data.truncate(50);
        assert!(short.points().unwrap_err().to_string().contains("need"));
        let mut bad = cloud;
        bad.fields[3].offset = 26;
        assert!(bad.points().unwrap_err().to_string().contains("point_step"));
    }

    fn data_with_rows(
        points: &[u8],
        rows: usize,
        row_bytes: usize,
        row_step: usize,
    ) -> bytes::Bytes {
        let mut out = Vec::new();
        for r in 0..rows {
            out.extend_from_slice(&points[r * row_bytes..(r + 1) * row_bytes]);
            out.resize((r + 1) * row_step, 0);
        }
        out.into()
    }

    fn img(encoding: &str, w: u32, h: u32, step: u32, big: u8, data: Vec<u8>) -> Image {
        Image {
            encoding: encoding.into(),
            width: w,
            height: h,
            step,
            is_bigendian: big,
            data: data.into(),
            ..Default::default()
        }
    }

    #[test]
    fn raw_image_encodings() {
        let rgb = img("rgb8", 1, 2, 4, 0, vec![1, 2, 3, 0, 4, 5, 6, 0])
            .decode()
            .unwrap();
        assert_eq!(rgb.pixels, Pixels::Rgb8(vec![1, 2, 3, 4, 5, 6]));
        let m8 = img("mono8", 2, 1, 2, 0, vec![9, 10]).decode().unwrap();
        assert_eq!(m8.pixels, Pixels::Mono8(vec![9, 10]));
        let m16 = img("mono16", 2, 1, 4, 1, vec![0x01, 0x02, 0xff, 0xff])
            .decode()
            .unwrap();
        assert_eq!(m16.pixels, Pixels::Mono16(vec![0x0102, 0xffff]));
        let mut f = Vec::new();
        f.extend(1.5f32.to_le_bytes());
        f.extend(f32::NAN.to_le_bytes());
        let d = img("32FC1", 2, 1, 8, 0, f).decode().unwrap();
        let Pixels::DepthM(v) = d.pixels else {
            panic!()
        };
        assert_eq!(v[0], 1.5);
        assert!(v[1].is_nan());
        let mm = img("16UC1", 1, 1, 2, 0, vec![0xd2, 0x04]).decode().unwrap();
        assert_eq!(mm.pixels, Pixels::DepthM(vec![1.234]));
        assert!(
            img("yuv422", 1, 1, 2, 0, vec![0, 0])
                .decode()
                .unwrap_err()
                .to_string()
                .contains("unsupported")
        );
        assert!(img("rgb8", 2, 2, 6, 0, vec![0; 7]).decode().is_err());
    }

    #[test]
    fn scan_points_skip_invalid_ranges() {
        let scan = crate::msgs::LaserScan {
            angle_min: 0.0,
            angle_increment: std::f32::consts::FRAC_PI_2,
            range_min: 0.5,
            range_max: 10.0,
            ranges: vec![1.0, 2.0, f32::INFINITY, 0.1, 20.0],
            ..Default::default()
        };
        let p = scan.points_xy();
        assert_eq!(p.len(), 2);
        assert!((p[0][0] - 1.0).abs() < 1e-6 && p[0][1].abs() < 1e-6);
        assert!(p[1][0].abs() < 1e-6 && (p[1][1] - 2.0).abs() < 1e-6);
    }

    #[test]
    fn compressed_image_errors_are_clear() {
        let c = CompressedImage {
            format: "jpeg".into(),
            data: vec![1, 2, 3].into(),
            ..Default::default()
        };
        assert!(
            c.decode()
                .unwrap_err()
                .to_string()
                .contains("CompressedImage")
        );
    }
}
