//! Objects near roads (paper): each object mask component is placed at its pixel closest to
//! the road mask and joined to the closest region node.

use super::Result;
use super::geo::Georegistration;
use super::graph::{ObjectNode, RoadGraph, dist};
use super::raster::BinaryMask;

/// An object seen in one image: class, the chosen pixel, and its mask area in pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectSighting {
    /// Class label.
    pub label: String,
    /// The object's pixel closest to the road (continuous pixel coordinates).
    pub pixel_in_image: [f64; 2],
    /// Component area, pixels.
    pub area_px: usize,
}

/// Sightings of every component (at least `min_area_px` pixels) of each class mask. With
/// no road pixel in the image the component's pixel nearest its centroid is used.
pub fn object_sightings(
    road: &BinaryMask,
    classes: &[(String, BinaryMask)],
    min_area_px: usize,
) -> Vec<ObjectSighting> {
    let road_distance = road.distance_to_set();
    let w = road.width as usize;
    let mut out = Vec::new();
    for (label, mask) in classes {
        if mask.width != road.width || mask.height != road.height {
            continue;
        }
        for comp in mask
            .components()
            .into_iter()
            .filter(|c| c.len() >= min_area_px)
        {
            let n = comp.len() as f64;
            let cx = comp.iter().map(|&i| (i % w) as f64).sum::<f64>() / n;
            let cy = comp.iter().map(|&i| (i / w) as f64).sum::<f64>() / n;
            let from_centre =
                |i: usize| ((i % w) as f64 - cx).powi(2) + ((i / w) as f64 - cy).powi(2);
            // Closest to the road; among ties (within half a pixel), closest to the centroid,
            // so that the point does not jump along the object's edge between views.
            let best = match &road_distance {
                Some(d) => {
                    let dmin = comp.iter().map(|&i| d[i]).fold(f64::INFINITY, f64::min);
                    *comp
                        .iter()
                        .filter(|&&i| d[i] <= dmin + 0.5)
                        .min_by(|&&a, &&b| from_centre(a).total_cmp(&from_centre(b)))
                        .expect("non-empty component")
                }
                None => *comp
                    .iter()
                    .min_by(|&&a, &&b| from_centre(a).total_cmp(&from_centre(b)))
                    .expect("non-empty component"),
            };
            out.push(ObjectSighting {
                label: label.clone(),
                pixel_in_image: [(best % w) as f64 + 0.5, (best / w) as f64 + 0.5],
                area_px: comp.len(),
            });
        }
    }
    out
}

/// Adds sightings to the graph: georegistered, joined to the closest region node; a
/// sighting within `same_object_m` of an object of the same label is the same object.
/// Sightings are skipped while the graph has no region node. Returns how many were added.
pub fn add_objects(
    graph: &mut RoadGraph,
    sightings: &[ObjectSighting],
    geo: &Georegistration,
    what: &str,
    m2_per_px: f64,
    same_object_m: f64,
) -> Result<usize> {
    let mut added = 0;
    for s in sightings {
        let xy = geo.ground_from_pixel(what, s.pixel_in_image)?;
        let Some((region, _)) = graph.closest_node(xy) else {
            continue;
        };
        if graph
            .objects
            .iter()
            .any(|o| o.label == s.label && dist(o.xy, xy) <= same_object_m)
        {
            continue;
        }
        graph.objects.push(ObjectNode {
            label: s.label.clone(),
            xy,
            region,
            area_m2: s.area_px as f64 * m2_per_px,
        });
        added += 1;
    }
    Ok(added)
}
