//! The mission report's map (`map.png` of `basestation run` and `demo`): the common map
//! (regions, objects, drivable and visibility edges, prior regions ringed), each robot's
//! track and last position in its own colour, the nodes the report talks about named on
//! plates (inspected objects, mapped regions, failed targets), a legend and a scale bar,
//! north up.
//!
//! [`report_drawing`] lays the picture out as a list of marks in pixel coordinates (what the
//! tests read); [`ReportDrawing::rasterize`] paints them.

use std::collections::BTreeMap;

use image::{Rgb, RgbImage};
use semantic_map::{NodeKind, SemanticMap};

use super::png::{Rect, draw_text, fill, place_label, text_size};

/// An RGB colour.
pub type Rgb8 = [u8; 3];

/// Background.
pub const PAPER: Rgb8 = [250, 250, 245];
/// The 10 m grid.
pub const GRID: Rgb8 = [228, 228, 222];
/// Regions.
pub const REGION: Rgb8 = [50, 110, 240];
/// The ring around a prior-map region.
pub const PRIOR_RING: Rgb8 = [0, 0, 0];
/// Objects.
pub const OBJECT: Rgb8 = [245, 140, 20];
/// The outline of an inspected object.
pub const INSPECTED: Rgb8 = [200, 0, 0];
/// The cross on a target whose subtask failed.
pub const FAILED: Rgb8 = [120, 0, 60];
/// Drivable (region–region) edges.
pub const DRIVABLE: Rgb8 = [60, 170, 80];
/// Visibility (object–region) edges.
pub const VISIBILITY: Rgb8 = [170, 170, 170];
/// Label plates.
pub const PLATE: Rgb8 = [40, 40, 40];
/// Text on plates.
pub const PLATE_TEXT: Rgb8 = [255, 236, 150];
/// Legend and scale-bar text and the scale bar.
pub const INK: Rgb8 = [20, 20, 20];

/// The robots' colours, in name order.
pub const ROBOT_COLORS: [Rgb8; 6] = [
    [220, 40, 40],
    [150, 60, 200],
    [20, 160, 160],
    [230, 180, 0],
    [90, 90, 90],
    [200, 90, 150],
];

/// The colour of the `i`-th robot (name order).
pub fn robot_color(i: usize) -> Rgb8 {
    ROBOT_COLORS[i % ROBOT_COLORS.len()]
}

/// What the report says about a node it names on the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum NodeNote {
    /// An object a robot inspected.
    Inspected,
    /// A region a robot mapped or reached.
    Mapped,
    /// The target of a subtask that failed.
    Failed,
}

/// What the report map shows.
#[derive(Debug, Clone, Copy)]
pub struct ReportMapInput<'a> {
    /// The common map at the end.
    pub map: &'a SemanticMap,
    /// The prior map (its regions are ringed).
    pub prior: &'a SemanticMap,
    /// Each robot's track, `[x, y]` in map metres.
    pub tracks: &'a BTreeMap<String, Vec<[f64; 2]>>,
    /// The nodes to name, with what the report says about each.
    pub notes: &'a BTreeMap<String, NodeNote>,
    /// Pixels on the map area's longer side (at least 64).
    pub size: u32,
}

/// One thing painted, in pixel coordinates (y down).
#[derive(Debug, Clone, PartialEq)]
pub enum Mark {
    /// A straight line `width` pixels wide.
    Line {
        /// Start.
        from: (i64, i64),
        /// End.
        to: (i64, i64),
        /// Colour.
        color: Rgb8,
        /// Width, pixels.
        width: i64,
    },
    /// A filled disc.
    Disc {
        /// Centre.
        at: (i64, i64),
        /// Radius, pixels.
        radius: i64,
        /// Colour.
        color: Rgb8,
    },
    /// A filled square.
    Square {
        /// Centre.
        at: (i64, i64),
        /// Half the side, pixels.
        half: i64,
        /// Colour.
        color: Rgb8,
    },
    /// A filled rectangle (`x`, `y` the top left corner).
    Fill {
        /// Left.
        x: i64,
        /// Top.
        y: i64,
        /// Width.
        w: i64,
        /// Height.
        h: i64,
        /// Colour.
        color: Rgb8,
    },
    /// Text in the 5×7 bitmap font, top left at `at`.
    Text {
        /// Top left.
        at: (i64, i64),
        /// The text.
        text: String,
        /// Pixels per font pixel.
        scale: i64,
        /// Colour.
        color: Rgb8,
    },
}

