//! Ray casting against the world: the terrain height field (marched, then bisected) and
//! vertical prisms for buildings, object boxes and active hazards.

use crate::geom::Prism;
use crate::world::{TerrainClass, WorldSpec};

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// The ground, with its terrain class.
    Ground(TerrainClass),
    /// A building: index into [`WorldSpec::areas`].
    Building(usize),
    /// An object: index into [`WorldSpec::objects`].
    Object(usize),
    /// A hazard: index into [`WorldSpec::hazards`].
    Hazard(usize),
}

/// A ray hit: distance along the unit ray and the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance from the ray origin, metres.
    pub range: f64,
    /// What was hit.
    pub target: Target,
}

/// The solid geometry of a world, ready for ray casting.
#[derive(Debug, Clone)]
pub struct Scene {
    prisms: Vec<(Prism, Target)>,
    march_step: f64,
}

/// Prisms near a sensor at one instant (hazards filtered by time), for one sweep.
#[derive(Debug, Clone)]
pub struct Candidates {
    items: Vec<usize>,
    centers: Vec<([f64; 2], f64)>,
}

impl Scene {
    /// Builds the prisms of `world` (objects stand on the ground at their centre).
    pub fn new(world: &WorldSpec) -> Scene {
        let mut prisms = Vec::new();
        for (i, a) in world.areas.iter().enumerate() {
            if a.class == TerrainClass::Building {
                prisms.push((
                    Prism::new(a.polygon.clone(), -1.0, a.height),
                    Target::Building(i),
                ));
            }
        }
        for (i, o) in world.objects.iter().enumerate() {
            let z0 = world.ground_height(o.position[0], o.position[1]);
            prisms.push((
                Prism::new(o.corners.clone(), z0 - 0.5, z0 + o.size[2]),
                Target::Object(i),
            ));
        }
        for (i, h) in world.hazards.iter().enumerate() {
            prisms.push((
                Prism::new(h.polygon.clone(), -1.0, h.height),
                Target::Hazard(i),
            ));
        }
        Scene {
            prisms,
            march_step: world.cell_size.clamp(0.1, 0.5),
        }
    }

    /// The prisms within `range` of `origin` that exist at sim time `t`.
    pub fn candidates(
        &self,
        world: &WorldSpec,
        origin: [f64; 2],
        range: f64,
        t: f64,
    ) -> Candidates {
        let mut items = Vec::new();
        let mut centers = Vec::new();
        for (i, (p, target)) in self.prisms.iter().enumerate() {
            if let Target::Hazard(h) = target
                && !world.hazards[*h].active(t)
            {
                continue;
            }
            let b = p.bbox;
            let dx = (origin[0] - origin[0].clamp(b[0], b[2])).abs();
            let dy = (origin[1] - origin[1].clamp(b[1], b[3])).abs();
            if dx * dx + dy * dy <= range * range {
                items.push(i);
                let c = [(b[0] + b[2]) / 2.0, (b[1] + b[3]) / 2.0];
                let r = ((b[2] - b[0]).powi(2) + (b[3] - b[1]).powi(2)).sqrt() / 2.0;
                centers.push((c, r));
            }
        }
        Candidates { items, centers }
    }

    /// The candidates whose bounds the horizontal half-line from `origin` along unit `(ux, uy)`
    /// can meet (`out` is cleared first). Rays sharing an azimuth share this list.
    pub fn column(&self, c: &Candidates, origin: [f64; 2], ux: f64, uy: f64, out: &mut Vec<usize>) {
        out.clear();
        for (k, &(ctr, r)) in c.centers.iter().enumerate() {
            let (vx, vy) = (ctr[0] - origin[0], ctr[1] - origin[1]);
            let along = vx * ux + vy * uy;
            if along < -r {
                // Behind, unless the origin is inside the bounds circle.
                if vx * vx + vy * vy > r * r {
                    continue;
                }
            }
            let perp = (vx * uy - vy * ux).abs();
            if perp <= r {
                out.push(c.items[k]);
            }
        }
    }

    /// All candidates (for rays of any azimuth, e.g. steep ones).
    pub fn all(&self, c: &Candidates, out: &mut Vec<usize>) {
        out.clear();
        out.extend_from_slice(&c.items);
    }

    /// Casts the unit ray `o + t d` up to `max_range` against the ground and the prisms
    /// `subset` (from [`Scene::column`] or [`Scene::all`]).
    pub fn cast(
        &self,
        world: &WorldSpec,
        o: [f64; 3],
        d: [f64; 3],
        max_range: f64,
        subset: &[usize],
    ) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut limit = max_range;
        for &i in subset {
            let (p, target) = &self.prisms[i];
            if let Some(t) = p.ray_hit(o, d, limit) {
                limit = t;
                best = Some(Hit {
                    range: t,
                    target: *target,
                });
            }
        }
        if let Some(t) = self.ground(world, o, d, limit) {
            let class = world
                .terrain_at(o[0] + t * d[0], o[1] + t * d[1])
                .unwrap_or(world.default_terrain);
            best = Some(Hit {
                range: t,
                target: Target::Ground(class),
            });
        }
        best
    }

    /// Where the ray meets the height field before `t_max`, if it does.
    fn ground(&self, world: &WorldSpec, o: [f64; 3], d: [f64; 3], t_max: f64) -> Option<f64> {
        let (hmin, hmax) = world.height_range();
        if d[2] >= 0.0 && o[2] > hmax {
            return None;
        }
        let f = |t: f64| {
            let (x, y) = (o[0] + t * d[0], o[1] + t * d[1]);
            o[2] + t * d[2] - world.ground_height(x, y)
        };
        let (ta, tb) = if d[2] < -1e-9 {
            (
                ((o[2] - hmax) / -d[2]).max(0.0),
                ((o[2] - hmin) / -d[2]).min(t_max),
            )
        } else {
            (0.0, t_max)
        };
        if ta > tb {
            return None;
        }
        let hlen = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-3);
        let n = (((tb - ta) * hlen / self.march_step).ceil() as usize).clamp(1, 2000);
        let step = (tb - ta) / n as f64;
        let mut t0 = ta;
        let mut f0 = f(t0);
        if f0 <= 0.0 {
            return Some(t0);
        }
        for k in 1..=n {
            let t1 = ta + step * k as f64;
            let f1 = f(t1);
            if f1 <= 0.0 {
                // Bisect between t0 (above) and t1 (below).
                let (mut a, mut b) = (t0, t1);
                for _ in 0..8 {
                    let m = 0.5 * (a + b);
                    if f(m) > 0.0 {
                        a = m;
                    } else {
                        b = m;
                    }
                }
                return Some(0.5 * (a + b));
            }
            t0 = t1;
            f0 = f1;
        }
        let _ = f0;
        None
    }
}
