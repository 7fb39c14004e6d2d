//! World files: terrain polygons over a default class, buildings with heights, objects with
//! the attributes a VLM would report, dynamic hazards, a GPS origin, a start pose and a tour.
//! The format is documented in `sim/README.md`; [`WorldSpec::from_json`] checks every rule and
//! names the offending entry.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use serde::Deserialize;

use crate::error::SimError;
use crate::geom::{self, P2};

/// A terrain class of the world raster.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TerrainClass {
    /// Paved road: flat, fast.
    Road,
    /// Sidewalk: flat, a curb above the road.
    Sidewalk,
    /// Grass: slightly bumpy.
    Grass,
    /// Rough terrain: bumpy; only rough-terrain platforms drive on it.
    Rough,
    /// A building footprint: solid up to its height.
    Building,
    /// Water: no platform drives on it; LiDAR gets no return from it.
    Water,
}

impl TerrainClass {
    /// All classes, in label-id order.
    pub const ALL: [TerrainClass; 6] = [
        TerrainClass::Road,
        TerrainClass::Sidewalk,
        TerrainClass::Grass,
        TerrainClass::Rough,
        TerrainClass::Building,
        TerrainClass::Water,
    ];

    /// The name used in world files and truth maps (`road`, `rough`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            TerrainClass::Road => "road",
            TerrainClass::Sidewalk => "sidewalk",
            TerrainClass::Grass => "grass",
            TerrainClass::Rough => "rough",
            TerrainClass::Building => "building",
            TerrainClass::Water => "water",
        }
    }

    /// Parses a class name (exact, lowercase).
    pub fn parse(name: &str) -> Option<TerrainClass> {
        TerrainClass::ALL.into_iter().find(|c| c.as_str() == name)
    }

    /// The pixel value in overhead label images (1–6; 0 is outside the world, 7 an object).
    pub fn label_id(self) -> u8 {
        TerrainClass::ALL
            .iter()
            .position(|&c| c == self)
            .map_or(0, |i| i as u8 + 1)
    }

    /// `true` for ground any ground platform could stand on (not building, not water).
    pub fn is_ground(self) -> bool {
        !matches!(self, TerrainClass::Building | TerrainClass::Water)
    }

    /// A display colour (RGB) for rendered images.
    pub fn color(self) -> [u8; 3] {
        match self {
            TerrainClass::Road => [90, 90, 95],
            TerrainClass::Sidewalk => [170, 170, 160],
            TerrainClass::Grass => [70, 140, 60],
            TerrainClass::Rough => [130, 100, 60],
            TerrainClass::Building => [180, 80, 70],
            TerrainClass::Water => [50, 90, 180],
        }
    }
}

impl fmt::Display for TerrainClass {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Label id of objects and hazards in overhead label images.
pub const OBJECT_LABEL_ID: u8 = 7;

/// A terrain polygon.
#[derive(Debug, Clone)]
pub struct Area {
    /// Unique name.
    pub name: String,
    /// Its class.
    pub class: TerrainClass,
    /// Footprint vertices (either orientation, simple).
    pub polygon: Vec<P2>,
    /// Roof height for buildings, metres (0 for other classes).
    pub height: f64,
}

/// An object of the world: a box with a label, description and VLM attributes.
#[derive(Debug, Clone)]
pub struct Object {
    /// Unique name (a valid map node name: `chemical_barrel_1`).
    pub name: String,
    /// Class label (`chemical barrel`, `car`, `person`).
    pub label: String,
    /// Centre of the footprint, metres.
    pub position: P2,
    /// Length (along `yaw`), width and height, metres.
    pub size: [f64; 3],
    /// Heading of the length axis, radians from east.
    pub yaw: f64,
    /// Free-text description (what a VLM would caption).
    pub description: String,
    /// Attributes a VLM would report (`condition: leaking`).
    pub attributes: BTreeMap<String, serde_json::Value>,
    /// Footprint corners.
    pub corners: Vec<P2>,
}

/// A dynamic hazard: an obstacle that exists from `from` (until `until`) seconds of sim time,
/// e.g. a passage blocked by debris.
#[derive(Debug, Clone)]
pub struct Hazard {
    /// Unique name.
    pub name: String,
    /// Class label (`debris`, `fallen tree`).
    pub label: String,
    /// Footprint.
    pub polygon: Vec<P2>,
    /// Height, metres.
    pub height: f64,
    /// First second it exists.
    pub from: f64,
    /// The second it disappears, if it does.
    pub until: Option<f64>,
    /// Free-text description.
    pub description: String,
}

impl Hazard {
    /// `true` when the hazard exists at sim time `t` seconds.
    pub fn active(&self, t: f64) -> bool {
        t >= self.from && self.until.is_none_or(|u| t < u)
    }
}

/// The WGS-84 point at the world's origin (ENU x east, y north).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsOrigin {
    /// Latitude, degrees.
    pub latitude: f64,
    /// Longitude, degrees.
    pub longitude: f64,
    /// Altitude, metres.
    #[serde(default)]
    pub altitude: f64,
}