/// The swatch a legend entry shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Swatch {
    /// A disc of the colour.
    Disc(Rgb8),
    /// A disc in a ring (colours: disc, ring).
    Ringed(Rgb8, Rgb8),
    /// A square of the colour.
    Square(Rgb8),
    /// A square outlined (colours: square, outline).
    Outlined(Rgb8, Rgb8),
    /// A line of the colour.
    Line(Rgb8),
    /// A cross of the colour.
    Cross(Rgb8),
}

/// One legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct LegendEntry {
    /// What it means.
    pub text: String,
    /// How it looks.
    pub swatch: Swatch,
}

/// The laid-out picture.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportDrawing {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Pixels per metre.
    pub scale: f64,
    /// The marks, painted in order.
    pub marks: Vec<Mark>,
    /// The legend entries (also drawn as marks).
    pub legend: Vec<LegendEntry>,
    /// The node names written on the map.
    pub labels: Vec<String>,
    /// The scale bar's length, metres (its pixels: `scale_bar_m * scale`).
    pub scale_bar_m: f64,
    /// The scale bar's left end, pixels.
    pub scale_bar_at: (i64, i64),
}

/// Text scale (pixels per font pixel) of labels and the legend.
const TEXT_SCALE: i64 = 2;
/// Margin around the map area, pixels.
const MARGIN: i64 = 24;
/// Height of the strip under the map with the scale bar.
const FOOTER: i64 = 48;

/// A round length (1, 2 or 5 × 10^k metres) at most `max_m`.
pub fn round_length(max_m: f64) -> f64 {
    if !(max_m.is_finite() && max_m > 0.0) {
        return 1.0;
    }
    let mut best = 0.1;
    let mut decade = 0.1;
    while decade <= max_m {
        for step in [1.0, 2.0, 5.0] {
            if step * decade <= max_m {
                best = step * decade;
            }
        }
        decade *= 10.0;
    }
    best
}

struct Frame {
    min: [f64; 2],
    scale: f64,
    map_h: i64,
}

impl Frame {
    fn px(&self, p: [f64; 2]) -> (i64, i64) {
        let x = ((p[0] - self.min[0]) * self.scale).round() as i64 + MARGIN;
        let y = MARGIN + self.map_h - ((p[1] - self.min[1]) * self.scale).round() as i64;
        (x, y)
    }
}

fn legend_entries(
    map: &SemanticMap,
    tracks: &BTreeMap<String, Vec<[f64; 2]>>,
    notes: &BTreeMap<String, NodeNote>,
) -> Vec<LegendEntry> {
    let entry = |text: &str, swatch| LegendEntry {
        text: text.to_string(),
        swatch,
    };
    let mut legend = vec![
        entry("region", Swatch::Disc(REGION)),
        entry("prior-map region", Swatch::Ringed(REGION, PRIOR_RING)),
        entry("object", Swatch::Square(OBJECT)),
    ];
    if notes.values().any(|n| *n == NodeNote::Inspected) {
        legend.push(entry(
            "inspected object",
            Swatch::Outlined(OBJECT, INSPECTED),
        ));
    }
    if notes.values().any(|n| *n == NodeNote::Failed) {
        legend.push(entry("failed target", Swatch::Cross(FAILED)));
    }
    legend.push(entry("drivable edge", Swatch::Line(DRIVABLE)));
    if map.object_connections().next().is_some() {
        legend.push(entry("seen from", Swatch::Line(VISIBILITY)));
    }
    for (i, name) in tracks.keys().enumerate() {
        legend.push(LegendEntry {
            text: format!("{name} track, end"),
            swatch: Swatch::Line(robot_color(i)),
        });
    }
    legend.push(entry("grid 10 m, north up", Swatch::Line(GRID)));
    legend
}

