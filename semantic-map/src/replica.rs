//! A map replica fed by several robots' batch streams: per-robot sequence numbers
//! (duplicates are no-ops, gaps are reported and the early batches held until the gap
//! fills), batches that refer to nodes not yet received are deferred and retried, and full
//! snapshots resynchronise. Nothing accepted is lost.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::delta::{ApplyReport, DeltaBatch};
use crate::error::{DeltaError, MapError};
use crate::map::SemanticMap;

/// A full map state that resynchronises a receiver (like Hydra's `full_update`): the map,
/// versions included, and the last sequence number applied per robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    /// Last applied sequence number per robot.
    pub seqs: BTreeMap<String, u64>,
    /// The map.
    pub map: SemanticMap,
}

/// Most batches held per robot while waiting for a gap to fill.
pub const MAX_PENDING_PER_ROBOT: usize = 4096;

/// What happened to a received batch.
#[derive(Debug, Clone, PartialEq)]
pub enum Receipt {
    /// Applied, with the batches it unblocked (held ones, or deferred ones from others).
    Applied {
        /// What the batch itself did.
        report: ApplyReport,
        /// (robot, seq) of further batches applied as a consequence.
        unblocked: Vec<(String, u64)>,
    },
    /// Already applied (same robot and seq): nothing done.
    Duplicate,
    /// Earlier batches of this robot are missing: held until they arrive. Ask the sender
    /// to resend `missing` (inclusive range), or for a snapshot.
    Gap {
        /// First missing sequence number.
        first_missing: u64,
        /// Last missing sequence number.
        last_missing: u64,
    },
    /// It refers to a node no batch received so far has added; it is kept and retried
    /// whenever another batch applies.
    Deferred(DeltaError),
}

/// A semantic map kept in sync with robots' delta streams.
#[derive(Debug, Clone, Default)]
pub struct MapReplica {
    map: SemanticMap,
    applied: BTreeMap<String, u64>,
    pending: BTreeMap<String, BTreeMap<u64, DeltaBatch>>,
    deferred: BTreeMap<String, DeltaBatch>,
}

fn is_causal(error: &DeltaError) -> bool {
    matches!(*error.error, MapError::UnknownNode { .. })
}

impl MapReplica {
    /// A replica starting from `map` (e.g. the prior map).
    pub fn new(map: SemanticMap) -> Self {
        MapReplica {
            map,
            ..Self::default()
        }
    }

    /// The current map.
    pub fn map(&self) -> &SemanticMap {
        &self.map
    }

    /// Last applied sequence number per robot.
    pub fn applied_seqs(&self) -> &BTreeMap<String, u64> {
        &self.applied
    }

    /// Last applied sequence number of `robot` (0 before its first batch).
    pub fn applied_seq(&self, robot: &str) -> u64 {
        self.applied.get(robot).copied().unwrap_or(0)
    }

    /// Robots with held or deferred batches, and the first seq each is waiting for.
    pub fn waiting_for(&self) -> BTreeMap<&str, u64> {
        self.pending
            .iter()
            .filter(|(_, held)| !held.is_empty())
            .map(|(robot, _)| (robot.as_str(), self.next_seq(robot)))
            .collect()
    }

    fn next_seq(&self, robot: &str) -> u64 {
        self.applied.get(robot).copied().unwrap_or(0) + 1
    }

