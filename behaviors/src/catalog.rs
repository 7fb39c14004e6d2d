//! The catalog: one entry per behavior with the docstring the basestation renders into its
//! prompt, its capability-argument options and the capabilities it requires.

use crate::team::Capability;

/// What a behavior needs of the robot that runs it.
#[derive(Debug, Clone, PartialEq)]
pub enum Requirement {
    /// The robot must have this capability.
    Has(Capability),
    /// The robot must have at least one of these.
    AnyOf(Vec<Capability>),
}

impl Requirement {
    /// `true` when `capabilities` satisfy the requirement.
    pub fn met_by(&self, capabilities: &[Capability]) -> bool {
        match self {
            Requirement::Has(c) => capabilities.contains(c),
            Requirement::AnyOf(options) => options.iter().any(|c| capabilities.contains(c)),
        }
    }

    /// Words for feedback text (`a camera`, `a lidar or a camera`).
    pub fn describe(&self) -> String {
        match self {
            Requirement::Has(c) => format!("{c}"),
            Requirement::AnyOf(options) => options
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(" or "),
        }
    }
}

/// One behavior of the catalog.
#[derive(Debug, Clone)]
pub struct BehaviorSpec {
    /// Canonical name (`ugv_inspect`).
    pub name: &'static str,
    /// Python-style signature as the prompt shows it.
    pub signature: &'static str,
    /// The docstring the prompt shows.
    pub doc: &'static str,
    /// `true` for ground behaviors (capability argument `ugv_type`).
    pub ground: bool,
    /// What the robot must have.
    pub requires: Vec<Requirement>,
    /// What it returns.
    pub returns: &'static str,
}

/// The behavior catalog, in the order the prompt lists it.
pub fn catalog() -> Vec<BehaviorSpec> {
    use Capability::*;
    let sensing = Requirement::AnyOf(vec![Lidar, Camera]);
    vec![
        BehaviorSpec {
            name: "ugv_navigate",
            signature: "ugv_navigate(region_node: str, ugv_type: str = \"any\" | platform | robot_name) -> bool",
            doc: "Navigate to a region node of the semantic graph. It MUST be an existing region with a path from the robot.",
            ground: true,
            requires: vec![Requirement::Has(Drive)],
            returns: "success, or the reason it failed (e.g. a blocked edge)",
        },
        BehaviorSpec {
            name: "ugv_inspect",
            signature: "ugv_inspect(object_node: str, query: str, ugv_type: str = \"any\" | platform | robot_name) -> str",
            doc: "Navigate to the closest region connected to `object_node`, face it and ask a vision-language model about `query`; returns its answer. Subsumes navigation. Needs a camera.",
            ground: true,
            requires: vec![Requirement::Has(Drive), Requirement::Has(Camera)],
            returns: "the VLM's answer",
        },
        BehaviorSpec {
            name: "ugv_map_region",
            signature: "ugv_map_region(region_node: str, ugv_type: str = \"any\" | platform | robot_name) -> str",
            doc: "Navigate to `region_node`, gather a semantic description and discover nearby objects (added to the map). Subsumes navigation.",
            ground: true,
            requires: vec![Requirement::Has(Drive), sensing.clone()],
            returns: "a description and map updates",
        },
        BehaviorSpec {
            name: "ugv_explore_to_coord",
            signature: "ugv_explore_to_coord(x: float, y: float, ugv_type: str = \"any\" | platform | robot_name) -> str",
            doc: "Try to reach the coordinate (x, y), mapping new regions on the way; succeeds within about 10 m. Use it only when no existing node is within 10 m of the coordinate.",
            ground: true,
            requires: vec![Requirement::Has(Drive), sensing.clone()],
            returns: "map updates; success within 10 m",
        },
        BehaviorSpec {
            name: "ugv_explore_to_node",
            signature: "ugv_explore_to_node(region_node: str, ugv_type: str = \"any\" | platform | robot_name) -> str",
            doc: "Attempt to find a path to `region_node` through unmapped space. ONLY call this when the map has no path to it.",
            ground: true,
            requires: vec![Requirement::Has(Drive), sensing],
            returns: "map updates; success when the node is reached",
        },
        BehaviorSpec {
            name: "uav_map",
            signature: "uav_map(region_node: str) -> bool",
            doc: "Fly to a node of the graph and map that area from above. Returns map updates.",
            ground: false,
            requires: vec![Requirement::Has(Fly), Requirement::Has(OverheadCamera)],
            returns: "map updates (road regions, objects)",
        },
        BehaviorSpec {
            name: "uav_explore_to",
            signature: "uav_explore_to(x: float, y: float) -> str",
            doc: "Fly towards the (x, y) coordinate and map it from above to expand the semantic map. Returns map updates.",
            ground: false,
            requires: vec![Requirement::Has(Fly), Requirement::Has(OverheadCamera)],
            returns: "map updates (road regions, objects)",
        },
        BehaviorSpec {
            name: "set_labels",
            signature: "set_labels(labels: list[str], robot: str = \"any\") -> bool",
            doc: "Set the object classes the robots' open-vocabulary detectors and the UAV's segmenter look for (\"road\" is always kept for the UAV).",
            ground: false,
            requires: vec![],
            returns: "success; labels a backend cannot detect are reported",
        },
    ]
}

/// The catalog entry for a canonical behavior name.
pub fn spec(name: &str) -> Option<BehaviorSpec> {
    catalog().into_iter().find(|s| s.name == name)
}

/// The behaviors section of the planner prompt: one signature and docstring per behavior.
pub fn render_behaviors() -> String {
    catalog()
        .iter()
        .map(|s| format!("def {}:\n    \"\"\"{}\"\"\"", s.signature, s.doc))
        .collect::<Vec<_>>()
        .join("\n\n")
}
