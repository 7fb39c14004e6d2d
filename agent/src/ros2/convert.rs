//! Conversions of ROS 2 sensor messages: a point cloud to a planar scan (the free-space
//! mapper's input), a camera image to RGB (the VLM's input). Bad messages give an error
//! naming the field, never a panic.

use models::RgbImage;

use super::msgs::{Image, PointCloud2};

/// A planar scan made from a point cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanarScan {
    /// Bearing of the first beam, rad.
    pub angle_min: f32,
    /// Bearing step, rad.
    pub angle_increment: f32,
    /// Shorter ranges are invalid.
    pub range_min: f32,
    /// Longer ranges are no return.
    pub range_max: f32,
    /// The nearest return per beam (`range_max + 1` for none).
    pub ranges: Vec<f32>,
}

/// Lowest point kept, above the ground under the sensor, metres (the ground itself is not
/// an obstacle).
pub const CLOUD_MIN_ABOVE_GROUND_M: f32 = 0.15;
/// Highest point kept, above the sensor, metres.
pub const CLOUD_MAX_ABOVE_SENSOR_M: f32 = 0.5;
/// Longest range kept, metres.
pub const CLOUD_RANGE_MAX_M: f32 = 30.0;

fn field(cloud: &PointCloud2, name: &str) -> Result<(usize, u8), String> {
    let f = cloud
        .fields
        .iter()
        .find(|f| f.name == name)
        .ok_or_else(|| format!("no field {name:?} in the point cloud"))?;
    match f.datatype {
        7 | 8 => Ok((f.offset as usize, f.datatype)),
        other => Err(format!(
            "field {name:?} has datatype {other}; only FLOAT32 (7) and FLOAT64 (8) are read"
        )),
    }
}

fn read(data: &[u8], at: usize, datatype: u8, big: bool) -> f32 {
    if datatype == 7 {
        let b = [data[at], data[at + 1], data[at + 2], data[at + 3]];
        if big {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        }
    } else {
        let mut b = [0u8; 8];
        b.copy_from_slice(&data[at..at + 8]);
        (if big {
            f64::from_be_bytes(b)
        } else {
            f64::from_le_bytes(b)
        }) as f32
    }
}

/// The nearest point per bearing among the points of an obstacle's height (from
/// [`CLOUD_MIN_ABOVE_GROUND_M`] above the ground to [`CLOUD_MAX_ABOVE_SENSOR_M`] above the
/// sensor, which is `sensor_height` above the ground), `beams` beams over the full circle.
/// The cloud is in the sensor frame (x forward, z up), like `pointcloud_to_laserscan`.
pub fn cloud_to_scan(
    cloud: &PointCloud2,
    sensor_height: f64,
    beams: usize,
) -> Result<PlanarScan, String> {
    if beams == 0 {
        return Err("zero beams asked for".into());
    }
    let (ox, tx) = field(cloud, "x")?;
    let (oy, ty) = field(cloud, "y")?;
    let (oz, tz) = field(cloud, "z")?;
    let size = |t: u8| if t == 7 { 4 } else { 8 };
    let step = cloud.point_step as usize;
    let needed = [ox + size(tx), oy + size(ty), oz + size(tz)]
        .into_iter()
        .max()
        .unwrap_or(0);
    if step < needed {
        return Err(format!(
            "point_step {step} is shorter than the x/y/z fields ({needed} bytes)"
        ));
    }
    let (w, h) = (cloud.width as usize, cloud.height as usize);
    let row = cloud.row_step as usize;
    if h > 0 && row < w * step {
        return Err(format!(
            "row_step {row} is shorter than width {w} × point_step {step}"
        ));
    }
    let total = if h == 0 { 0 } else { (h - 1) * row + w * step };
    if cloud.data.len() < total {
        return Err(format!(
            "data has {} bytes; height {h}, width {w}, row_step {row}, point_step {step} need {total}",
            cloud.data.len()
        ));
    }
    let increment = std::f32::consts::TAU / beams as f32;
    let angle_min = -std::f32::consts::PI;
    let range_max = CLOUD_RANGE_MAX_M;
    let mut ranges = vec![range_max + 1.0; beams];
    let low = CLOUD_MIN_ABOVE_GROUND_M - sensor_height as f32;
    let high = CLOUD_MAX_ABOVE_SENSOR_M;
    let big = cloud.is_bigendian;
    for r in 0..h {
        for c in 0..w {
            let base = r * row + c * step;
            let x = read(&cloud.data, base + ox, tx, big);
            let y = read(&cloud.data, base + oy, ty, big);
            let z = read(&cloud.data, base + oz, tz, big);
            if !(x.is_finite() && y.is_finite() && z.is_finite()) || z < low || z > high {
                continue;
            }
            let d = x.hypot(y);
            if !(0.05..=range_max).contains(&d) {
                continue;
            }
            let b = (((y.atan2(x) - angle_min) / increment) as usize).min(beams - 1);
            if d < ranges[b] {
                ranges[b] = d;
            }
        }
    }
    Ok(PlanarScan {
        angle_min,
        angle_increment: increment,
        range_min: 0.05,
        range_max,
        ranges,
    })
}

