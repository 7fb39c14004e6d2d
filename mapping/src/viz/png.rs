//! The map image (`map.png`): the occupancy grid, path and region graph of
//! [`crate::ugv::render::render_map`], magnified so that labels are readable, with every
//! object node as an orange square, its visibility edges in grey and its label in a 5×7
//! bitmap font on a dark plate beside it (pale yellow, so it differs from free space).

use image::{Rgb, RgbImage, imageops};

use crate::ugv::grid::OccupancyGrid;
use crate::ugv::mapper::PathSample;
use crate::ugv::render::{PixelFrame, render_map};
use semantic_map::SemanticMap;

/// A small map is magnified (whole pixels per pixel, at most 8) until its longer side has
/// at least this many pixels.
pub const MIN_SIDE: u32 = 640;

const OBJECT: [u8; 3] = [245, 140, 25];
const OUTLINE: [u8; 3] = [90, 40, 0];
const VISIBILITY: [u8; 3] = [120, 120, 120];
const PLATE: [u8; 3] = [40, 40, 40];
const TEXT: [u8; 3] = [255, 236, 150];

/// The map image with object nodes and their labels (see the module documentation).
pub fn map_image(grid: &OccupancyGrid, map: &SemanticMap, path: &[PathSample]) -> RgbImage {
    let base = render_map(grid, map, path);
    let Some(frame) = PixelFrame::of(grid, map) else {
        return base;
    };
    let side = base.width().max(base.height()).max(1);
    let mag = MIN_SIDE.div_ceil(side).clamp(1, 8);
    let mut img = if mag > 1 {
        imageops::resize(
            &base,
            base.width() * mag,
            base.height() * mag,
            imageops::FilterType::Nearest,
        )
    } else {
        base
    };
    let to_px = |x: f64, y: f64| {
        let (u, v) = frame.to_px(x, y);
        (u * mag as f64, v * mag as f64)
    };
    for ((object, region), _) in map.object_connections() {
        if let (Some(o), Some(r)) = (map.node(object), map.node(region)) {
            line(
                &mut img,
                to_px(o.position.x, o.position.y),
                to_px(r.position.x, r.position.y),
                VISIBILITY,
            );
        }
    }
    let half = (img.width().max(img.height()) / 160).clamp(2, 6) as i32;
    let text_scale = if img.width().max(img.height()) >= 1200 {
        2
    } else {
        1
    };
    let objects: Vec<((i32, i32), &str)> = map
        .objects()
        .map(|o| {
            let (u, v) = to_px(o.position.x, o.position.y);
            let text = if o.label.is_empty() {
                o.name.as_str()
            } else {
                o.label.as_str()
            };
            ((u as i32, v as i32), text)
        })
        .collect();
    // Plates keep off every marker and every plate placed before them.
    let mut placed: Vec<Rect> = objects
        .iter()
        .map(|(c, _)| Rect {
            x: c.0 - half - 1,
            y: c.1 - half - 1,
            w: 2 * half + 3,
            h: 2 * half + 3,
        })
        .collect();
    for (c, text) in &objects {
        let rect = place_label(*c, half, text_size(text, text_scale), &placed);
        fill(&mut img, rect, PLATE);
        draw_text(&mut img, (rect.x + 2, rect.y + 2), text, text_scale, TEXT);
        placed.push(rect);
    }
    for (c, _) in &objects {
        square(&mut img, *c, half + 1, OUTLINE);
        square(&mut img, *c, half, OBJECT);
    }
    img
}

/// An axis-aligned pixel rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Rect {
    pub(super) x: i32,
    pub(super) y: i32,
    pub(super) w: i32,
    pub(super) h: i32,
}

impl Rect {
    pub(super) fn overlaps(&self, o: &Rect) -> bool {
        self.x < o.x + o.w && o.x < self.x + self.w && self.y < o.y + o.h && o.y < self.y + self.h
    }
}

/// The label plate beside a marker at `at`: right of it, else left of it, stepping down
/// then up by a plate height, until it overlaps nothing in `placed` (the first try when
/// every one does).
pub(super) fn place_label(at: (i32, i32), half: i32, size: (i32, i32), placed: &[Rect]) -> Rect {
    let (w, h) = (size.0 + 4, size.1 + 4);
    let first = Rect {
        x: at.0 + half + 3,
        y: at.1 - h / 2,
        w,
        h,
    };
    let left = at.0 - half - 3 - w;
    [first.x, left]
        .into_iter()
        .flat_map(|x| {
            (0..12).map(move |k| {
                let step = (k + 1) / 2 * if k % 2 == 1 { 1 } else { -1 };
                Rect {
                    x,
                    y: first.y + step * (h + 1),
                    ..first
                }
            })
        })
        .find(|r| placed.iter().all(|p| !r.overlaps(p)))
        .unwrap_or(first)
}

