//! The paper's incremental road graph: per image, the largest road segment gives one region
//! node at its pixel furthest from the other classes; the node joins the closest existing
//! road node when that one is within the join radius, otherwise the previous node.

use super::Result;
use super::geo::Georegistration;
use super::graph::{RoadGraph, RoadNode, RoadNodeKind};
use super::raster::BinaryMask;

/// Settings of [`PaperGraph`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperParams {
    /// A new node joins the closest existing node within this distance (metres).
    pub join_radius_m: f64,
    /// Road segments smaller than this (pixels) are ignored.
    pub min_road_area_px: usize,
}

impl Default for PaperParams {
    fn default() -> Self {
        PaperParams {
            join_radius_m: 25.0,
            min_road_area_px: 50,
        }
    }
}

/// The incremental builder.
#[derive(Debug, Clone, Default)]
pub struct PaperGraph {
    /// The graph so far.
    pub graph: RoadGraph,
    /// Settings.
    pub params: PaperParams,
    previous: Option<usize>,
}

/// The pixel of `road`'s largest segment furthest from `others` (continuous coordinates);
/// `None` when the segment is missing or smaller than `min_area`. With no `others` pixel
/// at all, distance to the image border is used instead.
pub fn furthest_road_pixel(
    road: &BinaryMask,
    others: &BinaryMask,
    min_area: usize,
) -> Option<[f64; 2]> {
    let comps = road.components();
    let largest = comps.first().filter(|c| c.len() >= min_area.max(1))?;
    let w = road.width as usize;
    let h = road.height as usize;
    let d = others.distance_to_set();
    let score = |i: usize| match &d {
        Some(d) => d[i],
        None => {
            let (x, y) = (i % w, i / w);
            x.min(y).min(w - 1 - x).min(h - 1 - y) as f64
        }
    };
    let best = *largest
        .iter()
        .max_by(|&&a, &&b| score(a).total_cmp(&score(b)).then(b.cmp(&a)))
        .expect("non-empty");
    Some([(best % w) as f64 + 0.5, (best / w) as f64 + 0.5])
}

impl PaperGraph {
    /// A builder with these settings.
    pub fn new(params: PaperParams) -> Self {
        PaperGraph {
            params,
            ..Default::default()
        }
    }

    /// Processes one image: `road` and `others` (pixels of every non-road class, background
    /// included) in image pixels, `geo` its georegistration. Returns the new node, or `None`
    /// when the image has no road segment large enough.
    pub fn add_image(
        &mut self,
        what: &str,
        footprint: usize,
        road: &BinaryMask,
        others: &BinaryMask,
        geo: &Georegistration,
    ) -> Result<Option<usize>> {
        road.check_size(what, geo.intrinsics.width, geo.intrinsics.height)?;
        others.check_size(what, geo.intrinsics.width, geo.intrinsics.height)?;
        let Some(pixel) = furthest_road_pixel(road, others, self.params.min_road_area_px) else {
            return Ok(None);
        };
        let xy = geo.ground_from_pixel(what, pixel)?;
        let closest = self.graph.closest_node(xy);
        let id = self.graph.nodes.len();
        self.graph.nodes.push(RoadNode {
            xy,
            kind: RoadNodeKind::Road,
            observations: 1,
            first_footprint: footprint,
        });
        match closest {
            Some((c, d)) if d <= self.params.join_radius_m => {
                self.graph.connect(id, c);
            }
            _ => {
                if let Some(p) = self.previous {
                    self.graph.connect(id, p);
                }
            }
        }
        self.previous = Some(id);
        Ok(Some(id))
    }
}
