//! Binary masks and the raster operations the road graph needs: connected components,
//! Euclidean distance transform (`raster`), morphological closing, Zhang–Suen thinning.

use models::LabelMap;

use super::{Result, UavError};

/// A binary mask, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct BinaryMask {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// `true` where set.
    pub data: Vec<bool>,
}

impl BinaryMask {
    /// An all-clear mask.
    pub fn new(width: u32, height: u32) -> Self {
        BinaryMask {
            width,
            height,
            data: vec![false; width as usize * height as usize],
        }
    }

    /// The pixels of class `class` in a label map.
    pub fn from_labels(labels: &LabelMap, class: u16) -> Self {
        BinaryMask {
            width: labels.width,
            height: labels.height,
            data: labels.labels.iter().map(|&l| l == class).collect(),
        }
    }

    /// Errors unless the mask is `width`×`height`.
    pub fn check_size(&self, what: &str, width: u32, height: u32) -> Result<()> {
        if self.width != width
            || self.height != height
            || self.data.len() != (width * height) as usize
        {
            return Err(UavError::WrongSize {
                what: what.to_string(),
                expected_w: width,
                expected_h: height,
                found_w: self.width,
                found_h: self.height,
            });
        }
        Ok(())
    }

    /// Value at (x, y); `false` outside.
    pub fn get(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as u32) < self.width
            && (y as u32) < self.height
            && self.data[y as usize * self.width as usize + x as usize]
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&b| b).count()
    }

    /// 8-connected components, each as the list of its pixel indices, largest first.
    pub fn components(&self) -> Vec<Vec<usize>> {
        let (w, h) = (self.width as i64, self.height as i64);
        let mut seen = vec![false; self.data.len()];
        let mut out = Vec::new();
        for start in 0..self.data.len() {
            if !self.data[start] || seen[start] {
                continue;
            }
            seen[start] = true;
            let mut comp = vec![start];
            let mut k = 0;
            while k < comp.len() {
                let i = comp[k];
                k += 1;
                let (x, y) = ((i as i64) % w, (i as i64) / w);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (nx, ny) = (x + dx, y + dy);
                        if nx < 0 || ny < 0 || nx >= w || ny >= h {
                            continue;
                        }
                        let j = (ny * w + nx) as usize;
                        if self.data[j] && !seen[j] {
                            seen[j] = true;
                            comp.push(j);
                        }
                    }
                }
            }
            out.push(comp);
        }
        out.sort_by_key(|c| std::cmp::Reverse(c.len()));
        out
    }

    /// The mask of its largest 8-connected component (`None` when empty).
    pub fn largest_component(&self) -> Option<BinaryMask> {
        let comps = self.components();
        let first = comps.first()?;
        let mut m = BinaryMask::new(self.width, self.height);
        for &i in first {
            m.data[i] = true;
        }
        Some(m)
    }

    /// The mask without components smaller than `min_area` pixels.
    pub fn without_small_components(&self, min_area: usize) -> BinaryMask {
        let mut m = BinaryMask::new(self.width, self.height);
        for comp in self
            .components()
            .into_iter()
            .filter(|c| c.len() >= min_area)
        {
            for i in comp {
                m.data[i] = true;
            }
        }
        m
    }

    /// The mask with holes filled: clear components smaller than `max_area` pixels that do
    /// not touch the image border (a border-touching gap may be the view's edge, not a hole).
    pub fn with_holes_filled(&self, max_area: usize) -> BinaryMask {
        let inverse = BinaryMask {
            width: self.width,
            height: self.height,
            data: self.data.iter().map(|&b| !b).collect(),
        };
        let (w, h) = (self.width as usize, self.height as usize);
        let mut out = self.clone();
        for comp in inverse.components() {
            if comp.len() >= max_area {
                continue;
            }
            let touches = comp.iter().any(|&i| {
                let (x, y) = (i % w, i / w);
                x == 0 || y == 0 || x + 1 == w || y + 1 == h
            });
            if !touches {
                for i in comp {
                    out.data[i] = true;
                }
            }
        }
        out
    }

    /// Euclidean distance (pixels) from every pixel to the nearest set pixel; `None` when no
    /// pixel is set.
    pub fn distance_to_set(&self) -> Option<Vec<f64>> {
        if !self.data.iter().any(|&b| b) {
            return None;
        }
        let (w, h) = (self.width as usize, self.height as usize);
        let d2 = raster::squared_distance_transform(|i| self.data[i], w, h);
        Some(d2.into_iter().map(|d| (d as f64).sqrt()).collect())
    }

    /// Morphological closing (dilate then erode) with a square of half-size `radius`; the
    /// square is clipped at the image border, which neither sets nor clears pixels.
    pub fn closed(&self, radius: u8) -> BinaryMask {
        if radius == 0 {
            return self.clone();
        }
        let dilated = self.dilated(radius as usize);
        // Erosion is the complement of the complement's dilation.
        let mut holes = dilated.clone();
        holes.data.iter_mut().for_each(|b| *b = !*b);
        let mut out = holes.dilated(radius as usize);
        out.data.iter_mut().for_each(|b| *b = !*b);
        out
    }

    /// Sets every pixel with a set pixel within the `(2r + 1)²` square around it: a sliding
    /// count along the rows, then along the columns.
    fn dilated(&self, r: usize) -> BinaryMask {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut rows = vec![false; w * h];
        for y in 0..h {
            let line = &self.data[y * w..(y + 1) * w];
            any_within(r, w, |x| line[x], |x, v| rows[y * w + x] = v);
        }
        let mut out = BinaryMask::new(self.width, self.height);
        for x in 0..w {
            any_within(r, h, |y| rows[y * w + x], |y, v| out.data[y * w + x] = v);
        }
        out
    }

    /// The pixels set in `self` but not in `other` (same size).
    pub fn minus(&self, other: &BinaryMask) -> BinaryMask {
        BinaryMask {
            width: self.width,
            height: self.height,
            data: self
                .data
                .iter()
                .zip(&other.data)
                .map(|(&a, &b)| a && !b)
                .collect(),
        }
    }

    /// Zhang–Suen thinning to a one-pixel-wide 8-connected skeleton.
    pub fn thinned(&self) -> BinaryMask {
        let (w, h) = (self.width as usize, self.height as usize);
        // Padded copy so neighbours never leave the buffer.
        let pw = w + 2;
        let mut img = vec![0u8; pw * (h + 2)];
        for y in 0..h {
            for x in 0..w {
                img[(y + 1) * pw + x + 1] = self.data[y * w + x] as u8;
            }
        }
        let mut active: Vec<usize> = (0..img.len()).filter(|&i| img[i] == 1).collect();
        let mut remove = Vec::new();
        loop {
            let mut changed = false;
            for step in 0..2 {
                remove.clear();
                for &i in &active {
                    if img[i] == 0 {
                        continue;
                    }
                    // P2..P9 clockwise from north.
                    let p = [
                        img[i - pw],
                        img[i - pw + 1],
                        img[i + 1],
                        img[i + pw + 1],
                        img[i + pw],
                        img[i + pw - 1],
                        img[i - 1],
                        img[i - pw - 1],
                    ];
                    let b: u8 = p.iter().sum();
                    if !(2..=6).contains(&b) {
                        continue;
                    }
                    let a = (0..8).filter(|&k| p[k] == 0 && p[(k + 1) % 8] == 1).count();
                    if a != 1 {
                        continue;
                    }
                    let ok = if step == 0 {
                        p[0] * p[2] * p[4] == 0 && p[2] * p[4] * p[6] == 0
                    } else {
                        p[0] * p[2] * p[6] == 0 && p[0] * p[4] * p[6] == 0
                    };
                    if ok {
                        remove.push(i);
                    }
                }
                for &i in &remove {
                    img[i] = 0;
                }
                changed |= !remove.is_empty();
            }
            active.retain(|&i| img[i] == 1);
            if !changed {
                break;
            }
        }
        let mut out = BinaryMask::new(self.width, self.height);
        for y in 0..h {
            for x in 0..w {
                out.data[y * w + x] = img[(y + 1) * pw + x + 1] == 1;
            }
        }
        out
    }
}