impl Default for GpsOrigin {
    fn default() -> Self {
        GpsOrigin {
            latitude: 39.9522,
            longitude: -75.1932,
            altitude: 10.0,
        }
    }
}

impl GpsOrigin {
    /// Latitude and longitude (degrees) of ENU point `(x, y)`, local tangent-plane
    /// approximation (good to centimetres over a few kilometres).
    pub fn to_lat_lon(&self, x: f64, y: f64) -> (f64, f64) {
        const R: f64 = 6_378_137.0;
        let lat = self.latitude + (y / R).to_degrees();
        let lon = self.longitude + (x / (R * self.latitude.to_radians().cos())).to_degrees();
        (lat, lon)
    }
}

/// A validated world with its terrain raster.
#[derive(Debug, Clone)]
pub struct WorldSpec {
    /// Name (`triage_park`).
    pub name: String,
    /// One-line description.
    pub description: String,
    /// GPS origin of the ENU frame.
    pub gps_origin: GpsOrigin,
    /// `[min_x, min_y]` and `[max_x, max_y]`, metres.
    pub bounds: [P2; 2],
    /// Raster cell size, metres.
    pub cell_size: f64,
    /// The class where no polygon lies.
    pub default_terrain: TerrainClass,
    /// Seed of the terrain height noise (part of the world, not of a run).
    pub terrain_seed: u64,
    /// Terrain polygons (buildings included).
    pub areas: Vec<Area>,
    /// Objects.
    pub objects: Vec<Object>,
    /// Dynamic hazards.
    pub hazards: Vec<Hazard>,
    /// Start pose `[x, y, yaw]` of the first robot.
    pub start: [f64; 3],
    /// Points of interest the automatic route visits, in order.
    pub tour: Vec<P2>,
    /// Per-platform tours (`husky` → points) that replace [`WorldSpec::tour`] for that
    /// platform.
    pub tours: BTreeMap<String, Vec<P2>>,
    /// Spacing of the ground-truth region grid, metres.
    pub truth_spacing: f64,
    raster: Raster,
}

/// Per-cell terrain: class index and polygon index, and object coverage.
#[derive(Debug, Clone)]
struct Raster {
    w: usize,
    h: usize,
    class: Vec<TerrainClass>,
    area: Vec<u32>,
    object: Vec<u32>,
}

const NONE: u32 = u32::MAX;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldFile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    gps_origin: GpsOrigin,
    bounds: [P2; 2],
    #[serde(default = "default_cell")]
    cell_size: f64,
    #[serde(default = "default_class")]
    default_terrain: String,
    #[serde(default)]
    terrain_seed: u64,
    #[serde(default)]
    terrain: Vec<AreaFile>,
    #[serde(default)]
    objects: Vec<ObjectFile>,
    #[serde(default)]
    hazards: Vec<HazardFile>,
    start: StartFile,
    #[serde(default)]
    tour: Vec<P2>,
    #[serde(default)]
    tours: BTreeMap<String, Vec<P2>>,
    #[serde(default = "default_spacing")]
    truth_spacing: f64,
}