/// Lays out the report map (see the module documentation).
pub fn report_drawing(input: &ReportMapInput) -> ReportDrawing {
    let ReportMapInput {
        map,
        prior,
        tracks,
        notes,
        size,
    } = *input;
    let (min, max) = extent(map, tracks);
    let span = (max[0] - min[0]).max(max[1] - min[1]).max(1.0);
    let scale = f64::from(size.max(64)) / span;
    let map_w = ((max[0] - min[0]) * scale).ceil() as i64;
    let map_h = ((max[1] - min[1]) * scale).ceil() as i64;
    let frame = Frame { min, scale, map_h };
    let legend = legend_entries(map, tracks, notes);
    let line_h = 7 * TEXT_SCALE + 10;
    let legend_w = legend
        .iter()
        .map(|e| i64::from(text_size(&e.text, TEXT_SCALE as i32).0))
        .max()
        .unwrap_or(0)
        + 60;
    let legend_h = line_h * (legend.len() as i64 + 1) + 16;
    // Labels may stand right of the map's east-most markers: the legend starts beyond the
    // longest of them.
    let label_w = notes
        .keys()
        .chain(tracks.keys())
        .map(|t| i64::from(text_size(t, TEXT_SCALE as i32).0) + 16)
        .max()
        .unwrap_or(0);
    let legend_x = MARGIN + map_w + label_w + MARGIN;
    let width = legend_x + legend_w + MARGIN;
    let height = (MARGIN + map_h + FOOTER).max(MARGIN + legend_h + MARGIN);
    let mut marks = Vec::new();
    grid_marks(&frame, min, max, &mut marks);
    edge_marks(map, &frame, &mut marks);
    track_marks(tracks, &frame, &mut marks);
    node_marks(map, prior, notes, &frame, &mut marks);
    robot_marks(tracks, &frame, &mut marks);
    let labels = label_marks(map, tracks, notes, &frame, &mut marks);
    legend_marks(&legend, (legend_x, MARGIN), line_h, &mut marks);
    let bar_m = round_length(0.25 * map_w as f64 / scale);
    let scale_bar_at = (MARGIN, MARGIN + map_h + FOOTER / 2);
    scale_bar_marks(bar_m, scale, scale_bar_at, &mut marks);
    ReportDrawing {
        width: width as u32,
        height: height as u32,
        scale,
        marks,
        legend,
        labels,
        scale_bar_m: bar_m,
        scale_bar_at,
    }
}

/// The map's extent: every node and track point, 2 m of margin each side.
fn extent(map: &SemanticMap, tracks: &BTreeMap<String, Vec<[f64; 2]>>) -> ([f64; 2], [f64; 2]) {
    let mut pts: Vec<[f64; 2]> = map.nodes().map(|n| [n.position.x, n.position.y]).collect();
    pts.extend(tracks.values().flatten().copied());
    if pts.is_empty() {
        pts.push([0.0, 0.0]);
    }
    let fold =
        |f: fn(f64, f64) -> f64, start: f64, k: usize| pts.iter().map(|p| p[k]).fold(start, f);
    let min = [
        fold(f64::min, f64::INFINITY, 0) - 2.0,
        fold(f64::min, f64::INFINITY, 1) - 2.0,
    ];
    let max = [
        fold(f64::max, f64::NEG_INFINITY, 0) + 2.0,
        fold(f64::max, f64::NEG_INFINITY, 1) + 2.0,
    ];
    (min, max)
}

/// The 10 m grid over the extent.
fn grid_marks(frame: &Frame, min: [f64; 2], max: [f64; 2], marks: &mut Vec<Mark>) {
    let mut gx = (min[0] / 10.0).ceil() * 10.0;
    while gx <= max[0] {
        marks.push(Mark::Line {
            from: frame.px([gx, min[1]]),
            to: frame.px([gx, max[1]]),
            color: GRID,
            width: 1,
        });
        gx += 10.0;
    }
    let mut gy = (min[1] / 10.0).ceil() * 10.0;
    while gy <= max[1] {
        marks.push(Mark::Line {
            from: frame.px([min[0], gy]),
            to: frame.px([max[0], gy]),
            color: GRID,
            width: 1,
        });
        gy += 10.0;
    }
}

/// Object-to-region visibility (thin) under region-to-region drivable edges (thick).
fn edge_marks(map: &SemanticMap, frame: &Frame, marks: &mut Vec<Mark>) {
    let pos = |name: &str| map.node(name).map(|n| [n.position.x, n.position.y]);
    let mut line = |a: &str, b: &str, color: Rgb8, width: i64| {
        if let (Some(a), Some(b)) = (pos(a), pos(b)) {
            marks.push(Mark::Line {
                from: frame.px(a),
                to: frame.px(b),
                color,
                width,
            });
        }
    };
    for ((a, b), _) in map.object_connections() {
        line(a, b, VISIBILITY, 1);
    }
    for ((a, b), _) in map.region_connections() {
        line(a, b, DRIVABLE, 3);
    }
}

/// Each robot's driven track in its colour.
fn track_marks(tracks: &BTreeMap<String, Vec<[f64; 2]>>, frame: &Frame, marks: &mut Vec<Mark>) {
    for (i, track) in tracks.values().enumerate() {
        for w in track.windows(2) {
            marks.push(Mark::Line {
                from: frame.px(w[0]),
                to: frame.px(w[1]),
                color: robot_color(i),
                width: 2,
            });
        }
    }
}

