//! The ground-truth semantic map of a world in the paper's format: free-space regions on a
//! grid over ground terrain (named by class, `road_3`, `rough_12`), region–region edges where
//! the straight segment stays on ground and clear of objects, the true objects (and hazards,
//! with the time they appear) with visibility edges to nearby regions.

use std::collections::BTreeMap;

use behaviors::team::Platform;
use semantic_map::{Connection, Node, SemanticMap};
use serde_json::json;

use crate::error::SimError;
use crate::geom::{self, P2};
use crate::platform::Profile;
use crate::world::{TerrainClass, WorldSpec};

/// Clearance a truth region keeps from buildings, water and objects, metres.
pub const REGION_CLEARANCE: f64 = 0.5;

/// `true` when `p` is on ground terrain with [`REGION_CLEARANCE`] to anything solid.
pub fn clear_ground(world: &WorldSpec, p: P2) -> bool {
    let r = REGION_CLEARANCE;
    std::iter::once(p)
        .chain((0..8).map(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4;
            [p[0] + r * a.cos(), p[1] + r * a.sin()]
        }))
        .all(|q| match world.cell_of(q[0], q[1]) {
            Some((cx, cy)) => {
                world.cell_class(cx, cy).is_ground() && world.cell_object(cx, cy).is_none()
            }
            None => false,
        })
}

fn segment_clear(world: &WorldSpec, a: P2, b: P2) -> Option<TerrainClass> {
    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
    let n = (len / (world.cell_size * 0.5)).ceil().max(1.0) as usize;
    let mut worst = TerrainClass::Road;
    let rank = |c: TerrainClass| match c {
        TerrainClass::Road => 0,
        TerrainClass::Sidewalk => 1,
        TerrainClass::Grass => 2,
        _ => 3,
    };
    for i in 0..=n {
        let t = i as f64 / n as f64;
        let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        let (cx, cy) = world.cell_of(p[0], p[1])?;
        let c = world.cell_class(cx, cy);
        if !c.is_ground() || world.cell_object(cx, cy).is_some() {
            return None;
        }
        if rank(c) > rank(worst) {
            worst = c;
        }
    }
    Some(worst)
}

fn sight_clear(world: &WorldSpec, a: P2, b: P2, skip_object: Option<&str>) -> bool {
    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
    let n = (len / (world.cell_size * 0.5)).ceil().max(1.0) as usize;
    (0..=n).all(|i| {
        let t = i as f64 / n as f64;
        let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
        match world.cell_of(p[0], p[1]) {
            Some((cx, cy)) => {
                world.cell_class(cx, cy) != TerrainClass::Building
                    && world
                        .cell_object(cx, cy)
                        .is_none_or(|o| Some(o.name.as_str()) == skip_object)
            }
            None => false,
        }
    })
}

