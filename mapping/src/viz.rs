//! Drawing the semantic map for RViz and Foxglove: a `visualization_msgs/MarkerArray` with
//! region spheres, object cubes, traversable and visibility edges as line lists, text labels
//! and robot locations; and recording it into an MCAP file with ROS 2 schemas. The map image
//! with labelled objects (`map.png`) is [`map_image`]; the mission report's map, with the
//! robots' tracks, named nodes, a legend and a scale bar, is [`report_map`].

mod png;
pub mod report_map;

pub use png::{MIN_SIDE, map_image};
pub use report_map::{NodeNote, ReportMapInput, report_drawing, report_map};

use std::path::Path;

use bags::msgs::{
    MARKER_CUBE, MARKER_DELETEALL, MARKER_LINE_LIST, MARKER_SPHERE, MARKER_TEXT_VIEW_FACING,
};
use bags::{
    BagError, ColorRgba, Header, Marker, MarkerArray, McapWriter, Point, Pose, Time, Vector3,
};

use semantic_map::{EdgeKind, Node, SemanticMap};

/// The topic [`write_map_mcap`] records on.
pub const MAP_MARKERS_TOPIC: &str = "/semantic_map/markers";

/// Colours and sizes of the drawing.
#[derive(Debug, Clone)]
pub struct VizStyle {
    /// Region sphere colour.
    pub region: ColorRgba,
    /// Object cube colour.
    pub object: ColorRgba,
    /// Region–region (traversable) edge colour.
    pub traversable: ColorRgba,
    /// Object–region (visibility) edge colour.
    pub visibility: ColorRgba,
    /// Label colour.
    pub label: ColorRgba,
    /// Region sphere diameter (m).
    pub region_size: f64,
    /// Object cube edge (m).
    pub object_size: f64,
    /// Label text height (m).
    pub text_size: f64,
}

impl Default for VizStyle {
    fn default() -> Self {
        let c = |r, g, b, a| ColorRgba { r, g, b, a };
        VizStyle {
            region: c(0.2, 0.45, 0.95, 0.9),
            object: c(0.95, 0.55, 0.1, 0.9),
            traversable: c(0.2, 0.8, 0.3, 1.0),
            visibility: c(0.6, 0.6, 0.6, 0.6),
            label: c(1.0, 1.0, 1.0, 1.0),
            region_size: 0.8,
            object_size: 0.6,
            text_size: 0.5,
        }
    }
}

fn at(n: &Node) -> Point {
    Point {
        x: n.position.x,
        y: n.position.y,
        z: n.position.z.unwrap_or(0.0),
    }
}

/// The markers that draw `map` in frame `frame_id` at `stamp_ns`: first a DELETEALL (so a
/// replay shows only the latest map), then namespaces `regions`, `objects`, `traversable`,
/// `visibility`, `labels` and `robots`.
pub fn map_markers(
    map: &SemanticMap,
    frame_id: &str,
    stamp_ns: u64,
    style: &VizStyle,
) -> MarkerArray {
    let header = Header {
        stamp: Time::from_nanos(stamp_ns),
        frame_id: frame_id.to_string(),
    };
    let base = |ns: &str, id: i32, marker_type: i32| Marker {
        header: header.clone(),
        ns: ns.to_string(),
        id,
        marker_type,
        ..Default::default()
    };
    let mut markers = vec![Marker {
        action: MARKER_DELETEALL,
        ..base("", 0, 0)
    }];
    let mut labels = Vec::new();
    for (i, n) in map.regions().enumerate() {
        let s = style.region_size;
        markers.push(Marker {
            pose: Pose {
                position: at(n),
                ..Default::default()
            },
            scale: Vector3 { x: s, y: s, z: s },
            color: style.region,
            ..base("regions", i as i32, MARKER_SPHERE)
        });
        labels.push(n);
    }
    for (i, n) in map.objects().enumerate() {
        let s = style.object_size;
        markers.push(Marker {
            pose: Pose {
                position: at(n),
                ..Default::default()
            },
            scale: Vector3 { x: s, y: s, z: s },
            color: style.object,
            ..base("objects", i as i32, MARKER_CUBE)
        });
        labels.push(n);
    }
    let mut lines = |ns: &str, id: i32, kind: EdgeKind, color: ColorRgba, width: f64| {
        let edges: Vec<_> = match kind {
            EdgeKind::Traversable => map.region_connections().collect(),
            EdgeKind::Visibility => map.object_connections().collect(),
        };
        let mut points = Vec::with_capacity(edges.len() * 2);
        for ((a, b), _) in edges {
            if let (Some(a), Some(b)) = (map.node(a), map.node(b)) {
                points.push(at(a));
                points.push(at(b));
            }
        }
        if !points.is_empty() {
            markers.push(Marker {
                pose: Pose::default(),
                scale: Vector3 {
                    x: width,
                    y: 0.0,
                    z: 0.0,
                },
                color,
                points,
                ..base(ns, id, MARKER_LINE_LIST)
            });
        }
    };
    lines(
        "traversable",
        0,
        EdgeKind::Traversable,
        style.traversable,
        0.08,
    );
    lines(
        "visibility",
        0,
        EdgeKind::Visibility,
        style.visibility,
        0.03,
    );
    for (i, n) in labels.into_iter().enumerate() {
        let mut p = at(n);
        p.z += style.region_size.max(style.object_size);
        let text = if n.label.is_empty() {
            n.name.clone()
        } else {
            n.label.clone()
        };
        markers.push(Marker {
            pose: Pose {
                position: p,
                ..Default::default()
            },
            scale: Vector3 {
                x: 0.0,
                y: 0.0,
                z: style.text_size,
            },
            color: style.label,
            text,
            ..base("labels", i as i32, MARKER_TEXT_VIEW_FACING)
        });
    }
    for (i, (robot, region)) in map.robot_locations().into_iter().enumerate() {
        let Some(node) = region.and_then(|r| map.node(r)) else {
            continue;
        };
        let mut p = at(node);
        p.z += 2.0 * style.region_size.max(style.object_size);
        markers.push(Marker {
            pose: Pose {
                position: p,
                ..Default::default()
            },
            scale: Vector3 {
                x: 0.0,
                y: 0.0,
                z: style.text_size,
            },
            color: style.traversable,
            text: format!("robot {robot}"),
            ..base("robots", i as i32, MARKER_TEXT_VIEW_FACING)
        });
    }
    MarkerArray { markers }
}