fn put(img: &mut RgbImage, x: i32, y: i32, col: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(col));
    }
}

pub(super) fn fill(img: &mut RgbImage, r: Rect, col: [u8; 3]) {
    for y in r.y..r.y + r.h {
        for x in r.x..r.x + r.w {
            put(img, x, y, col);
        }
    }
}

fn square(img: &mut RgbImage, c: (i32, i32), half: i32, col: [u8; 3]) {
    fill(
        img,
        Rect {
            x: c.0 - half,
            y: c.1 - half,
            w: 2 * half + 1,
            h: 2 * half + 1,
        },
        col,
    );
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), col: [u8; 3]) {
    let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        put(
            img,
            (a.0 + t * (b.0 - a.0)) as i32,
            (a.1 + t * (b.1 - a.1)) as i32,
            col,
        );
    }
}

/// Pixel size of `text` at `scale` (6 × 8 pixels a character at scale 1).
pub(super) fn text_size(text: &str, scale: i32) -> (i32, i32) {
    let n = text.chars().count() as i32;
    ((6 * n - 1).max(0) * scale, 7 * scale)
}

pub(super) fn draw_text(img: &mut RgbImage, at: (i32, i32), text: &str, scale: i32, col: [u8; 3]) {
    for (i, ch) in text.chars().enumerate() {
        let rows = glyph(ch);
        let x0 = at.0 + i as i32 * 6 * scale;
        for (r, bits) in rows.iter().enumerate() {
            for c in 0..5 {
                if bits & (0x10 >> c) != 0 {
                    fill(
                        img,
                        Rect {
                            x: x0 + c * scale,
                            y: at.1 + r as i32 * scale,
                            w: scale,
                            h: scale,
                        },
                        col,
                    );
                }
            }
        }
    }
}