/// Regions as discs (a ring when the prior had them), objects as squares (a frame when
/// inspected), a cross on what failed.
fn node_marks(
    map: &SemanticMap,
    prior: &SemanticMap,
    notes: &BTreeMap<String, NodeNote>,
    frame: &Frame,
    marks: &mut Vec<Mark>,
) {
    for n in map.nodes() {
        let at = frame.px([n.position.x, n.position.y]);
        match n.kind {
            NodeKind::Region => {
                if prior.contains(&n.name) {
                    marks.push(Mark::Disc {
                        at,
                        radius: 8,
                        color: PRIOR_RING,
                    });
                }
                marks.push(Mark::Disc {
                    at,
                    radius: 5,
                    color: REGION,
                });
            }
            NodeKind::Object => {
                if notes.get(&n.name) == Some(&NodeNote::Inspected) {
                    marks.push(Mark::Square {
                        at,
                        half: 8,
                        color: INSPECTED,
                    });
                }
                marks.push(Mark::Square {
                    at,
                    half: 5,
                    color: OBJECT,
                });
            }
        }
        if notes.get(&n.name) == Some(&NodeNote::Failed) {
            marks.extend(cross(at, 7, FAILED));
        }
    }
}

/// Each robot where its track ends.
fn robot_marks(tracks: &BTreeMap<String, Vec<[f64; 2]>>, frame: &Frame, marks: &mut Vec<Mark>) {
    for (i, track) in tracks.values().enumerate() {
        if let Some(last) = track.last() {
            marks.push(Mark::Disc {
                at: frame.px(*last),
                radius: 7,
                color: robot_color(i),
            });
        }
    }
}

fn cross(at: (i64, i64), r: i64, color: Rgb8) -> [Mark; 2] {
    [
        Mark::Line {
            from: (at.0 - r, at.1 - r),
            to: (at.0 + r, at.1 + r),
            color,
            width: 3,
        },
        Mark::Line {
            from: (at.0 - r, at.1 + r),
            to: (at.0 + r, at.1 - r),
            color,
            width: 3,
        },
    ]
}

/// Plates with the names of the nodes the report talks about and of the robots at their
/// tracks' ends, each placed off the markers and the plates before it.
fn label_marks(
    map: &SemanticMap,
    tracks: &BTreeMap<String, Vec<[f64; 2]>>,
    notes: &BTreeMap<String, NodeNote>,
    frame: &Frame,
    marks: &mut Vec<Mark>,
) -> Vec<String> {
    let mut wanted: Vec<((i64, i64), String)> = Vec::new();
    for name in notes.keys() {
        if let Some(n) = map.node(name) {
            wanted.push((frame.px([n.position.x, n.position.y]), name.clone()));
        }
    }
    for (name, track) in tracks {
        if let Some(last) = track.last() {
            wanted.push((frame.px(*last), name.clone()));
        }
    }
    let half = 8;
    let mut placed: Vec<Rect> = wanted
        .iter()
        .map(|(c, _)| Rect {
            x: c.0 as i32 - half - 1,
            y: c.1 as i32 - half - 1,
            w: 2 * half + 3,
            h: 2 * half + 3,
        })
        .collect();
    let mut labels = Vec::new();
    for (c, text) in &wanted {
        let size = text_size(text, TEXT_SCALE as i32);
        let rect = place_label((c.0 as i32, c.1 as i32), half, size, &placed);
        marks.push(Mark::Fill {
            x: i64::from(rect.x),
            y: i64::from(rect.y),
            w: i64::from(rect.w),
            h: i64::from(rect.h),
            color: PLATE,
        });
        marks.push(Mark::Text {
            at: (i64::from(rect.x) + 2, i64::from(rect.y) + 2),
            text: text.clone(),
            scale: TEXT_SCALE,
            color: PLATE_TEXT,
        });
        placed.push(rect);
        labels.push(text.clone());
    }
    labels
}