    /// Receives one batch. An `Err` means the batch is invalid in itself (it is dropped and
    /// its sequence number consumed, so the stream does not stall); the map is unchanged.
    pub fn receive(&mut self, batch: DeltaBatch) -> Result<Receipt, DeltaError> {
        let next = self.next_seq(&batch.robot);
        if batch.seq < next
            || self
                .deferred
                .get(&batch.robot)
                .is_some_and(|d| d.seq == batch.seq)
        {
            return Ok(Receipt::Duplicate);
        }
        if batch.seq > next || self.deferred.contains_key(&batch.robot) {
            let held = self.pending.entry(batch.robot.clone()).or_default();
            let first_missing = next;
            if held.len() >= MAX_PENDING_PER_ROBOT && !held.contains_key(&batch.seq) {
                // Refuse to grow without bound; the sender must resend later.
                return Ok(Receipt::Gap {
                    first_missing,
                    last_missing: batch.seq,
                });
            }
            held.insert(batch.seq, batch);
            let last_missing = (first_missing..)
                .take_while(|s| !held.contains_key(s))
                .last()
                .unwrap_or(first_missing);
            return Ok(Receipt::Gap {
                first_missing,
                last_missing,
            });
        }
        match self.map.apply(&batch) {
            Ok(report) => {
                self.applied.insert(batch.robot.clone(), batch.seq);
                let mut unblocked = Vec::new();
                self.drain(&batch.robot, &mut unblocked);
                self.retry_deferred(&mut unblocked);
                Ok(Receipt::Applied { report, unblocked })
            }
            Err(error) if is_causal(&error) => {
                self.deferred.insert(batch.robot.clone(), batch);
                Ok(Receipt::Deferred(error))
            }
            Err(error) => {
                self.applied.insert(batch.robot.clone(), batch.seq);
                Err(error)
            }
        }
    }

    /// Applies held batches of `robot` that are now next in line.
    fn drain(&mut self, robot: &str, unblocked: &mut Vec<(String, u64)>) {
        loop {
            if self.deferred.contains_key(robot) {
                return;
            }
            let next = self.next_seq(robot);
            let Some(batch) = self
                .pending
                .get_mut(robot)
                .and_then(|held| held.remove(&next))
            else {
                return;
            };
            match self.map.apply(&batch) {
                Ok(_) => {
                    self.applied.insert(robot.to_string(), next);
                    unblocked.push((robot.to_string(), next));
                }
                Err(error) if is_causal(&error) => {
                    self.deferred.insert(robot.to_string(), batch);
                    return;
                }
                Err(_) => {
                    self.applied.insert(robot.to_string(), next);
                }
            }
        }
    }

    /// Retries deferred batches until none applies any more.
    fn retry_deferred(&mut self, unblocked: &mut Vec<(String, u64)>) {
        loop {
            let mut progress = false;
            let robots: Vec<String> = self.deferred.keys().cloned().collect();
            for robot in robots {
                let batch = self.deferred.remove(&robot).expect("listed");
                match self.map.apply(&batch) {
                    Ok(_) => {
                        self.applied.insert(robot.clone(), batch.seq);
                        unblocked.push((robot.clone(), batch.seq));
                        self.drain(&robot, unblocked);
                        progress = true;
                    }
                    Err(error) if is_causal(&error) => {
                        self.deferred.insert(robot, batch);
                    }
                    Err(_) => {
                        self.applied.insert(robot.clone(), batch.seq);
                        self.drain(&robot, unblocked);
                        progress = true;
                    }
                }
            }
            if !progress {
                return;
            }
        }
    }

    /// A full snapshot of the replica.
    pub fn snapshot(&self) -> MapSnapshot {
        MapSnapshot {
            seqs: self.applied.clone(),
            map: self.map.clone(),
        }
    }

    /// Replaces the replica's state with a snapshot; held batches already covered by it are
    /// dropped and the rest applied where they now follow on.
    pub fn resync(&mut self, snapshot: MapSnapshot) -> Vec<(String, u64)> {
        self.map = snapshot.map;
        self.applied = snapshot.seqs;
        let applied = &self.applied;
        for (robot, held) in &mut self.pending {
            let done = applied.get(robot).copied().unwrap_or(0);
            held.retain(|&seq, _| seq > done);
        }
        self.deferred
            .retain(|robot, b| b.seq > applied.get(robot).copied().unwrap_or(0));
        let mut unblocked = Vec::new();
        let robots: Vec<String> = self.pending.keys().cloned().collect();
        for robot in robots {
            self.drain(&robot, &mut unblocked);
        }
        self.retry_deferred(&mut unblocked);
        unblocked
    }
}
