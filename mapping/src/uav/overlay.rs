//! A picture of the road graph on the orthoimage: the image in grey, the road mask tinted,
//! footprints outlined, ground-truth centre lines (if given) in green, graph edges in yellow,
//! nodes as dots (red road, blue junction, orange end) and objects as magenta squares.

use image::{Rgb, RgbImage};

use super::graph::{RoadGraph, RoadNodeKind};
use super::raster::BinaryMask;

/// What to draw besides the graph.
#[derive(Debug, Clone, Default)]
pub struct OverlayLayers<'a> {
    /// The road mask (orthoimage pixels), tinted orange.
    pub road: Option<&'a BinaryMask>,
    /// Footprint corners (ENU), outlined in cyan.
    pub footprints: Vec<[[f64; 2]; 4]>,
    /// Ground-truth centre lines (ENU), in green.
    pub truth: &'a [Vec<[f64; 2]>],
}

/// Draws the overlay on an 8-bit grey orthoimage of `width`×`height` pixels at `gsd` m/px.
pub fn overlay(
    grey: &[u8],
    width: u32,
    height: u32,
    gsd: f64,
    graph: &RoadGraph,
    layers: &OverlayLayers,
) -> RgbImage {
    let mut img = RgbImage::from_fn(width, height, |x, y| {
        let g = grey.get((y * width + x) as usize).copied().unwrap_or(0) / 2 + 40;
        Rgb([g, g, g])
    });
    if let Some(road) = layers
        .road
        .filter(|r| r.width == width && r.height == height)
    {
        for (i, &on) in road.data.iter().enumerate() {
            if on {
                let p = img.get_pixel_mut(i as u32 % width, i as u32 / width);
                *p = Rgb([
                    (p[0] as u16 * 2 / 3 + 85) as u8,
                    (p[1] as u16 * 2 / 3 + 40) as u8,
                    (p[2] as u16 * 2 / 3) as u8,
                ]);
            }
        }
    }
    let px = |p: [f64; 2]| ((p[0] / gsd) as f32, (-p[1] / gsd) as f32);
    for fp in &layers.footprints {
        for k in 0..fp.len() {
            let (a, b) = (px(fp[k]), px(fp[(k + 1) % fp.len()]));
            draw_segment(&mut img, a, b, Rgb([0, 200, 220]));
        }
    }
    for line in layers.truth {
        for seg in line.windows(2) {
            draw_segment(&mut img, px(seg[0]), px(seg[1]), Rgb([0, 230, 0]));
        }
    }
    let thick = |img: &mut RgbImage, a: (f32, f32), b: (f32, f32), c: Rgb<u8>| {
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
            draw_segment(img, (a.0 + dx, a.1 + dy), (b.0 + dx, b.1 + dy), c);
        }
    };
    for (a, b) in graph.segments() {
        thick(&mut img, px(a), px(b), Rgb([255, 230, 0]));
    }
    for n in &graph.nodes {
        let (x, y) = px(n.xy);
        let (r, c) = match n.kind {
            RoadNodeKind::Road => (3, Rgb([230, 30, 30])),
            RoadNodeKind::Junction => (6, Rgb([40, 90, 255])),
            RoadNodeKind::End => (4, Rgb([255, 140, 0])),
        };
        fill_disc(&mut img, (x as i32, y as i32), r, c);
    }
    for o in &graph.objects {
        let (x, y) = px(o.xy);
        let (rx, ry) = px(graph.nodes[o.region].xy);
        draw_segment(&mut img, (x, y), (rx, ry), Rgb([255, 0, 255]));
        fill_square(&mut img, (x as i32, y as i32), 4, Rgb([255, 0, 255]));
    }
    img
}

/// Colours pixel `(x, y)` if it lies in the image.
fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && x < img.width() as i64 && y < img.height() as i64 {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// The segment a–b (pixel coordinates), one pixel wide: one pixel per step along its longer
/// axis.
fn draw_segment(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), c: Rgb<u8>) {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let steps = dx.abs().max(dy.abs()).ceil();
    if !steps.is_finite() || steps > 1e6 {
        return;
    }
    let n = steps as i64;
    for i in 0..=n {
        let t = if n == 0 { 0.0 } else { i as f32 / n as f32 };
        put(
            img,
            (a.0 + t * dx).round() as i64,
            (a.1 + t * dy).round() as i64,
            c,
        );
    }
}

/// A filled disc of radius `r` pixels around `center`.
fn fill_disc(img: &mut RgbImage, center: (i32, i32), r: i32, c: Rgb<u8>) {
    let (cx, cy, r) = (center.0 as i64, center.1 as i64, r as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy <= r * r + r {
                put(img, cx + dx, cy + dy, c);
            }
        }
    }
}

/// A filled square of half-size `half` pixels around `center`.
fn fill_square(img: &mut RgbImage, center: (i32, i32), half: i32, c: Rgb<u8>) {
    let (cx, cy, h) = (center.0 as i64, center.1 as i64, half as i64);
    for y in cy - h..=cy + h {
        for x in cx - h..=cx + h {
            put(img, x, y, c);
        }
    }
}