fn default_cell() -> f64 {
    0.5
}
fn default_class() -> String {
    "grass".into()
}
fn default_spacing() -> f64 {
    5.0
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AreaFile {
    name: String,
    class: String,
    polygon: Vec<P2>,
    #[serde(default)]
    height: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    name: String,
    #[serde(default)]
    label: Option<String>,
    position: P2,
    size: [f64; 3],
    #[serde(default)]
    yaw: f64,
    #[serde(default)]
    description: String,
    #[serde(default)]
    attributes: BTreeMap<String, serde_json::Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HazardFile {
    name: String,
    #[serde(default)]
    label: Option<String>,
    polygon: Vec<P2>,
    height: f64,
    from: f64,
    #[serde(default)]
    until: Option<f64>,
    #[serde(default)]
    description: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StartFile {
    position: P2,
    #[serde(default)]
    yaw: f64,
}

/// The built-in worlds: name, description, JSON text.
const BUILTIN: [(&str, &str); 3] = [
    ("sim_site", include_str!("../worlds/sim_site.json")),
    ("triage_park", include_str!("../worlds/triage_park.json")),
    ("yard", include_str!("../worlds/yard.json")),
];

/// The built-in worlds as `(name, description)`, sorted by name.
pub fn builtin_worlds() -> Vec<(String, String)> {
    BUILTIN
        .iter()
        .map(|(name, text)| {
            let desc = WorldSpec::from_json(text, name)
                .map(|w| w.description)
                .unwrap_or_else(|e| format!("(broken: {e})"));
            (name.to_string(), desc)
        })
        .collect()
}

fn finite(p: P2) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

impl WorldSpec {
    /// A built-in world by name.
    pub fn builtin(name: &str) -> Result<WorldSpec, SimError> {
        let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            SimError::UnknownWorld(
                name.into(),
                BUILTIN
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            )
        })?;
        WorldSpec::from_json(text, name)
    }

    /// A built-in world name or a path to a world file.
    pub fn load(name_or_path: &str) -> Result<WorldSpec, SimError> {
        if BUILTIN.iter().any(|(n, _)| *n == name_or_path) {
            return WorldSpec::builtin(name_or_path);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return WorldSpec::builtin(name_or_path);
        }
        let text = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.into(),
            source,
        })?;
        WorldSpec::from_json(&text, name_or_path)
    }

    /// Parses and validates a world file; `origin` names it in errors.
    pub fn from_json(text: &str, origin: &str) -> Result<WorldSpec, SimError> {
        let f: WorldFile = serde_json::from_str(text).map_err(|e| SimError::Parse {
            origin: origin.into(),
            detail: e.to_string(),
        })?;
        let mut v = Validator::new(origin, &f)?;
        let (w, h) = v.raster_size(&f)?;
        v.check_truth_spacing(&f)?;
        v.check_gps_origin(&f.gps_origin)?;
        let default_terrain = v.default_terrain(&f.default_terrain)?;
        let areas = v.areas(&f.terrain)?;
        v.check_area_overlaps(&areas)?;
        let objects = v.objects(&f.objects, &areas)?;
        let hazards = v.hazards(&f.hazards)?;
        v.check_tours(&f.tour, &f.tours)?;
        let raster = build_raster(v.lo, f.cell_size, w, h, default_terrain, &areas, &objects)
            .map_err(|(e, p)| v.bad(e, p))?;
        let spec = WorldSpec {
            name: f.name,
            description: f.description,
            gps_origin: f.gps_origin,
            bounds: f.bounds,
            cell_size: f.cell_size,
            default_terrain,
            terrain_seed: f.terrain_seed,
            areas,
            objects,
            hazards,
            start: [f.start.position[0], f.start.position[1], f.start.yaw],
            tour: f.tour,
            tours: f.tours,
            truth_spacing: f.truth_spacing,
            raster,
        };
        v.check_start(&spec, &f.start)?;
        Ok(spec)
    }

    /// Raster width and height in cells.
    pub fn raster_size(&self) -> (usize, usize) {
        (self.raster.w, self.raster.h)
    }

    /// The cell containing `(x, y)`, if inside the bounds.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let cx = ((x - self.bounds[0][0]) / self.cell_size).floor();
        let cy = ((y - self.bounds[0][1]) / self.cell_size).floor();
        if cx < 0.0 || cy < 0.0 || !cx.is_finite() || !cy.is_finite() {
            return None;
        }
        let (cx, cy) = (cx as usize, cy as usize);
        (cx < self.raster.w && cy < self.raster.h).then_some((cx, cy))
    }

    /// The centre of cell `(cx, cy)`.
    pub fn cell_center(&self, cx: usize, cy: usize) -> P2 {
        [
            self.bounds[0][0] + (cx as f64 + 0.5) * self.cell_size,
            self.bounds[0][1] + (cy as f64 + 0.5) * self.cell_size,
        ]
    }

    /// Terrain class of cell `(cx, cy)`.
    pub fn cell_class(&self, cx: usize, cy: usize) -> TerrainClass {
        self.raster.class[cy * self.raster.w + cx]
    }

    /// The object covering cell `(cx, cy)`, if any.
    pub fn cell_object(&self, cx: usize, cy: usize) -> Option<&Object> {
        let i = self.raster.object[cy * self.raster.w + cx];
        (i != NONE).then(|| &self.objects[i as usize])
    }

    /// The terrain class at `(x, y)`; `None` outside the bounds.
    pub fn terrain_at(&self, x: f64, y: f64) -> Option<TerrainClass> {
        self.cell_of(x, y).map(|(cx, cy)| self.cell_class(cx, cy))
    }

    /// The terrain polygon at `(x, y)`, if one covers it (else the default class is there).
    pub fn area_at(&self, x: f64, y: f64) -> Option<&Area> {
        let (cx, cy) = self.cell_of(x, y)?;
        let i = self.raster.area[cy * self.raster.w + cx];
        (i != NONE).then(|| &self.areas[i as usize])
    }

    /// The object whose footprint contains `(x, y)`, exactly.
    pub fn object_at(&self, x: f64, y: f64) -> Option<&Object> {
        self.objects
            .iter()
            .find(|o| geom::point_in_polygon([x, y], &o.corners))
    }

    /// An object by name.
    pub fn object(&self, name: &str) -> Option<&Object> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// Ground height at `(x, y)`, metres: a curb for sidewalks, value noise on grass and rough
    /// terrain, water just below road level; deterministic from the world's terrain seed.
    pub fn ground_height(&self, x: f64, y: f64) -> f64 {
        match self.terrain_at(x, y).unwrap_or(self.default_terrain) {
            TerrainClass::Road | TerrainClass::Building => 0.0,
            TerrainClass::Sidewalk => 0.12,
            TerrainClass::Grass => 0.03 + 0.02 * value_noise(x / 1.5, y / 1.5, self.terrain_seed),
            TerrainClass::Rough => {
                0.08 * value_noise(x / 4.0, y / 4.0, self.terrain_seed ^ 0x9e37)
                    + 0.05 * value_noise(x / 1.2, y / 1.2, self.terrain_seed ^ 0x51ed)
            }
            // The surface; LiDAR returns from water are dropped by the sensor model.
            TerrainClass::Water => -0.05,
        }
    }

    /// Lowest and highest ground height anywhere, metres (bounds for ray marching).
    pub fn height_range(&self) -> (f64, f64) {
        (-0.14, 0.14)
    }

    /// The set of object labels, sorted (what false positives draw from).
    pub fn labels(&self) -> Vec<String> {
        let mut v: Vec<String> = self.objects.iter().map(|o| o.label.clone()).collect();
        v.sort();
        v.dedup();
        v
    }
}

