//! Drawing the occupancy grid, the driven path and the region graph as an RGB image
//! (free white, occupied black, unknown grey, path red, edges green, regions blue).

use image::{Rgb, RgbImage};

use super::grid::{CellState, OccupancyGrid};
use super::mapper::PathSample;
use semantic_map::map::SemanticMap;

/// Largest image side, pixels; larger grids are drawn with several cells a pixel.
pub const MAX_SIDE: u32 = 2400;

/// Where map coordinates land in the image of [`render_map`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelFrame {
    /// Lowest grid cell drawn (x, y).
    pub lo: (i32, i32),
    /// Highest grid cell drawn (x, y).
    pub hi: (i32, i32),
    /// Grid cells per pixel side.
    pub scale: u32,
    /// Grid cell size, metres.
    pub cell: f64,
}

impl PixelFrame {
    /// The frame covering the tiles of `grid` in memory plus every node of `map`; `None`
    /// for an empty grid.
    pub fn of(grid: &OccupancyGrid, map: &SemanticMap) -> Option<Self> {
        let (mut lo, mut hi) = grid.bounds()?;
        for n in map.nodes() {
            let cell = grid.cell_of(n.position.x, n.position.y);
            lo = (lo.0.min(cell.0), lo.1.min(cell.1));
            hi = (hi.0.max(cell.0), hi.1.max(cell.1));
        }
        let (wc, hc) = ((hi.0 - lo.0 + 1) as u32, (hi.1 - lo.1 + 1) as u32);
        let scale = wc.max(hc).div_ceil(MAX_SIDE).max(1);
        Some(PixelFrame {
            lo,
            hi,
            scale,
            cell: grid.cell_size(),
        })
    }

    /// Image size, pixels.
    pub fn size(&self) -> (u32, u32) {
        let (wc, hc) = (
            (self.hi.0 - self.lo.0 + 1) as u32,
            (self.hi.1 - self.lo.1 + 1) as u32,
        );
        (wc.div_ceil(self.scale), hc.div_ceil(self.scale))
    }

    /// The pixel (continuous) of map point (x, y); north (+y) is up.
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        (
            (x / self.cell - self.lo.0 as f64) / self.scale as f64,
            (self.hi.1 as f64 + 1.0 - y / self.cell) / self.scale as f64,
        )
    }
}

/// Draws `grid`, `path` and the regions and region edges of `map` in [`PixelFrame::of`];
/// north (+y) is up. An empty grid gives a 1×1 grey image.
pub fn render_map(grid: &OccupancyGrid, map: &SemanticMap, path: &[PathSample]) -> RgbImage {
    let c = grid.cell_size();
    let Some(frame) = PixelFrame::of(grid, map) else {
        return RgbImage::from_pixel(1, 1, Rgb([128, 128, 128]));
    };
    let (lo, hi, scale) = (frame.lo, frame.hi, frame.scale);
    let (w, h) = frame.size();
    let mut img = RgbImage::from_pixel(w, h, Rgb([160, 160, 160]));
    // Per pixel: occupied wins over free over unknown among its cells.
    for py in 0..h {
        for px in 0..w {
            let mut s = CellState::Unknown;
            'cells: for dy in 0..scale {
                for dx in 0..scale {
                    let cx = lo.0 + (px * scale + dx) as i32;
                    let cy = hi.1 - (py * scale + dy) as i32;
                    match grid.state((cx, cy)) {
                        CellState::Occupied => {
                            s = CellState::Occupied;
                            break 'cells;
                        }
                        CellState::Free => s = CellState::Free,
                        CellState::Unknown => {}
                    }
                }
            }
            let col = match s {
                CellState::Occupied => [0, 0, 0],
                CellState::Free => [255, 255, 255],
                CellState::Unknown => [160, 160, 160],
            };
            img.put_pixel(px, py, Rgb(col));
        }
    }
    let to_px = |x: f64, y: f64| frame.to_px(x, y);
    let dot = |img: &mut RgbImage, p: (f64, f64), r: i32, col: [u8; 3]| {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy > r * r {
                    continue;
                }
                let (x, y) = (p.0 as i32 + dx, p.1 as i32 + dy);
                if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
                    img.put_pixel(x as u32, y as u32, Rgb(col));
                }
            }
        }
    };
    let line = |img: &mut RgbImage, a: (f64, f64), b: (f64, f64), col: [u8; 3]| {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for k in 0..=n {
            let t = k as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
                img.put_pixel(x as u32, y as u32, Rgb(col));
            }
        }
    };
    for win in path.windows(2) {
        line(
            &mut img,
            to_px(win[0].pos.0, win[0].pos.1),
            to_px(win[1].pos.0, win[1].pos.1),
            [230, 40, 40],
        );
    }
    for ((a, b), _) in map.region_connections() {
        if let (Some(a), Some(b)) = (map.node(a), map.node(b)) {
            line(
                &mut img,
                to_px(a.position.x, a.position.y),
                to_px(b.position.x, b.position.y),
                [20, 170, 40],
            );
        }
    }
    let r = ((0.15 / c) / scale as f64).round().clamp(1.0, 4.0) as i32;
    for n in map.regions() {
        dot(
            &mut img,
            to_px(n.position.x, n.position.y),
            r,
            [30, 70, 230],
        );
    }
    img
}