/// A 5×7 glyph, one row a byte (bit 4 the leftmost column). Letters are drawn lower case;
/// a character without a glyph is an outlined box.
pub(super) fn glyph(ch: char) -> [u8; 7] {
    match ch.to_ascii_lowercase() {
        'a' => [0x00, 0x00, 0x0e, 0x01, 0x0f, 0x11, 0x0f],
        'b' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x1e],
        'c' => [0x00, 0x00, 0x0e, 0x10, 0x10, 0x11, 0x0e],
        'd' => [0x01, 0x01, 0x0d, 0x13, 0x11, 0x11, 0x0f],
        'e' => [0x00, 0x00, 0x0e, 0x11, 0x1f, 0x10, 0x0e],
        'f' => [0x06, 0x09, 0x08, 0x1c, 0x08, 0x08, 0x08],
        'g' => [0x00, 0x0f, 0x11, 0x11, 0x0f, 0x01, 0x0e],
        'h' => [0x10, 0x10, 0x16, 0x19, 0x11, 0x11, 0x11],
        'i' => [0x04, 0x00, 0x0c, 0x04, 0x04, 0x04, 0x0e],
        'j' => [0x02, 0x00, 0x06, 0x02, 0x02, 0x12, 0x0c],
        'k' => [0x10, 0x10, 0x12, 0x14, 0x18, 0x14, 0x12],
        'l' => [0x0c, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0e],
        'm' => [0x00, 0x00, 0x1a, 0x15, 0x15, 0x11, 0x11],
        'n' => [0x00, 0x00, 0x16, 0x19, 0x11, 0x11, 0x11],
        'o' => [0x00, 0x00, 0x0e, 0x11, 0x11, 0x11, 0x0e],
        'p' => [0x00, 0x1e, 0x11, 0x11, 0x1e, 0x10, 0x10],
        'q' => [0x00, 0x0f, 0x11, 0x11, 0x0f, 0x01, 0x01],
        'r' => [0x00, 0x00, 0x16, 0x19, 0x10, 0x10, 0x10],
        's' => [0x00, 0x00, 0x0f, 0x10, 0x0e, 0x01, 0x1e],
        't' => [0x08, 0x08, 0x1c, 0x08, 0x08, 0x09, 0x06],
        'u' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x13, 0x0d],
        'v' => [0x00, 0x00, 0x11, 0x11, 0x11, 0x0a, 0x04],
        'w' => [0x00, 0x00, 0x11, 0x11, 0x15, 0x15, 0x0a],
        'x' => [0x00, 0x00, 0x11, 0x0a, 0x04, 0x0a, 0x11],
        'y' => [0x00, 0x11, 0x11, 0x0f, 0x01, 0x11, 0x0e],
        'z' => [0x00, 0x00, 0x1f, 0x02, 0x04, 0x08, 0x1f],
        '0' => [0x0e, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0e],
        '1' => [0x04, 0x0c, 0x04, 0x04, 0x04, 0x04, 0x0e],
        '2' => [0x0e, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1f],
        '3' => [0x1f, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0e],
        '4' => [0x02, 0x06, 0x0a, 0x12, 0x1f, 0x02, 0x02],
        '5' => [0x1f, 0x10, 0x1e, 0x01, 0x01, 0x11, 0x0e],
        '6' => [0x06, 0x08, 0x10, 0x1e, 0x11, 0x11, 0x0e],
        '7' => [0x1f, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0e, 0x11, 0x11, 0x0e, 0x11, 0x11, 0x0e],
        '9' => [0x0e, 0x11, 0x11, 0x0f, 0x01, 0x02, 0x0c],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1f],
        '-' => [0x00, 0x00, 0x00, 0x1f, 0x00, 0x00, 0x00],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0c, 0x0c],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0c, 0x04, 0x08],
        ':' => [0x00, 0x0c, 0x0c, 0x00, 0x0c, 0x0c, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '/' => [0x01, 0x01, 0x02, 0x04, 0x08, 0x10, 0x10],
        '\'' => [0x04, 0x04, 0x08, 0x00, 0x00, 0x00, 0x00],
        ' ' => [0x00; 7],
        _ => [0x1f, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1f],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use semantic_map::{Connection, DeltaBatch, DeltaOp, Node};

    fn count(img: &RgbImage, col: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == col).count()
    }

    #[test]
    fn objects_are_drawn_with_their_labels() {
        let mut grid = OccupancyGrid::new(0.05, 32, 64);
        grid.cast((0.0, 0.0), (3.0, 2.0), false);
        let mut map = SemanticMap::new();
        let mut chair = Node::object("discovered_chair_0", 1.0, 1.0);
        chair.label = "chair".into();
        let mut tv = Node::object("discovered_tv_0", 2.5, 1.5);
        tv.label = "tv".into();
        map.apply(
            &DeltaBatch::new("r", 1, 0.0)
                .with(DeltaOp::AddNodes(vec![
                    Node::region("r_region_0", 0.5, 0.5),
                    chair,
                    tv,
                ]))
                .with(DeltaOp::AddConnections(vec![Connection::new(
                    "discovered_chair_0",
                    "r_region_0",
                )])),
        )
        .unwrap();
        let img = map_image(&grid, &map, &[]);
        // 64 × 64 cells, magnified 8 times (the most).
        assert_eq!(img.dimensions(), (512, 512));
        // Two markers, a visibility edge, and label text on dark plates.
        assert!(count(&img, OBJECT) >= 2 * 9, "{}", count(&img, OBJECT));
        assert!(count(&img, VISIBILITY) > 10);
        let text = count(&img, TEXT);
        assert!(text >= 40, "{text} text pixels");
        // The plates are the labels' own: "chair" has more lit pixels than "tv".
        let lit = |s: &str| -> u32 {
            s.chars()
                .map(|c| glyph(c).iter().map(|r| r.count_ones()).sum::<u32>())
                .sum()
        };
        assert_eq!(text as u32, lit("chair") + lit("tv"));
    }

    #[test]
    fn labels_step_aside_from_each_other() {
        let marker = |x: i32, y: i32| Rect {
            x: x - 4,
            y: y - 4,
            w: 9,
            h: 9,
        };
        let markers = [marker(100, 100), marker(120, 101)];
        let a = place_label((100, 100), 3, (30, 7), &markers);
        let mut placed = markers.to_vec();
        placed.push(a);
        let b = place_label((120, 101), 3, (30, 7), &placed);
        for r in [a, b] {
            assert!(
                markers.iter().all(|m| !m.overlaps(&r)),
                "{r:?} covers a marker"
            );
        }
        assert!(!a.overlaps(&b), "{a:?} {b:?}");
    }

    #[test]
    fn every_label_character_has_a_glyph() {
        let unknown = glyph('\u{1}');
        for c in "abcdefghijklmnopqrstuvwxyz0123456789_-. ,:()/'".chars() {
            assert_ne!(glyph(c), unknown, "{c:?}");
        }
    }
}