fn unknown_class(name: &str) -> String {
    format!(
        "unknown terrain class \"{name}\" (known: {})",
        TerrainClass::ALL.map(|c| c.as_str()).join(", ")
    )
}

fn strictly_inside(p: P2, poly: &[P2]) -> bool {
    geom::point_in_polygon(p, poly) && geom::point_boundary_distance(p, poly) > 1e-6
}

/// The checks of a world file, in the order [`WorldSpec::from_json`] runs them: each names
/// the offending entry in its error. Holds the file's origin, its bounds and the names
/// claimed so far (terrain, objects and hazards share one namespace).
struct Validator<'a> {
    origin: &'a str,
    lo: P2,
    hi: P2,
    names: BTreeMap<String, String>,
}

impl<'a> Validator<'a> {
    /// Checks the name and the bounds, which every later check relies on.
    fn new(origin: &'a str, f: &WorldFile) -> Result<Validator<'a>, SimError> {
        let [lo, hi] = f.bounds;
        let v = Validator {
            origin,
            lo,
            hi,
            names: BTreeMap::new(),
        };
        if f.name.trim().is_empty() {
            return Err(v.bad("name".into(), "must not be empty".into()));
        }
        if !(finite(lo) && finite(hi) && lo[0] < hi[0] && lo[1] < hi[1]) {
            return Err(v.bad(
                "bounds".into(),
                format!("need finite [min, max] with min < max, got {:?}", f.bounds),
            ));
        }
        Ok(v)
    }

    fn bad(&self, entry: String, problem: String) -> SimError {
        SimError::Invalid {
            origin: self.origin.into(),
            entry,
            problem,
        }
    }

    fn in_bounds(&self, p: P2) -> bool {
        p[0] >= self.lo[0] && p[0] <= self.hi[0] && p[1] >= self.lo[1] && p[1] <= self.hi[1]
    }

    /// The raster's width and height in cells, for a cell size in [0.05, 10] m and at most
    /// 16 M cells.
    fn raster_size(&self, f: &WorldFile) -> Result<(usize, usize), SimError> {
        if !(f.cell_size.is_finite() && f.cell_size >= 0.05 && f.cell_size <= 10.0) {
            return Err(self.bad(
                "cell_size".into(),
                format!("must be in [0.05, 10] m, got {}", f.cell_size),
            ));
        }
        let w = ((self.hi[0] - self.lo[0]) / f.cell_size).ceil() as usize;
        let h = ((self.hi[1] - self.lo[1]) / f.cell_size).ceil() as usize;
        if w.saturating_mul(h) > 16_000_000 {
            return Err(self.bad(
                "cell_size".into(),
                format!("raster of {w} × {h} cells is too large (at most 16 M cells)"),
            ));
        }
        Ok((w, h))
    }

    fn check_truth_spacing(&self, f: &WorldFile) -> Result<(), SimError> {
        if !(f.truth_spacing.is_finite() && f.truth_spacing >= 2.0 * f.cell_size) {
            return Err(self.bad(
                "truth_spacing".into(),
                format!(
                    "must be at least two cells ({} m), got {}",
                    2.0 * f.cell_size,
                    f.truth_spacing
                ),
            ));
        }
        Ok(())
    }

    fn check_gps_origin(&self, g: &GpsOrigin) -> Result<(), SimError> {
        if !(g.latitude.abs() <= 89.0 && g.longitude.abs() <= 180.0 && g.altitude.is_finite()) {
            return Err(self.bad(
                "gps_origin".into(),
                format!("latitude must be within ±89° and longitude within ±180°, got {g:?}"),
            ));
        }
        Ok(())
    }

    /// The class where no polygon lies: a known ground class.
    fn default_terrain(&self, name: &str) -> Result<TerrainClass, SimError> {
        let class = TerrainClass::parse(name)
            .ok_or_else(|| self.bad("default_terrain".into(), unknown_class(name)))?;
        if !class.is_ground() {
            return Err(self.bad(
                "default_terrain".into(),
                format!("must be a ground class, not {class}"),
            ));
        }
        Ok(class)
    }

    /// Records `name` for `entry`; a name already used is an error naming both entries.
    fn claim(&mut self, entry: &str, name: &str) -> Result<(), SimError> {
        if let Some(prev) = self.names.get(name) {
            return Err(self.bad(
                entry.into(),
                format!("name \"{name}\" is already used by {prev}"),
            ));
        }
        self.names.insert(name.to_string(), entry.to_string());
        Ok(())
    }

    /// A simple polygon of at least 3 finite vertices inside the bounds, with an area.
    fn check_polygon(&self, entry: &str, poly: &[P2]) -> Result<(), SimError> {
        if poly.len() < 3 {
            return Err(self.bad(
                entry.into(),
                format!("polygon needs at least 3 vertices, has {}", poly.len()),
            ));
        }
        if let Some(i) = poly.iter().position(|p| !finite(*p)) {
            return Err(self.bad(entry.into(), format!("vertex {i} is not finite")));
        }
        if let Some(i) = poly.iter().position(|p| !self.in_bounds(*p)) {
            return Err(self.bad(
                entry.into(),
                format!("vertex {i} {:?} lies outside the world bounds", poly[i]),
            ));
        }
        if let Some((i, j)) = geom::self_crossing(poly) {
            return Err(self.bad(
                entry.into(),
                format!("polygon is not simple: edges {i} and {j} cross"),
            ));
        }
        if geom::area(poly) < 1e-6 {
            return Err(self.bad(entry.into(), "polygon has zero area".into()));
        }
        Ok(())
    }

    /// The terrain polygons: named, of a known class, buildings (only they) with a height.
    fn areas(&mut self, terrain: &[AreaFile]) -> Result<Vec<Area>, SimError> {
        let mut areas = Vec::with_capacity(terrain.len());
        for (i, a) in terrain.iter().enumerate() {
            let entry = format!("terrain[{i}] \"{}\"", a.name);
            if a.name.trim().is_empty() {
                return Err(self.bad(entry, "name must not be empty".into()));
            }
            self.claim(&entry, &a.name)?;
            let class = TerrainClass::parse(&a.class)
                .ok_or_else(|| self.bad(entry.clone(), unknown_class(&a.class)))?;
            self.check_polygon(&entry, &a.polygon)?;
            let height = self.area_height(&entry, class, a.height)?;
            areas.push(Area {
                name: a.name.clone(),
                class,
                polygon: a.polygon.clone(),
                height,
            });
        }
        Ok(areas)
    }

    /// A building's roof height in (0, 1000) m; 0 for the other classes, which take none.
    fn area_height(
        &self,
        entry: &str,
        class: TerrainClass,
        height: Option<f64>,
    ) -> Result<f64, SimError> {
        match (class, height) {
            (TerrainClass::Building, Some(h)) if h.is_finite() && h > 0.0 && h < 1000.0 => Ok(h),
            (TerrainClass::Building, Some(h)) => Err(self.bad(
                entry.into(),
                format!("building height must be in (0, 1000) m, got {h}"),
            )),
            (TerrainClass::Building, None) => {
                Err(self.bad(entry.into(), "a building needs a height".into()))
            }
            (_, Some(_)) => Err(self.bad(
                entry.into(),
                format!("height is only for buildings, not {class}"),
            )),
            (_, None) => Ok(0.0),
        }
    }

    /// No two terrain polygons overlap: no crossing edges, no vertex strictly inside another.
    fn check_area_overlaps(&self, areas: &[Area]) -> Result<(), SimError> {
        for i in 0..areas.len() {
            for j in 0..i {
                let (a, b) = (&areas[i], &areas[j]);
                let (ba, bb) = (geom::bbox(&a.polygon), geom::bbox(&b.polygon));
                if ba[0] > bb[2] || bb[0] > ba[2] || ba[1] > bb[3] || bb[1] > ba[3] {
                    continue;
                }
                let inside = a.polygon.iter().any(|p| strictly_inside(*p, &b.polygon))
                    || b.polygon.iter().any(|p| strictly_inside(*p, &a.polygon));
                if inside || geom::polygons_cross(&a.polygon, &b.polygon) {
                    return Err(self.bad(
                        format!("terrain[{i}] \"{}\"", a.name),
                        format!("overlaps terrain[{j}] \"{}\"", b.name),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The objects: valid node names, boxes of sane size inside the bounds and outside every
    /// building, with a label (from the name when not given).
    fn objects(&mut self, files: &[ObjectFile], areas: &[Area]) -> Result<Vec<Object>, SimError> {
        let mut objects = Vec::with_capacity(files.len());
        for (i, o) in files.iter().enumerate() {
            let entry = format!("objects[{i}] \"{}\"", o.name);
            semantic_map::node::validate_name(&o.name)
                .map_err(|e| self.bad(entry.clone(), e.to_string()))?;
            self.claim(&entry, &o.name)?;
            let corners = self.object_footprint(&entry, o)?;
            if let Some(j) = building_under(o.position, &corners, areas) {
                return Err(self.bad(
                    entry,
                    format!("lies inside building terrain[{j}] \"{}\"", areas[j].name),
                ));
            }
            let label = o
                .label
                .clone()
                .unwrap_or_else(|| semantic_map::node::label_from_name(&o.name));
            if label.trim().is_empty() {
                return Err(self.bad(entry, "label must not be empty".into()));
            }
            objects.push(Object {
                name: o.name.clone(),
                label,
                position: o.position,
                size: o.size,
                yaw: o.yaw,
                description: o.description.clone(),
                attributes: o.attributes.clone(),
                corners,
            });
        }
        Ok(objects)
    }

    /// The corners of an object's box, checked: a finite position, sizes in (0, 100] m, a
    /// finite yaw, every corner inside the bounds.
    fn object_footprint(&self, entry: &str, o: &ObjectFile) -> Result<Vec<P2>, SimError> {
        if !finite(o.position) || !self.in_bounds(o.position) {
            return Err(self.bad(
                entry.into(),
                format!(
                    "position {:?} is not a finite point inside the world bounds",
                    o.position
                ),
            ));
        }
        if o.size
            .iter()
            .any(|s| !(s.is_finite() && *s > 0.0 && *s <= 100.0))
        {
            return Err(self.bad(
                entry.into(),
                format!("size {:?} must be three lengths in (0, 100] m", o.size),
            ));
        }
        if !o.yaw.is_finite() {
            return Err(self.bad(entry.into(), "yaw is not finite".into()));
        }
        let corners = geom::box_corners(o.position, o.size[0], o.size[1], o.yaw);
        if let Some(k) = corners.iter().position(|p| !self.in_bounds(*p)) {
            return Err(self.bad(
                entry.into(),
                format!("corner {k} lies outside the world bounds"),
            ));
        }
        Ok(corners)
    }

    /// The hazards: valid node names, polygons, heights in (0, 100] m, and a time span
    /// starting at `from` ≥ 0 and ending (if it does) after it.
    fn hazards(&mut self, files: &[HazardFile]) -> Result<Vec<Hazard>, SimError> {
        let mut hazards = Vec::with_capacity(files.len());
        for (i, hz) in files.iter().enumerate() {
            let entry = format!("hazards[{i}] \"{}\"", hz.name);
            semantic_map::node::validate_name(&hz.name)
                .map_err(|e| self.bad(entry.clone(), e.to_string()))?;
            self.claim(&entry, &hz.name)?;
            self.check_polygon(&entry, &hz.polygon)?;
            if !(hz.height.is_finite() && hz.height > 0.0 && hz.height <= 100.0) {
                return Err(self.bad(
                    entry,
                    format!("height must be in (0, 100] m, got {}", hz.height),
                ));
            }
            if !(hz.from.is_finite() && hz.from >= 0.0) {
                return Err(self.bad(entry, format!("from must be a time ≥ 0 s, got {}", hz.from)));
            }
            if let Some(u) = hz.until
                && !(u.is_finite() && u > hz.from)
            {
                return Err(self.bad(
                    entry,
                    format!("until ({u}) must come after from ({})", hz.from),
                ));
            }
            hazards.push(Hazard {
                name: hz.name.clone(),
                label: hz
                    .label
                    .clone()
                    .unwrap_or_else(|| semantic_map::node::label_from_name(&hz.name)),
                polygon: hz.polygon.clone(),
                height: hz.height,
                from: hz.from,
                until: hz.until,
                description: hz.description.clone(),
            });
        }
        Ok(hazards)
    }

    /// Every tour point inside the bounds; per-platform tours only for known platforms.
    fn check_tours(&self, tour: &[P2], tours: &BTreeMap<String, Vec<P2>>) -> Result<(), SimError> {
        for (i, p) in tour.iter().enumerate() {
            if !finite(*p) || !self.in_bounds(*p) {
                return Err(self.bad(
                    format!("tour[{i}]"),
                    format!("{p:?} lies outside the world bounds"),
                ));
            }
        }
        for (k, pts) in tours {
            if behaviors::team::Platform::parse(k).is_none_or(|p| p.as_str() != k) {
                return Err(self.bad(
                    format!("tours.{k}"),
                    "not a platform name (jackal, husky, spot, warthog, uav)".into(),
                ));
            }
            for (i, p) in pts.iter().enumerate() {
                if !finite(*p) || !self.in_bounds(*p) {
                    return Err(self.bad(
                        format!("tours.{k}[{i}]"),
                        format!("{p:?} lies outside the world bounds"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The start lies inside the bounds, on ground and outside every object.
    fn check_start(&self, spec: &WorldSpec, start: &StartFile) -> Result<(), SimError> {
        let s = start.position;
        if !finite(s) || !self.in_bounds(s) || !start.yaw.is_finite() {
            return Err(self.bad(
                "start".into(),
                format!("{s:?} is not a finite point inside the bounds"),
            ));
        }
        match spec.terrain_at(s[0], s[1]) {
            Some(c) if c.is_ground() => {}
            c => {
                return Err(self.bad(
                    "start".into(),
                    format!(
                        "{s:?} is on {}, not on ground",
                        c.map_or("nothing", |c| c.as_str())
                    ),
                ));
            }
        }
        if let Some(o) = spec.object_at(s[0], s[1]) {
            return Err(self.bad(
                "start".into(),
                format!("{s:?} lies inside object \"{}\"", o.name),
            ));
        }
        Ok(())
    }
}

/// The index of a building that the box (`position`, `corners`) overlaps, if any.
fn building_under(position: P2, corners: &[P2], areas: &[Area]) -> Option<usize> {
    areas.iter().position(|a| {
        a.class == TerrainClass::Building
            && (geom::point_in_polygon(position, &a.polygon)
                || corners
                    .iter()
                    .any(|p| geom::point_in_polygon(*p, &a.polygon))
                || geom::polygons_cross(corners, &a.polygon))
    })
}

fn build_raster(
    lo: P2,
    cell: f64,
    w: usize,
    h: usize,
    default: TerrainClass,
    areas: &[Area],
    objects: &[Object],
) -> Result<Raster, (String, String)> {
    let mut r = Raster {
        w,
        h,
        class: vec![default; w * h],
        area: vec![NONE; w * h],
        object: vec![NONE; w * h],
    };
    let cells = |b: [f64; 4]| {
        let x0 = (((b[0] - lo[0]) / cell).floor().max(0.0) as usize).min(w);
        let y0 = (((b[1] - lo[1]) / cell).floor().max(0.0) as usize).min(h);
        let x1 = (((b[2] - lo[0]) / cell).ceil().max(0.0) as usize).min(w);
        let y1 = (((b[3] - lo[1]) / cell).ceil().max(0.0) as usize).min(h);
        (x0, y0, x1, y1)
    };
    for (i, a) in areas.iter().enumerate() {
        let (x0, y0, x1, y1) = cells(geom::bbox(&a.polygon));
        for cy in y0..y1 {
            for cx in x0..x1 {
                let c = [
                    lo[0] + (cx as f64 + 0.5) * cell,
                    lo[1] + (cy as f64 + 0.5) * cell,
                ];
                if geom::point_in_polygon(c, &a.polygon) {
                    let k = cy * w + cx;
                    if r.area[k] != NONE {
                        let j = r.area[k] as usize;
                        return Err((
                            format!("terrain[{i}] \"{}\"", a.name),
                            format!("overlaps terrain[{j}] \"{}\"", areas[j].name),
                        ));
                    }
                    r.area[k] = i as u32;
                    r.class[k] = a.class;
                }
            }
        }
    }
    for (i, o) in objects.iter().enumerate() {
        let (x0, y0, x1, y1) = cells(geom::bbox(&o.corners));
        for cy in y0..y1 {
            for cx in x0..x1 {
                let c = [
                    lo[0] + (cx as f64 + 0.5) * cell,
                    lo[1] + (cy as f64 + 0.5) * cell,
                ];
                // A cell is covered when its centre is within half a cell of the footprint.
                if geom::point_in_polygon(c, &o.corners)
                    || geom::point_boundary_distance(c, &o.corners) < cell * 0.5
                {
                    r.object[cy * w + cx] = i as u32;
                }
            }
        }
    }
    Ok(r)
}

/// Smooth value noise in [-1, 1] on the unit lattice.
fn value_noise(x: f64, y: f64, seed: u64) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (ix, iy) = (xf as i64, yf as i64);
    let (fx, fy) = (x - xf, y - yf);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let v00 = lattice(ix, iy, seed);
    let v10 = lattice(ix + 1, iy, seed);
    let v01 = lattice(ix, iy + 1, seed);
    let v11 = lattice(ix + 1, iy + 1, seed);
    let a = v00 + (v10 - v00) * sx;
    let b = v01 + (v11 - v01) * sx;
    a + (b - a) * sy
}

fn lattice(ix: i64, iy: i64, seed: u64) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ seed.wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    (h >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}