/// Records `map` into an MCAP file at `path` as one MarkerArray on [`MAP_MARKERS_TOPIC`].
pub fn write_map_mcap(
    map: &SemanticMap,
    path: &Path,
    frame_id: &str,
    stamp_ns: u64,
) -> Result<(), BagError> {
    let mut w = McapWriter::create(path)?;
    w.write(
        MAP_MARKERS_TOPIC,
        stamp_ns,
        &map_markers(map, frame_id, stamp_ns, &VizStyle::default()),
    )?;
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use bags::{Bag, MessageFilter};

    #[test]
    fn real_prior_map_draws_and_reads_back() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/priors/perch.json");
        if !p.exists() {
            eprintln!("SKIP: prior map {} is missing", p.display());
            assert!(
                std::env::var_os("SPINE_REQUIRE_DATA").is_none_or(|v| v != "1"),
                "SPINE_REQUIRE_DATA=1: a required test input is missing (the SKIP line above names it)"
            );
            return;
        }
        let map = semantic_map::read_prior_map_file(&p).unwrap();
        let arr = map_markers(&map, "map", 5, &VizStyle::default());
        let ns = |n: &str| arr.markers.iter().filter(|m| m.ns == n).count();
        assert_eq!(ns("regions"), map.regions().count());
        assert_eq!(ns("objects"), map.objects().count());
        assert_eq!(ns("labels"), map.nodes().count());
        let lines: usize = arr
            .markers
            .iter()
            .filter(|m| m.ns == "traversable")
            .map(|m| m.points.len())
            .sum();
        assert_eq!(lines, 2 * map.region_connections().count());
        let vis: usize = arr
            .markers
            .iter()
            .filter(|m| m.ns == "visibility")
            .map(|m| m.points.len())
            .sum();
        assert_eq!(vis, 2 * map.object_connections().count());
        let region = map.regions().next().unwrap();
        let label = arr
            .markers
            .iter()
            .find(|m| m.ns == "labels" && m.id == 0)
            .unwrap();
        assert_eq!(
            label.text,
            if region.label.is_empty() {
                region.name.clone()
            } else {
                region.label.clone()
            }
        );

        let dir = std::env::temp_dir().join(format!("viz_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("map.mcap");
        write_map_mcap(&map, &out, "map", 5).unwrap();
        let bag = Bag::open(&out).unwrap();
        assert!(bag.errors().is_empty(), "{:?}", bag.errors());
        let t = bag.topic(MAP_MARKERS_TOPIC).unwrap();
        assert_eq!(t.type_name, "visualization_msgs/msg/MarkerArray");
        let m = bag
            .messages(&MessageFilter::all())
            .next()
            .unwrap()
            .decode_as::<MarkerArray>()
            .unwrap();
        assert_eq!(m, arr);
        std::fs::remove_dir_all(&dir).ok();
    }
}