/// For each of `n` positions on a line, whether any of `get` within `r` of it (clipped to the
/// line) holds, written through `set`.
fn any_within(r: usize, n: usize, get: impl Fn(usize) -> bool, mut set: impl FnMut(usize, bool)) {
    // Set positions in the window [q - r, q + r], kept as the window slides.
    let mut count = (0..r.min(n)).filter(|&p| get(p)).count();
    for q in 0..n {
        if q + r < n && get(q + r) {
            count += 1;
        }
        if q > r && get(q - r - 1) {
            count -= 1;
        }
        set(q, count > 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_mask(w: u32, h: u32, density: u64, seed: &mut u64) -> BinaryMask {
        let mut m = BinaryMask::new(w, h);
        for b in &mut m.data {
            *seed ^= *seed << 13;
            *seed ^= *seed >> 7;
            *seed ^= *seed << 17;
            *b = *seed % 100 < density;
        }
        m
    }

    /// Closing by its definition: dilate, then erode, each over the clipped square.
    fn closed_brute_force(m: &BinaryMask, r: i64) -> BinaryMask {
        let (w, h) = (m.width as i64, m.height as i64);
        let square = |src: &BinaryMask, want: bool| {
            let mut out = BinaryMask::new(m.width, m.height);
            for y in 0..h {
                for x in 0..w {
                    let mut hit = false;
                    for dy in -r..=r {
                        for dx in -r..=r {
                            let (u, v) = (x + dx, y + dy);
                            if u >= 0 && v >= 0 && u < w && v < h {
                                hit |= src.data[(v * w + u) as usize] == want;
                            }
                        }
                    }
                    // Dilation: any set pixel; erosion: no clear pixel.
                    out.data[(y * w + x) as usize] = if want { hit } else { !hit };
                }
            }
            out
        };
        square(&square(m, true), false)
    }

    #[test]
    fn closing_equals_its_definition_on_random_masks() {
        let mut seed = 0x51ed_2701_u64;
        for case in 0..120 {
            let (w, h) = (1 + (case * 7 % 23) as u32, 1 + (case * 5 % 19) as u32);
            let m = random_mask(w, h, (case * 13 % 90) as u64, &mut seed);
            let r = 1 + (case % 4) as u8;
            assert_eq!(m.closed(r), closed_brute_force(&m, r as i64), "case {case}");
        }
    }

    #[test]
    fn distance_to_set_equals_brute_force() {
        let mut seed = 0x0bad_cafe_u64;
        let m = random_mask(31, 17, 4, &mut seed);
        let d = m.distance_to_set().unwrap();
        for (i, &got) in d.iter().enumerate() {
            let (x, y) = ((i % 31) as f64, (i / 31) as f64);
            let want = (0..m.data.len())
                .filter(|&j| m.data[j])
                .map(|j| ((j % 31) as f64 - x).hypot((j / 31) as f64 - y))
                .fold(f64::INFINITY, f64::min);
            assert_eq!(got, want, "pixel {i}");
        }
        assert_eq!(BinaryMask::new(4, 4).distance_to_set(), None);
    }
}