fn legend_marks(legend: &[LegendEntry], at: (i64, i64), line_h: i64, marks: &mut Vec<Mark>) {
    marks.push(Mark::Text {
        at: (at.0, at.1),
        text: "legend".into(),
        scale: TEXT_SCALE,
        color: INK,
    });
    for (i, e) in legend.iter().enumerate() {
        let y = at.1 + line_h * (i as i64 + 1);
        let centre = (at.0 + 14, y + 7);
        match e.swatch {
            Swatch::Disc(c) => marks.push(Mark::Disc {
                at: centre,
                radius: 5,
                color: c,
            }),
            Swatch::Ringed(c, ring) => {
                marks.push(Mark::Disc {
                    at: centre,
                    radius: 8,
                    color: ring,
                });
                marks.push(Mark::Disc {
                    at: centre,
                    radius: 5,
                    color: c,
                });
            }
            Swatch::Square(c) => marks.push(Mark::Square {
                at: centre,
                half: 5,
                color: c,
            }),
            Swatch::Outlined(c, outline) => {
                marks.push(Mark::Square {
                    at: centre,
                    half: 8,
                    color: outline,
                });
                marks.push(Mark::Square {
                    at: centre,
                    half: 5,
                    color: c,
                });
            }
            Swatch::Line(c) => marks.push(Mark::Line {
                from: (centre.0 - 12, centre.1),
                to: (centre.0 + 12, centre.1),
                color: c,
                width: 3,
            }),
            Swatch::Cross(c) => marks.extend(cross(centre, 7, c)),
        }
        marks.push(Mark::Text {
            at: (at.0 + 40, y),
            text: e.text.clone(),
            scale: TEXT_SCALE,
            color: INK,
        });
    }
}

