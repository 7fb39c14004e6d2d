//! The loop-closure search of one keyframe, on a thread of its own.
//!
//! The branch and bound over a wide window is the SLAM's costliest step (hundreds of
//! milliseconds on the first revisit of a long loop), and it only reads what does not change
//! any more: the keyframe's scan and finished submaps. So [`Slam2d`](super::Slam2d) hands it
//! to a thread with copies of those and goes on with the front end; it takes the result at
//! its next search, `loop_every` keyframes later (or when the input ends), and only then
//! counts, confirms and adds the closures. Where the search ends does not depend on how
//! fast the thread ran, so the SLAM's result is the same live and offline, with or without
//! spare cores.

use std::sync::Arc;
use std::thread::JoinHandle;

use super::field::{Field, Pyramid};
use super::{Candidate, Found, SlamParams};

/// Where a candidate submap is searched: its hits (fine-cell centres, submap frame) and its
/// pyramid when one was built before.
#[derive(Debug, Clone)]
pub(super) struct Target {
    pub hits: Arc<Vec<(f64, f64)>>,
    pub pyramid: Option<Arc<Pyramid>>,
}

/// Everything one keyframe's search reads.
#[derive(Debug, Clone)]
pub(super) struct SearchJob {
    pub keyframe: usize,
    /// The keyframe's hits, sensor frame.
    pub points: Vec<(f64, f64)>,
    /// Path length at the keyframe, m.
    pub travelled: f64,
    pub candidates: Vec<(Candidate, Target)>,
    pub params: SlamParams,
}

/// One candidate searched: the match, if the branch and bound found one (its `alternative`
/// filled in when it passed the scan checks), and the submap's pyramid, for the cache.
#[derive(Debug, Clone)]
pub(super) struct Searched {
    pub candidate: Candidate,
    pub found: Option<Found>,
    pub pyramid: Arc<Pyramid>,
}

/// A search started: the thread, and the job to run again here should the thread be gone
/// (a clone of the SLAM has no thread, so it runs the job itself).
#[derive(Debug)]
pub(super) struct Search {
    job: Arc<SearchJob>,
    thread: Option<JoinHandle<(Vec<Searched>, f64)>>,
}

/// How long the loop-closure searches took on their thread, against the time the data gave
/// them: each is taken `loop_every` keyframes after its keyframe, and the front end waits
/// only for what is left of it then.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SearchTiming {
    /// Searches taken at a later keyframe.
    pub searches: usize,
    /// The longest one, s (wall time on its thread).
    pub longest_s: f64,
    /// The longest the front end would have waited for one with the data coming at its own
    /// pace: its time less the data's seconds between its keyframe and the one that took it.
    pub longest_wait_at_pace_s: f64,
}

impl Clone for Search {
    fn clone(&self) -> Self {
        Search {
            job: self.job.clone(),
            thread: None,
        }
    }
}

impl Search {
    /// Starts `job` on a thread; where no thread can be started, it runs at [`Search::join`].
    pub fn start(job: SearchJob) -> Self {
        let job = Arc::new(job);
        let on_thread = job.clone();
        let thread = std::thread::Builder::new()
            .name("slam-loop-search".into())
            .spawn(move || on_thread.timed_run())
            .ok();
        Search { job, thread }
    }

    /// The keyframe searched.
    pub fn keyframe(&self) -> usize {
        self.job.keyframe
    }

    /// The result and how long it took (s): the thread's, or the job run here when there
    /// is no thread or it failed.
    pub fn join(self) -> (Vec<Searched>, f64) {
        match self.thread.map(JoinHandle::join) {
            Some(Ok(out)) => out,
            _ => self.job.timed_run(),
        }
    }
}

impl SearchJob {
    fn timed_run(&self) -> (Vec<Searched>, f64) {
        let started = std::time::Instant::now();
        let out = self.run();
        (out, started.elapsed().as_secs_f64())
    }

    /// Searches every candidate in turn.
    fn run(&self) -> Vec<Searched> {
        self.candidates
            .iter()
            .map(|(c, target)| {
                let pyramid = target
                    .pyramid
                    .clone()
                    .unwrap_or_else(|| Arc::new(pyramid(&target.hits, &self.params)));
                let found = self
                    .match_candidate(c, &target.hits, &pyramid)
                    .map(|mut f| {
                        if self.passes_scan_checks(&f) {
                            f.alternative = self.alternative(&f, &pyramid);
                        }
                        f
                    });
                Searched {
                    candidate: *c,
                    found,
                    pyramid,
                }
            })
            .collect()
    }

    /// Whether a match agrees with the submap and pins the translation.
    pub fn passes_scan_checks(&self, f: &Found) -> bool {
        let p = &self.params;
        f.score >= p.loop_min_score
            && f.agreement >= p.loop_min_agreement
            && f.constraint >= p.loop_min_constraint
    }

    /// The branch-and-bound pose refined on the submap's field, with its scan checks; `None`
    /// when the search finds nothing.
    fn match_candidate(
        &self,
        c: &Candidate,
        hits: &[(f64, f64)],
        pyramid: &Pyramid,
    ) -> Option<Found> {
        let p = &self.params;
        let (coarse, coarse_score) =
            pyramid.search(&c.rel, &self.points, c.window, c.heading, p.loop_min_score)?;
        let mut f = Field::new(p.resolution, p.sigma);
        f.insert(hits);
        let (z, score) = f.refine(&coarse, &coarse, &self.points, (0.0, 0.0));
        Some(Found {
            keyframe: self.keyframe,
            candidate: *c,
            z,
            score,
            // "On a hit": within about 1.5 σ.
            agreement: f.agreement(&z, &self.points, (-1.125f64).exp()),
            constraint: f.translation_constraint(&z, &self.points),
            coarse,
            coarse_score,
            alternative: 0.0,
            travelled: self.travelled,
        })
    }

    /// How well another place of `f`'s search window matches its scan: the score of a pose
    /// beyond `loop_unique_radius` from the match reaching `loop_unique_ratio` of its score,
    /// over that score; 0 when there is none or the window holds no other place.
    fn alternative(&self, f: &Found, pyramid: &Pyramid) -> f64 {
        let c = f.candidate;
        let (radius, ratio) = (
            self.params.loop_unique_radius,
            self.params.loop_unique_ratio,
        );
        if c.window <= radius || f.coarse_score <= 0.0 {
            return 0.0;
        }
        let other = pyramid.any_excluding(
            &c.rel,
            &self.points,
            c.window,
            c.heading,
            ratio * f.coarse_score,
            (f.coarse.x, f.coarse.y, radius),
        );
        other.map_or(0.0, |(_, s)| s / f.coarse_score)
    }
}

/// The branch and bound's pyramid of a submap's likelihood field, levels up to ~3 m squares.
pub(super) fn pyramid(hits: &[(f64, f64)], params: &SlamParams) -> Pyramid {
    let mut f = Field::new(params.resolution, params.sigma);
    f.insert(hits);
    let depth = ((3.0f64 / params.resolution).log2().floor() as usize + 1).clamp(1, 8);
    Pyramid::new(&f, depth)
}

/// A submap's hits as fine-cell centres in its frame, the points its fields are built from.
pub(super) fn hit_points(
    hits: &std::collections::HashSet<(i32, i32)>,
    params: &SlamParams,
) -> Vec<(f64, f64)> {
    let f = Field::new(params.resolution, params.sigma);
    hits.iter().map(|&h| f.fine_center(h)).collect()
}