/// An RGB image from `rgb8`, `bgr8`, `rgba8`, `bgra8` or `mono8` pixels.
pub fn image_to_rgb(image: &Image) -> Result<RgbImage, String> {
    let channels = match image.encoding.as_str() {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" | "8UC1" => 1,
        other => {
            return Err(format!(
                "encoding {other:?} is not read (rgb8, bgr8, rgba8, bgra8, mono8 are)"
            ));
        }
    };
    let (w, h, step) = (
        image.width as usize,
        image.height as usize,
        image.step as usize,
    );
    if w == 0 || h == 0 {
        return Err(format!("empty image ({w}×{h})"));
    }
    if step < w * channels {
        return Err(format!(
            "step {step} is shorter than width {w} × {channels} bytes"
        ));
    }
    let total = (h - 1) * step + w * channels;
    if image.data.len() < total {
        return Err(format!(
            "data has {} bytes, {w}×{h} {} with step {step} needs {total}",
            image.data.len(),
            image.encoding
        ));
    }
    let bgr = image.encoding.starts_with("bgr");
    let mut out = Vec::with_capacity(w * h * 3);
    for r in 0..h {
        for c in 0..w {
            let p = &image.data[r * step + c * channels..r * step + (c + 1) * channels];
            match channels {
                1 => out.extend_from_slice(&[p[0], p[0], p[0]]),
                _ if bgr => out.extend_from_slice(&[p[2], p[1], p[0]]),
                _ => out.extend_from_slice(&p[..3]),
            }
        }
    }
    RgbImage::from_raw(w as u32, h as u32, out).ok_or_else(|| "image buffer size".to_string())
}

#[cfg(test)]
mod tests {
    use super::super::msgs::PointField;
    use super::*;

    fn cloud(points: &[[f32; 3]]) -> PointCloud2 {
        let mut data = Vec::new();
        for p in points {
            for v in p {
                data.extend_from_slice(&v.to_le_bytes());
            }
            data.extend_from_slice(&[0u8; 4]); // padding, as drivers do
        }
        let field = |name: &str, offset| PointField {
            name: name.into(),
            offset,
            datatype: 7,
            count: 1,
        };
        PointCloud2 {
            height: 1,
            width: points.len() as u32,
            fields: vec![field("x", 0), field("y", 4), field("z", 8)],
            point_step: 16,
            row_step: 16 * points.len() as u32,
            data,
            ..PointCloud2::default()
        }
    }

    #[test]
    fn cloud_becomes_nearest_return_per_bearing_without_ground_or_overhead() {
        let c = cloud(&[
            [2.0, 0.0, 0.0],   // ahead, 2 m
            [3.0, 0.0, 0.1],   // behind it in the same beam
            [0.0, 4.0, 0.0],   // left, 4 m
            [5.0, 5.0, -0.45], // ground (sensor 0.5 m up): dropped
            [-1.0, 0.0, 2.0],  // overhead: dropped
            [f32::NAN, 0.0, 0.0],
        ]);
        let s = cloud_to_scan(&c, 0.5, 360).unwrap();
        let beam = |bearing: f32| s.ranges[((bearing - s.angle_min) / s.angle_increment) as usize];
        assert!((beam(0.001) - 2.0).abs() < 1e-5);
        assert!((beam(std::f32::consts::FRAC_PI_2 + 0.001) - 4.0).abs() < 1e-5);
        assert!(beam(std::f32::consts::FRAC_PI_4 + 0.001) > s.range_max);
        assert!(beam(std::f32::consts::PI - 0.001) > s.range_max);
        assert_eq!(s.ranges.iter().filter(|r| **r <= s.range_max).count(), 2);
    }

    #[test]
    fn bad_clouds_and_images_name_what_is_wrong() {
        let mut c = cloud(&[[1.0, 0.0, 0.0]]);
        c.data.truncate(8);
        assert!(
            cloud_to_scan(&c, 0.5, 360)
                .unwrap_err()
                .contains("data has 8 bytes")
        );
        let mut c = cloud(&[[1.0, 0.0, 0.0]]);
        c.fields.retain(|f| f.name != "z");
        assert!(cloud_to_scan(&c, 0.5, 360).unwrap_err().contains("\"z\""));
        let img = Image {
            height: 2,
            width: 2,
            encoding: "bgr8".into(),
            step: 6,
            data: vec![1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
            ..Image::default()
        };
        let rgb = image_to_rgb(&img).unwrap();
        assert_eq!(rgb.get_pixel(0, 0).0, [3, 2, 1]);
        assert_eq!(rgb.get_pixel(1, 1).0, [12, 11, 10]);
        let mut bad = img.clone();
        bad.data.pop();
        assert!(image_to_rgb(&bad).unwrap_err().contains("needs 12"));
        bad.encoding = "yuv422".into();
        assert!(image_to_rgb(&bad).unwrap_err().contains("yuv422"));
    }
}
