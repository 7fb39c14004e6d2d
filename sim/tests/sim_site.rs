//! The simulated site of the paper's appendix table of simulated missions agrees with its
//! prior map (`maps/sim_site_prior.json`): prior regions lie on drivable ground, every prior
//! edge is drivable by a Warthog within the agent's blocked-edge rule (≤ 2 × the edge + 6 m),
//! every prior object is a world object within VLM reach of a region that sees it, and the
//! mission semantics the prior leaves out (the ambulance, the second ship, the barrel, the
//! intruder) are there to be found.

use behaviors::Platform;
use sim::plan::CostMap;
use sim::{Profile, TerrainClass, World, WorldSpec};

fn prior() -> semantic_map::SemanticMap {
    semantic_map::parse_prior_map(include_str!("../../maps/sim_site_prior.json")).unwrap()
}

fn path_length(points: &[[f64; 2]], from: [f64; 2]) -> f64 {
    let mut last = from;
    let mut total = 0.0;
    for p in points {
        total += (p[0] - last[0]).hypot(p[1] - last[1]);
        last = *p;
    }
    total
}

#[test]
fn sim_site_matches_its_prior_map() {
    let world = WorldSpec::builtin("sim_site").unwrap();
    let map = prior();
    let costs = CostMap::new(&world, &Profile::of(Platform::Warthog));
    for region in map.regions() {
        let (x, y) = (region.position.x, region.position.y);
        let class = world.terrain_at(x, y).unwrap();
        assert!(
            !matches!(class, TerrainClass::Building | TerrainClass::Water),
            "{} at ({x}, {y}) is on {class}",
            region.name
        );
        assert!(
            costs.free([x, y]),
            "{} is not free for a Warthog",
            region.name
        );
    }
    for ((ea, eb), edge) in map.edges() {
        if edge.kind != semantic_map::EdgeKind::Traversable {
            continue;
        }
        let (a, b) = (map.node(ea).unwrap(), map.node(eb).unwrap());
        let (pa, pb) = ([a.position.x, a.position.y], [b.position.x, b.position.y]);
        let straight = (pa[0] - pb[0]).hypot(pa[1] - pb[1]);
        let path = costs
            .plan(pa, pb, &[], 0.0)
            .unwrap_or_else(|| panic!("no Warthog path {} → {}", a.name, b.name));
        let driven = path_length(&path, pa);
        assert!(
            driven <= 2.0 * straight + 6.0,
            "{} → {}: {driven:.0} m for a {straight:.0} m edge",
            a.name,
            b.name
        );
    }
    for object in map.objects() {
        let o = world
            .object(&object.name)
            .unwrap_or_else(|| panic!("prior object {} is not in the world", object.name));
        let seeing = map.regions_seeing(&object.name).unwrap();
        let nearest = seeing
            .iter()
            .map(|r| (o.position[0] - r.position.x).hypot(o.position[1] - r.position.y))
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest <= 9.0,
            "{} is {nearest:.1} m from its nearest viewpoint (VLM reach is 10 m)",
            object.name
        );
    }
    // What the prior leaves out, for the exploration missions to find.
    for name in ["ambulance_1", "ship_2", "chemical_barrel_1", "person_1"] {
        assert!(world.object(name).is_some(), "{name}");
        assert!(!map.contains(name), "{name} must not be in the prior");
    }
    let labels = world.labels();
    for l in [
        "car",
        "person",
        "chemical barrel",
        "ambulance",
        "ship",
        "factory",
    ] {
        assert!(labels.iter().any(|x| x == l), "no {l}");
    }
}

#[test]
fn vlm_answers_at_the_viewpoints_carry_the_mission_facts() {
    let map = prior();
    let spec = WorldSpec::builtin("sim_site").unwrap();
    // The queries are the offline planner's for each mission family.
    let describe = "describe its condition and anything unusual";
    for (object, viewpoint, query, fact) in [
        ("factory", "region_8", describe, "flames"),
        (
            "factory",
            "region_8",
            "signs of chemical leakage, spills or people in distress",
            "chemical spill",
        ),
        (
            "factory",
            "region_8",
            "signs of an intruder",
            "dark clothes",
        ),
        ("ship_1", "region_7", "visible damage", "hull breached"),
        ("overpass", "region_12", describe, "traffic blockade"),
        (
            "front_gate",
            "region_6",
            "signs of an intruder",
            "cut padlock",
        ),
        ("building_2", "region_5", describe, "ambulance"),
        ("office", "region_10", describe, "collapsed"),
    ] {
        let r = map.node(viewpoint).unwrap();
        let mut world = World::new(spec.clone(), 1);
        let id = world
            .add_robot(
                "warthog_1",
                Profile::of(Platform::Warthog),
                [r.position.x, r.position.y, 0.0],
            )
            .unwrap();
        let answer = world.vlm(id, object, query).unwrap();
        assert!(
            answer.visible,
            "{object} from {viewpoint}: {}",
            answer.answer
        );
        assert!(answer.answer.contains(fact), "{object}: {}", answer.answer);
    }
}