/// The ground-truth map of `world`.
pub fn truth_map(world: &WorldSpec) -> Result<SemanticMap, SimError> {
    let err = |e: semantic_map::MapError| SimError::Truth(e.to_string());
    let s = world.truth_spacing;
    let [lo, hi] = world.bounds;
    let nx = ((hi[0] - lo[0]) / s).floor() as usize;
    let ny = ((hi[1] - lo[1]) / s).floor() as usize;
    let platforms: Vec<Profile> = [Platform::Jackal, Platform::Husky, Platform::Spot]
        .into_iter()
        .map(Profile::of)
        .collect();
    let mut map = SemanticMap::new();
    let mut grid: Vec<Option<(String, P2)>> = vec![None; nx * ny];
    let mut counters: BTreeMap<TerrainClass, usize> = BTreeMap::new();
    for iy in 0..ny {
        for ix in 0..nx {
            let p = [lo[0] + (ix as f64 + 0.5) * s, lo[1] + (iy as f64 + 0.5) * s];
            if !clear_ground(world, p) {
                continue;
            }
            let class = world
                .terrain_at(p[0], p[1])
                .unwrap_or(world.default_terrain);
            let k = counters.entry(class).or_insert(0);
            let name = format!("{}_{}", class.as_str(), k);
            *k += 1;
            let mut node = Node::region(&name, p[0], p[1]);
            node.description = Some(match class {
                TerrainClass::Rough => "in rough terrain".to_string(),
                c => format!("on {c}"),
            });
            node.attributes
                .insert("terrain".into(), json!(class.as_str()));
            let by: Vec<&str> = platforms
                .iter()
                .filter(|pr| pr.traversable(class))
                .map(|pr| pr.platform.as_str())
                .collect();
            node.attributes.insert("traversable_by".into(), json!(by));
            map.insert_prior_node(node).map_err(err)?;
            grid[iy * nx + ix] = Some((name, p));
        }
    }
    for iy in 0..ny {
        for ix in 0..nx {
            let Some((a, pa)) = &grid[iy * nx + ix] else {
                continue;
            };
            for (dx, dy) in [(1i64, 0i64), (0, 1), (1, 1), (-1, 1)] {
                let (jx, jy) = (ix as i64 + dx, iy as i64 + dy);
                if jx < 0 || jy < 0 || jx >= nx as i64 || jy >= ny as i64 {
                    continue;
                }
                let Some((b, pb)) = &grid[jy as usize * nx + jx as usize] else {
                    continue;
                };
                if let Some(worst) = segment_clear(world, *pa, *pb) {
                    let mut c = Connection::new(a.clone(), b.clone());
                    c.terrain = Some(worst.as_str().to_string());
                    map.insert_prior_edge(&c).map_err(err)?;
                }
            }
        }
    }
    let regions: Vec<(String, P2)> = grid.iter().flatten().cloned().collect();
    let add_object = |name: &str,
                      label: &str,
                      p: P2,
                      description: &str,
                      attributes: &BTreeMap<String, serde_json::Value>,
                      map: &mut SemanticMap|
     -> Result<(), SimError> {
        let mut node = Node::object(name, p[0], p[1]);
        node.label = label.to_string();
        if !description.is_empty() {
            node.description = Some(description.to_string());
        }
        node.attributes = attributes.clone();
        node.confidence = Some(1.0);
        map.insert_prior_node(node).map_err(err)?;
        // Visibility: regions within 1.5 spacings with a line of sight, else the nearest.
        let mut near: Vec<(f64, &String)> = regions
            .iter()
            .map(|(n, q)| ((q[0] - p[0]).hypot(q[1] - p[1]), n))
            .filter(|(d, _)| *d <= 1.5 * s)
            .filter(|(_, n)| {
                let q = regions.iter().find(|(m, _)| m == *n).map(|(_, q)| *q);
                q.is_some_and(|q| sight_clear(world, q, p, Some(name)))
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(b.1)));
        if near.is_empty()
            && let Some(nearest) = regions.iter().min_by(|a, b| {
                let da = (a.1[0] - p[0]).hypot(a.1[1] - p[1]);
                let db = (b.1[0] - p[0]).hypot(b.1[1] - p[1]);
                da.total_cmp(&db).then(a.0.cmp(&b.0))
            })
        {
            near.push((0.0, &nearest.0));
        }
        for (_, r) in near.iter().take(4) {
            map.insert_prior_edge(&Connection::new(name, (*r).clone()))
                .map_err(err)?;
        }
        Ok(())
    };
    for o in &world.objects {
        add_object(
            &o.name,
            &o.label,
            o.position,
            &o.description,
            &o.attributes,
            &mut map,
        )?;
    }
    for h in &world.hazards {
        let c = geom::bbox(&h.polygon);
        let p = [(c[0] + c[2]) / 2.0, (c[1] + c[3]) / 2.0];
        let mut attrs = BTreeMap::new();
        attrs.insert("hazard".to_string(), json!(true));
        attrs.insert("appears_at".to_string(), json!(h.from));
        if let Some(u) = h.until {
            attrs.insert("disappears_at".to_string(), json!(u));
        }
        add_object(&h.name, &h.label, p, &h.description, &attrs, &mut map)?;
    }
    let start = [world.start[0], world.start[1]];
    if let Some((name, _)) = regions.iter().min_by(|a, b| {
        let da = (a.1[0] - start[0]).hypot(a.1[1] - start[1]);
        let db = (b.1[0] - start[0]).hypot(b.1[1] - start[1]);
        da.total_cmp(&db).then(a.0.cmp(&b.0))
    }) {
        map.set_init_location(Some(name)).map_err(err)?;
    }
    Ok(map)
}
