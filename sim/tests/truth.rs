//! The ground-truth map: paper format, regions only on ground, the true objects with their
//! attributes, readable by the `mapping` crate.

use std::process::Command;

use sim::{TerrainClass, WorldSpec};

#[test]
fn truth_map_regions_lie_on_ground_and_objects_carry_attributes() {
    for name in ["yard", "triage_park"] {
        let w = WorldSpec::builtin(name).unwrap();
        let map = sim::truth_map(&w).unwrap();
        let regions: Vec<_> = map.regions().collect();
        assert!(regions.len() > 50, "{name}: {} regions", regions.len());
        for r in &regions {
            let c = w.terrain_at(r.position.x, r.position.y).unwrap();
            assert!(c.is_ground(), "{name}: {} on {c}", r.name);
            assert!(w.object_at(r.position.x, r.position.y).is_none());
            assert_eq!(r.attributes["terrain"], c.as_str());
        }
        assert!(map.region_connections().count() > regions.len());
        for o in &w.objects {
            let n = map
                .node(&o.name)
                .unwrap_or_else(|| panic!("{name}: {} missing", o.name));
            assert_eq!(n.label, o.label);
            assert_eq!(n.attributes, o.attributes);
            assert!(
                map.neighbors(&o.name).count() >= 1,
                "{}: no visibility edge",
                o.name
            );
        }
        assert!(map.init_location().is_some());
    }
    // The triage park's rough regions say so, as the paper's prior does.
    let w = WorldSpec::builtin("triage_park").unwrap();
    let map = sim::truth_map(&w).unwrap();
    let rough: Vec<_> = map
        .regions()
        .filter(|r| r.attributes["terrain"] == TerrainClass::Rough.as_str())
        .collect();
    assert!(!rough.is_empty());
    assert!(
        rough
            .iter()
            .all(|r| r.description.as_deref() == Some("in rough terrain"))
    );
}

#[test]
fn truth_cli_writes_a_prior_map_mapping_reads() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("truth.json");
    let st = Command::new(env!("CARGO_BIN_EXE_sim"))
        .args([
            "truth",
            "--world",
            "triage_park",
            "--out",
            out.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for k in [
        "regions",
        "objects",
        "region_connections",
        "object_connections",
    ] {
        assert!(v[k].as_array().is_some_and(|a| !a.is_empty()), "{k}");
    }
    let map = semantic_map::parse_prior_map(&text).unwrap();
    let barrel = map.node("chemical_barrel_1").unwrap();
    assert_eq!(barrel.attributes["condition"], "leaking");
    // Deterministic: the same world writes the same bytes.
    let again = semantic_map::write_prior_map(
        &sim::truth_map(&WorldSpec::builtin("triage_park").unwrap()).unwrap(),
    );
    assert_eq!(again, text);
}