fn scale_bar_marks(metres: f64, scale: f64, at: (i64, i64), marks: &mut Vec<Mark>) {
    let len = (metres * scale).round() as i64;
    marks.push(Mark::Fill {
        x: at.0,
        y: at.1 - 2,
        w: len + 1,
        h: 5,
        color: INK,
    });
    for x in [at.0, at.0 + len] {
        marks.push(Mark::Fill {
            x: x - 1,
            y: at.1 - 8,
            w: 3,
            h: 17,
            color: INK,
        });
    }
    let text = if metres >= 1.0 {
        format!("{metres:.0} m")
    } else {
        format!("{metres} m")
    };
    marks.push(Mark::Text {
        at: (at.0 + len + 10, at.1 - 7),
        text,
        scale: TEXT_SCALE,
        color: INK,
    });
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb8) {
    if x >= 0 && y >= 0 && x < i64::from(img.width()) && y < i64::from(img.height()) {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

impl ReportDrawing {
    /// Paints the marks in order.
    pub fn rasterize(&self) -> RgbImage {
        let mut img = RgbImage::from_pixel(self.width.max(1), self.height.max(1), Rgb(PAPER));
        for m in &self.marks {
            match m {
                Mark::Line {
                    from,
                    to,
                    color,
                    width,
                } => {
                    let steps = (to.0 - from.0).abs().max((to.1 - from.1).abs()).max(1);
                    for i in 0..=steps {
                        let x = from.0 + (to.0 - from.0) * i / steps;
                        let y = from.1 + (to.1 - from.1) * i / steps;
                        for dx in -(width / 2)..=(width / 2) {
                            for dy in -(width / 2)..=(width / 2) {
                                put(&mut img, x + dx, y + dy, *color);
                            }
                        }
                    }
                }
                Mark::Disc { at, radius, color } => {
                    for dx in -radius..=*radius {
                        for dy in -radius..=*radius {
                            if dx * dx + dy * dy <= radius * radius {
                                put(&mut img, at.0 + dx, at.1 + dy, *color);
                            }
                        }
                    }
                }
                Mark::Square { at, half, color } => {
                    for dx in -half..=*half {
                        for dy in -half..=*half {
                            put(&mut img, at.0 + dx, at.1 + dy, *color);
                        }
                    }
                }
                Mark::Fill { x, y, w, h, color } => fill(
                    &mut img,
                    Rect {
                        x: *x as i32,
                        y: *y as i32,
                        w: *w as i32,
                        h: *h as i32,
                    },
                    *color,
                ),
                Mark::Text {
                    at,
                    text,
                    scale,
                    color,
                } => draw_text(
                    &mut img,
                    (at.0 as i32, at.1 as i32),
                    text,
                    *scale as i32,
                    *color,
                ),
            }
        }
        img
    }
}

/// The report map as an image.
pub fn report_map(input: &ReportMapInput) -> RgbImage {
    report_drawing(input).rasterize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use semantic_map::{Connection, DeltaBatch, DeltaOp, Node};

    fn site() -> SemanticMap {
        let mut map = SemanticMap::new();
        let mut barrel = Node::object("chemical_barrel_1", 40.0, 30.0);
        barrel.label = "chemical barrel".into();
        map.apply(
            &DeltaBatch::new("r", 1, 0.0)
                .with(DeltaOp::AddNodes(vec![
                    Node::region("ground_1", 0.0, 0.0),
                    Node::region("ground_2", 40.0, 20.0),
                    Node::region("terrain_1", 80.0, 0.0),
                    barrel,
                ]))
                .with(DeltaOp::AddConnections(vec![
                    Connection::new("ground_1", "ground_2"),
                    Connection::new("chemical_barrel_1", "ground_2"),
                ])),
        )
        .unwrap();
        map
    }

    fn input<'a>(
        map: &'a SemanticMap,
        tracks: &'a BTreeMap<String, Vec<[f64; 2]>>,
        notes: &'a BTreeMap<String, NodeNote>,
    ) -> ReportMapInput<'a> {
        ReportMapInput {
            map,
            prior: map,
            tracks,
            notes,
            size: 400,
        }
    }

    #[test]
    fn round_lengths() {
        assert_eq!(round_length(27.0), 20.0);
        assert_eq!(round_length(9.9), 5.0);
        assert_eq!(round_length(100.0), 100.0);
        assert_eq!(round_length(0.0), 1.0);
    }

    #[test]
    fn the_drawing_names_the_nodes_and_has_a_legend_and_a_scale_bar() {
        let map = site();
        let tracks = BTreeMap::from([("spot_1".to_string(), vec![[0.0, 0.0], [38.0, 19.0]])]);
        let notes = BTreeMap::from([
            ("chemical_barrel_1".to_string(), NodeNote::Inspected),
            ("terrain_1".to_string(), NodeNote::Failed),
        ]);
        let d = report_drawing(&input(&map, &tracks, &notes));
        assert_eq!(d.labels, ["chemical_barrel_1", "terrain_1", "spot_1"]);
        let texts: Vec<&str> = d.legend.iter().map(|e| e.text.as_str()).collect();
        for t in [
            "region",
            "prior-map region",
            "object",
            "inspected object",
            "failed target",
            "drivable edge",
            "seen from",
            "spot_1 track, end",
        ] {
            assert!(texts.contains(&t), "{t} missing from {texts:?}");
        }
        // The map spans 84 m over 400 px: a quarter of it is 21 m, the bar 20 m.
        assert_eq!(d.scale_bar_m, 20.0);
        let bar_px = (20.0 * d.scale).round() as i64;
        assert!(d.marks.contains(&Mark::Text {
            at: (d.scale_bar_at.0 + bar_px + 10, d.scale_bar_at.1 - 7),
            text: "20 m".into(),
            scale: TEXT_SCALE,
            color: INK,
        }));
        // Every label is a plate with its text, every legend entry has its text.
        for l in &d.labels {
            assert!(
                d.marks
                    .iter()
                    .any(|m| matches!(m, Mark::Text { text, .. } if text == l))
            );
        }
        for t in &texts {
            assert!(
                d.marks
                    .iter()
                    .any(|m| matches!(m, Mark::Text { text, .. } if text == t))
            );
        }
    }

    #[test]
    fn the_pixels_hold_the_scale_bar_the_legend_and_the_labels() {
        let map = site();
        let tracks = BTreeMap::new();
        let notes = BTreeMap::from([("chemical_barrel_1".to_string(), NodeNote::Inspected)]);
        let d = report_drawing(&input(&map, &tracks, &notes));
        let img = d.rasterize();
        assert_eq!(img.dimensions(), (d.width, d.height));
        // The scale bar: a run of ink as long as the bar along its row.
        let (x0, y) = d.scale_bar_at;
        let bar_px = (d.scale_bar_m * d.scale).round() as i64;
        let run = (x0..=x0 + bar_px)
            .filter(|x| img.get_pixel(*x as u32, y as u32).0 == INK)
            .count() as i64;
        assert_eq!(run, bar_px + 1);
        // Legend text right of the map area, plate text on the map area.
        let map_right = MARGIN + ((84.0 * d.scale).ceil() as i64) + MARGIN;
        let ink_right = img
            .enumerate_pixels()
            .filter(|(x, _, p)| i64::from(*x) >= map_right && p.0 == INK)
            .count();
        assert!(ink_right > 200, "{ink_right} legend pixels");
        let plate_text = img.pixels().filter(|p| p.0 == PLATE_TEXT).count();
        assert!(plate_text > 100, "{plate_text} label pixels");
        assert!(img.pixels().any(|p| p.0 == INSPECTED));
    }
}
