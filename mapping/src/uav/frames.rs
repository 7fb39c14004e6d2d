//! The per-frame step of UAV mapping, shared by the virtual flight ([`super::flight`]) and a
//! flying robot's on-board mapper: one segmented, georegistered overhead frame goes into the
//! road graph (the paper's or the skeleton variant), its object masks become object nodes
//! joined to the closest region, and what changed since the last delta comes out as one
//! delta batch.

use semantic_map::delta::DeltaBatch;
use semantic_map::diff::diff;
use semantic_map::map::SemanticMap;

use super::Result;
use super::geo::Georegistration;
use super::graph::RoadGraph;
use super::objects::{add_objects, object_sightings};
use super::paper::{PaperGraph, PaperParams};
use super::raster::BinaryMask;
use super::skeleton::{SkeletonGraph, SkeletonParams};

/// Which road-graph algorithm to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The paper's: one node per image, joined incrementally.
    Paper,
    /// The full skeleton per image, merged across images.
    Skeleton,
}

/// Settings of the per-frame mapper.
#[derive(Debug, Clone, Copy)]
pub struct FrameMapperConfig {
    /// The road-graph algorithm.
    pub variant: Variant,
    /// Paper-variant settings.
    pub paper: PaperParams,
    /// Skeleton-variant settings.
    pub skeleton: SkeletonParams,
    /// Object components smaller than this (image pixels) are ignored.
    pub min_object_px: usize,
    /// Sightings of one label within this distance (metres) are one object.
    pub same_object_m: f64,
}

impl FrameMapperConfig {
    /// Defaults of `variant`: objects of any size, one object per label within 3 m.
    pub fn new(variant: Variant) -> Self {
        FrameMapperConfig {
            variant,
            paper: PaperParams::default(),
            skeleton: SkeletonParams::default(),
            min_object_px: 1,
            same_object_m: 3.0,
        }
    }
}

/// One overhead frame, segmented and georegistered.
#[derive(Debug, Clone, Copy)]
pub struct SegmentedFrame<'a> {
    /// Names the frame in errors (`footprint 3`, `overhead frame at t=12.0 s`).
    pub what: &'a str,
    /// The road mask, image-sized.
    pub road: &'a BinaryMask,
    /// One mask per object class (label, mask), image-sized.
    pub objects: &'a [(String, BinaryMask)],
    /// Where the image lies on the ground.
    pub geo: &'a Georegistration,
    /// Ground area of one image pixel, m².
    pub pixel_area_m2: f64,
}

/// The road graph being built, in either variant.
enum Graph {
    Paper(PaperGraph),
    Skeleton(SkeletonGraph),
}

/// The road graph of one flight and the map last published from it.
pub struct FrameMapper {
    config: FrameMapperConfig,
    graph: Graph,
    frames: usize,
    published: SemanticMap,
}

impl FrameMapper {
    /// An empty graph.
    pub fn new(config: FrameMapperConfig) -> Self {
        let graph = match config.variant {
            Variant::Paper => Graph::Paper(PaperGraph::new(config.paper)),
            Variant::Skeleton => Graph::Skeleton(SkeletonGraph::new(config.skeleton)),
        };
        FrameMapper {
            config,
            graph,
            frames: 0,
            published: SemanticMap::new(),
        }
    }

    /// Frames added so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The road graph so far.
    pub fn graph(&self) -> &RoadGraph {
        match &self.graph {
            Graph::Paper(p) => &p.graph,
            Graph::Skeleton(s) => &s.graph,
        }
    }

    /// The road graph, consuming the mapper.
    pub fn into_graph(self) -> RoadGraph {
        match self.graph {
            Graph::Paper(p) => p.graph,
            Graph::Skeleton(s) => s.graph,
        }
    }

    /// The map of the last [`FrameMapper::delta`].
    pub fn published(&self) -> &SemanticMap {
        &self.published
    }

    /// Adds the frame's roads (the skeleton variant skips a frame without road pixels) and its
    /// objects to the graph.
    pub fn add(&mut self, frame: &SegmentedFrame) -> Result<()> {
        let index = self.frames;
        let graph = match &mut self.graph {
            Graph::Paper(paper) => {
                let others = BinaryMask {
                    width: frame.road.width,
                    height: frame.road.height,
                    data: frame.road.data.iter().map(|&b| !b).collect(),
                };
                paper.add_image(frame.what, index, frame.road, &others, frame.geo)?;
                &mut paper.graph
            }
            Graph::Skeleton(skeleton) => {
                if frame.road.count() > 0 {
                    skeleton.add_image(frame.what, index, frame.road, frame.geo)?;
                }
                &mut skeleton.graph
            }
        };
        self.frames += 1;
        let sightings = object_sightings(frame.road, frame.objects, self.config.min_object_px);
        add_objects(
            graph,
            &sightings,
            frame.geo,
            frame.what,
            frame.pixel_area_m2,
            self.config.same_object_m,
        )?;
        Ok(())
    }

    /// What changed in the graph's map since the last call, as `robot`'s batch `seq` at
    /// `stamp` (a heartbeat batch when nothing did).
    pub fn delta(&mut self, robot: &str, seq: u64, stamp: f64) -> Result<DeltaBatch> {
        let current = self.graph().to_semantic_map(robot, stamp)?;
        let batch = diff(&self.published, &current, robot, seq, stamp);
        self.published = current;
        Ok(batch)
    }
}
