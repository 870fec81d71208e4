//! Monte-Carlo tree search over product states with a transposition table (paper Sec. 4.2–4.4).
//!
//! Statistics live per node — a product state, plus the remaining moves in time-aware
//! mode — and persist across steps and episodes, because the product graph revisits
//! states. A simulation descends by PUCT, `Q + c·P·sqrt(ΣN)/(1+N)` with random tie-breaks,
//! samples each move from the simulator (or, configured so, from its past answers: see
//! [`super::simulator`]), and stops at acceptance (the success reward), the
//! rejecting sink or the depth limit (the failure value), or a node never seen (expanded
//! with the evaluator's prior; its value is a constant until the first satisfying episode,
//! the network's after). The value is backed up along the path: as a running mean of
//! returns (the paper's), or — [`Backup::Bellman`] — as the expectation over the successors
//! observed so far of their best value, which turns the table into dynamic programming on
//! the empirical model and converges much faster in stochastic worlds.

use super::config::{Backup, SearchConfig};
use super::exploration::Frontier;
use super::node_index::NodeIndex;
use super::simulator::Simulator;
use crate::network::{ACTIONS, NetworkError};
use crate::product::{Product, ProductState, Semantics};
use crate::world::Action;
use rand::Rng;
use serde::{Deserialize, Serialize};
use smallvec::SmallVec;

/// The search statistics of one node.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NodeStats {
    /// N(s, a).
    pub visits: [u32; ACTIONS],
    /// W(s, a): the sum of backed-up values.
    pub value_sum: [f32; ACTIONS],
    /// P(s, a): the prior from the network when the node was expanded.
    pub prior: [f32; ACTIONS],
}

impl NodeStats {
    pub fn total_visits(&self) -> u32 {
        self.visits.iter().sum()
    }

    /// Q(s, a) = W/N, or 0 for an action never tried.
    pub fn q(&self, action: usize) -> f32 {
        if self.visits[action] == 0 { 0.0 } else { self.value_sum[action] / self.visits[action] as f32 }
    }

    /// The tried action with the highest Q, lowest index on ties; `None` if none was tried.
    pub fn best_valued(&self) -> Option<Action> {
        self.best_valued_from(1)
    }

    /// [`best_valued`](Self::best_valued) among the actions visited at least half as often
    /// as the most visited: a rarely tried move's Q rests on few answers, and the highest
    /// of such estimates is the luckiest, not the best.
    pub fn best_well_visited(&self) -> Option<Action> {
        let most = self.visits.iter().copied().max().unwrap_or(0);
        self.best_valued_from(most.div_ceil(2).max(1))
    }

    /// The action with the highest Q among those visited at least `least` times.
    fn best_valued_from(&self, least: u32) -> Option<Action> {
        let tried = (0..ACTIONS).filter(|&a| self.visits[a] >= least);
        let best = tried.fold(None, |best: Option<usize>, a| match best {
            Some(b) if self.q(b) >= self.q(a) => Some(b),
            _ => Some(a),
        })?;
        Action::from_index(best)
    }

    /// The most visited action (Eq. 4.2), lowest index on ties; `None` if never visited.
    pub fn most_visited(&self) -> Option<Action> {
        let best = (0..ACTIONS).max_by_key(|&a| (self.visits[a], std::cmp::Reverse(a)))?;
        (self.visits[best] > 0).then(|| Action::from_index(best).expect("four actions"))
    }
}

/// Where the search's statistics are kept: a node per product state (and remaining moves,
/// in time-aware mode).
///
/// The layout is chosen for the hot loop, which is bound by memory latency (two actors on
/// two cores contend for it): successor lists are inline, and each node's Bellman value is
/// kept in a dense column so that an expectation over successors reads 4 bytes per
/// successor instead of its whole statistics.
#[derive(Clone, Debug)]
pub struct SearchTree {
    /// 1, or T in time-aware mode.
    time_slots: usize,
    /// Node key → index into `nodes`.
    index: NodeIndex,
    nodes: Vec<NodeStats>,
    keys: Vec<u64>,
    /// Bellman backups only: per node and action, the successors seen and how often.
    successors: Vec<[Seen; ACTIONS]>,
    /// Per node, the value it was given when expanded (its value until an action is tried).
    leaf_values: Vec<f32>,
    /// Per node, its value for Bellman backups (see [`SearchTree::refresh`]), kept up to
    /// date with `nodes` by Bellman backups, merges and sweeps; mean backups never read it
    /// and leave it alone (refreshing cost them a tenth of their speed).
    values: Vec<f32>,
    /// Per time slot (moves left, clamped), its nodes in slot order: the sweep's
    /// deepest-first order, kept as nodes are added instead of sorted at every sweep
    /// (the sort was 1–2% of an actor's time in a profile).
    by_time: Vec<Vec<u32>>,
    /// What the last [`SearchTree::take_deltas`] reported, when tracked (actors report
    /// their gains to the learner, which merges every actor's statistics).
    reported: Option<Reported>,
    /// [`MAX_TREE_NODES`], lower in tests.
    max_nodes: usize,
}

/// The successors seen after one action and how often. A move has at most three
/// outcomes in these worlds (the intended one and two slips), so the list stays inline.
type Seen = SmallVec<[(Target, u32); 3]>;

/// Passes a sweep (and an absorption) makes over a tree without time slots, which may
/// have cycles.
pub const SWEEP_PASSES: usize = 3;

/// The most nodes a search tree keeps (a few hundred bytes each). Past it a simulation
/// that reaches a state not in the tree values it as a leaf without keeping it, and
/// merged reports add no new nodes; the root of a search is kept all the same. Static
/// maps stay far below it; with people walking nearly every simulation meets a new state,
/// and a tree without a bound grew without end (docs/measurements.md, "The peers among
/// people").
pub const MAX_TREE_NODES: usize = 1 << 22;

/// Adds `count` sightings of `target` to `seen`.
fn see(seen: &mut Seen, target: Target, count: u32) {
    match seen.iter_mut().find(|(t, _)| *t == target) {
        Some((_, n)) => *n += count,
        None => seen.push((target, count)),
    }
}

/// What a tracked tree's nodes held at its last report: a report is the difference. A
/// node untouched since holds just that, so only a node's first backup after a report
/// copies its statistics here (and sets its bit); later backups find the bit set and
/// touch nothing else. (A record of increments per node, updated at every backup, was 8%
/// of an actor's time on the office world, most of it cache misses.)
#[derive(Clone, Debug)]
struct Reported {
    /// Mean backups report their value-sum increments; Bellman backups recompute Q from
    /// the successors, so their reports carry none.
    value_sums: bool,
    /// Per node slot, one bit: backed up or expanded here since the last report.
    touched: Bitset,
    /// Per node slot, one bit: expanded here since the last report (its prior and leaf
    /// value go with it).
    expanded: Bitset,
    /// Per touched node slot, what it held at the last report plus what was absorbed
    /// since (not this tree's to report); meaningless for untouched slots.
    visits: Vec<[u32; ACTIONS]>,
    value_sum: Vec<[f32; ACTIONS]>,
    successors: Vec<[Seen; ACTIONS]>,
}

/// One bit per node slot, grown on demand.
#[derive(Clone, Debug, Default)]
struct Bitset(Vec<u64>);

impl Bitset {
    #[inline]
    fn set(&mut self, slot: usize) {
        let word = slot / 64;
        if word >= self.0.len() {
            self.0.resize(word + 1, 0);
        }
        self.0[word] |= 1 << (slot % 64);
    }

    fn contains(&self, slot: usize) -> bool {
        self.0.get(slot / 64).is_some_and(|w| w & (1 << (slot % 64)) != 0)
    }

    /// The set slots in increasing order; the set is empty afterwards.
    fn drain(&mut self) -> Vec<usize> {
        let mut slots = Vec::new();
        for (i, word) in self.0.iter_mut().enumerate() {
            let mut w = std::mem::take(word);
            while w != 0 {
                slots.push(i * 64 + w.trailing_zeros() as usize);
                w &= w - 1;
            }
        }
        slots
    }
}

impl Reported {
    /// Makes room for `slot` in the per-node columns.
    fn reach(&mut self, slot: usize) {
        if self.visits.len() <= slot {
            self.visits.resize(slot + 1, [0; ACTIONS]);
            self.value_sum.resize(slot + 1, [0.0; ACTIONS]);
            self.successors.resize(slot + 1, Default::default());
        }
    }
}

/// Where a simulated move led, in a form that is the same in every tree: a node key or
/// one of the run's two ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Successor {
    Node(NodeKey),
    Success,
    Failure,
}

/// What one node learned since the previous report (or, in a snapshot, everything it
/// holds): what an actor sends and the learner adds to the merged statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeDelta {
    pub key: NodeKey,
    /// How the node was expanded: reported once, with the report that follows its
    /// expansion (and in every snapshot); the first report wins.
    pub expansion: Option<Expansion>,
    /// Increments of N(s, a) and (mean backups) of W(s, a).
    pub visits: [u32; ACTIONS],
    pub value_sum: [f32; ACTIONS],
    /// Bellman backups: (action, successor, count) increments.
    pub successors: Vec<(usize, Successor, u32)>,
}

/// What a node is given when it is expanded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Expansion {
    /// P(s, a) from the network.
    pub prior: [f32; ACTIONS],
    /// Its value until an action is tried.
    pub leaf_value: f32,
}

/// Why statistics could not be merged.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MergeError {
    #[error("node key {key} is outside this product's {nodes} nodes")]
    KeyOutOfRange { key: NodeKey, nodes: usize },
    #[error("node key {key}: action {action} does not exist")]
    BadAction { key: NodeKey, action: usize },
    #[error("node key {key}: a prior or value is not finite")]
    NotFinite { key: NodeKey },
    #[error(
        "node key {key}: {what} is outside what a search can back up (|value| <= {bound} per visit, priors in [0, 1])"
    )]
    OutOfRange { key: NodeKey, what: &'static str, bound: f32 },
}

/// Whether the values of `deltas` are ones a search could have backed up, each value at
/// most `bound` in magnitude (the largest of the search's rewards and leaf values): sums
/// of such values stay finite, so a merged tree and its checkpoints do too.
pub fn check_value_ranges(deltas: &[NodeDelta], bound: f32) -> Result<(), MergeError> {
    // Sums of up to 2^32 values of float rounding: a relative slack.
    let slack = |visits: u32| visits as f32 * bound * 1.001 + 1e-3;
    for d in deltas {
        let out = |what| Err(MergeError::OutOfRange { key: d.key, what, bound });
        if let Some(e) = &d.expansion {
            if !e.prior.iter().all(|p| (0.0..=1.0).contains(p)) {
                return out("a prior");
            }
            if e.leaf_value.abs() > bound {
                return out("the leaf value");
            }
        }
        if d.value_sum.iter().zip(&d.visits).any(|(w, &n)| w.abs() > slack(n)) {
            return out("a value sum");
        }
    }
    Ok(())
}

/// Where a simulated move led inside one tree: a node's slot, or one of the run's two
/// ends, packed in 4 bytes (slots stay below the two reserved values).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Target(u32);

impl Target {
    const SUCCESS: Target = Target(u32::MAX);
    const FAILURE: Target = Target(u32::MAX - 1);

    fn node(slot: usize) -> Target {
        debug_assert!(slot < Self::FAILURE.0 as usize);
        Target(slot as u32)
    }

    fn slot(self) -> Option<usize> {
        (self.0 < Self::FAILURE.0).then_some(self.0 as usize)
    }

    /// The value of a run's end: `success` for acceptance, `failure` otherwise.
    fn end_value(self, success: f32, failure: f32) -> f32 {
        if self == Target::SUCCESS { success } else { failure }
    }
}

/// The identity of a node: a dense product-state index and, in time-aware mode, the
/// remaining moves.
pub type NodeKey = u64;

/// The key of `state` with `remaining` moves left among `time_slots` slots (1 when the
/// remaining time is not part of the state; larger remainders share the last slot).
#[inline]
pub fn node_key(product: &Product, state: ProductState, remaining: usize, time_slots: usize) -> NodeKey {
    let slot = if time_slots > 1 { remaining.min(time_slots - 1) } else { 0 };
    (product.key_index(state) * time_slots + slot) as NodeKey
}

impl SearchTree {
    /// An empty tree for `product`; `horizon` bounds the remaining moves in time-aware mode.
    pub fn new(product: &Product, horizon: usize, time_aware: bool) -> SearchTree {
        let time_slots = if time_aware { horizon.max(1) } else { 1 };
        SearchTree {
            time_slots,
            index: NodeIndex::new(product.states() * time_slots),
            nodes: Vec::new(),
            keys: Vec::new(),
            successors: Vec::new(),
            leaf_values: Vec::new(),
            values: Vec::new(),
            by_time: vec![Vec::new(); time_slots],
            reported: None,
            max_nodes: MAX_TREE_NODES,
        }
    }

    /// Starts recording what is learned, for [`SearchTree::take_deltas`], with the
    /// search's `backup` (which says whether reports carry value sums). What the tree
    /// already holds counts as reported.
    pub fn track_deltas(&mut self, backup: Backup) {
        self.reported.get_or_insert_with(|| Reported {
            value_sums: backup == Backup::Mean,
            touched: Bitset::default(),
            expanded: Bitset::default(),
            visits: Vec::new(),
            value_sum: Vec::new(),
            successors: Vec::new(),
        });
    }

    /// Called before a backup changes `slot`, when tracked: the first since the last
    /// report keeps what the node held, which that report covered.
    #[inline]
    fn note(&mut self, slot: usize) {
        let Some(reported) = &mut self.reported else { return };
        if !reported.touched.contains(slot) {
            reported.touched.set(slot);
            reported.reach(slot);
            reported.visits[slot] = self.nodes[slot].visits;
            reported.value_sum[slot] = self.nodes[slot].value_sum;
            reported.successors[slot].clone_from(&self.successors[slot]);
        }
    }

    fn successor(&self, target: Target) -> Successor {
        match target {
            Target::SUCCESS => Successor::Success,
            Target::FAILURE => Successor::Failure,
            Target(slot) => Successor::Node(self.keys[slot as usize]),
        }
    }

    /// Where `successor` is in this tree; `None` for a node it does not hold.
    fn target(&self, successor: Successor) -> Option<Target> {
        match successor {
            Successor::Node(key) => self.slot(key).map(Target::node),
            Successor::Success => Some(Target::SUCCESS),
            Successor::Failure => Some(Target::FAILURE),
        }
    }

    /// The (action, successor, count) list of per-action successor lists.
    fn successor_list(&self, seen: &[Seen; ACTIONS]) -> Vec<(usize, Successor, u32)> {
        (0..ACTIONS).flat_map(|a| seen[a].iter().map(move |&(t, n)| (a, self.successor(t), n))).collect()
    }

    /// What was learned since the previous call, node by node in slot order (empty when
    /// not tracked).
    pub fn take_deltas(&mut self) -> Vec<NodeDelta> {
        let Some(mut reported) = self.reported.take() else { return Vec::new() };
        let touched = reported.touched.drain();
        let deltas = touched
            .into_iter()
            .map(|slot| {
                let (now, then) = (&self.nodes[slot], &reported);
                let mut delta = NodeDelta {
                    key: self.keys[slot],
                    expansion: then.expanded.contains(slot).then(|| self.expansion(slot)),
                    visits: std::array::from_fn(|a| now.visits[a] - then.visits[slot][a]),
                    value_sum: [0.0; ACTIONS],
                    successors: Vec::new(),
                };
                if then.value_sums {
                    delta.value_sum = std::array::from_fn(|a| now.value_sum[a] - then.value_sum[slot][a]);
                }
                for (action, seen) in self.successors[slot].iter().enumerate() {
                    for &(target, count) in seen {
                        let before =
                            then.successors[slot][action].iter().find(|(t, _)| *t == target).map_or(0, |s| s.1);
                        if count > before {
                            delta.successors.push((action, self.successor(target), count - before));
                        }
                    }
                }
                delta
            })
            .collect();
        reported.expanded.drain();
        self.reported = Some(reported);
        deltas
    }

    fn expansion(&self, slot: usize) -> Expansion {
        Expansion { prior: self.nodes[slot].prior, leaf_value: self.leaf_values[slot] }
    }

    /// Everything the tree holds, as deltas that rebuild it when merged into an empty tree.
    pub fn snapshot(&self) -> Vec<NodeDelta> {
        self.oldest(self.nodes.len())
    }

    /// The first `count` nodes the tree took (all of them if fewer), as in a snapshot.
    pub fn oldest(&self, count: usize) -> Vec<NodeDelta> {
        (0..self.nodes.len().min(count))
            .map(|slot| NodeDelta {
                key: self.keys[slot],
                expansion: Some(self.expansion(slot)),
                visits: self.nodes[slot].visits,
                value_sum: self.nodes[slot].value_sum,
                successors: self.successor_list(&self.successors[slot]),
            })
            .collect()
    }

    /// Whether `deltas` fit this tree: keys inside the product, actions that exist, finite
    /// priors and values. [`SearchTree::merge`] refuses what this refuses.
    pub fn check(&self, deltas: &[NodeDelta]) -> Result<(), MergeError> {
        let nodes = self.index.key_space();
        let in_range =
            |key: NodeKey| if (key as usize) < nodes { Ok(()) } else { Err(MergeError::KeyOutOfRange { key, nodes }) };
        for d in deltas {
            in_range(d.key)?;
            let expansion = d.expansion.iter().flat_map(|e| e.prior.iter().chain([&e.leaf_value]));
            if !expansion.chain(&d.value_sum).all(|v| v.is_finite()) {
                return Err(MergeError::NotFinite { key: d.key });
            }
            for &(action, successor, _) in &d.successors {
                if action >= ACTIONS {
                    return Err(MergeError::BadAction { key: d.key, action });
                }
                if let Successor::Node(key) = successor {
                    in_range(key)?;
                }
            }
        }
        Ok(())
    }

    /// Adds another tree's deltas to this one: visits, mean-backup values and observed
    /// successors add up; a node new here takes the reported expansion. The deltas are
    /// checked first, so that a refused batch changes nothing. Bellman values are stale
    /// until the next [`SearchTree::sweep`]. Returns how many node deltas and successors
    /// were skipped because their node's expansion never arrived (its report was lost).
    pub fn merge(&mut self, deltas: &[NodeDelta]) -> Result<usize, MergeError> {
        self.check(deltas)?;
        for d in deltas {
            if let (None, Some(e)) = (self.slot(d.key), d.expansion)
                && !self.is_full()
            {
                self.insert(d.key, e.prior, e.leaf_value);
            }
        }
        let mut skipped = 0;
        for d in deltas {
            let Some(slot) = self.slot(d.key) else {
                skipped += 1;
                continue;
            };
            for a in 0..ACTIONS {
                self.nodes[slot].visits[a] = self.nodes[slot].visits[a].saturating_add(d.visits[a]);
                self.nodes[slot].value_sum[a] += d.value_sum[a];
            }
            self.refresh(slot);
            for &(action, successor, count) in &d.successors {
                let Some(target) = self.target(successor) else {
                    skipped += 1;
                    continue;
                };
                see(&mut self.successors[slot][action], target, count);
            }
        }
        Ok(skipped)
    }

    /// Merges what other actors' trees gained (forwarded by the learner) into this one
    /// without reporting it again: the tracked report holds this tree's own gains only, so
    /// nothing echoes back and is counted twice. With `bellman` (the search's success and
    /// failure values), the touched nodes' Q are recomputed at once, deepest first, from
    /// the successors now known: the next simulation reads them, long before a sweep.
    /// Without time-awareness the tree may have cycles and there is no deepest first: the
    /// touched nodes are recomputed in [`SWEEP_PASSES`] passes, as a sweep would.
    /// Returns what [`SearchTree::merge`] skipped.
    pub fn absorb(&mut self, deltas: &[NodeDelta], bellman: Option<(f32, f32)>) -> Result<usize, MergeError> {
        let own = self.reported.take();
        let merged = self.merge(deltas);
        self.reported = own;
        let skipped = merged?;
        if let Some(mut reported) = self.reported.take() {
            // What arrived counts as reported, so the difference stays this tree's own; an
            // untouched node's record is the node itself, which the merge has already grown.
            for d in deltas {
                let Some(slot) = self.slot(d.key).filter(|&s| reported.touched.contains(s)) else { continue };
                for a in 0..ACTIONS {
                    reported.visits[slot][a] = reported.visits[slot][a].saturating_add(d.visits[a]);
                    reported.value_sum[slot][a] += d.value_sum[a];
                }
                for &(action, successor, count) in &d.successors {
                    let Some(target) = self.target(successor) else { continue };
                    see(&mut reported.successors[slot][action], target, count);
                }
            }
            self.reported = Some(reported);
        }
        if let Some((success, failure)) = bellman {
            // Deepest first: (time slot, node slot), each node once.
            let mut touched: Vec<(usize, usize)> =
                deltas.iter().filter_map(|d| self.slot(d.key)).map(|s| (self.time_slot(s), s)).collect();
            touched.sort_unstable();
            touched.dedup();
            for _ in 0..self.passes(SWEEP_PASSES) {
                for &(_, slot) in &touched {
                    self.recompute(slot, success, failure);
                }
            }
        }
        Ok(skipped)
    }

    /// The key of `state` with `remaining` moves left (clamped to the tree's horizon).
    #[inline]
    pub fn key(&self, product: &Product, state: ProductState, remaining: usize) -> NodeKey {
        node_key(product, state, remaining, self.time_slots)
    }

    /// 1, or the horizon in time-aware mode.
    pub fn time_slots(&self) -> usize {
        self.time_slots
    }

    /// How many node keys there can be: product states × time slots.
    pub fn key_space(&self) -> usize {
        self.index.key_space()
    }

    #[inline]
    pub fn get(&self, key: NodeKey) -> Option<&NodeStats> {
        self.index.get(key).map(|i| &self.nodes[i])
    }

    #[inline]
    fn slot(&self, key: NodeKey) -> Option<usize> {
        self.index.get(key)
    }

    /// Whether the tree holds [`MAX_TREE_NODES`].
    pub fn is_full(&self) -> bool {
        self.nodes.len() >= self.max_nodes
    }

    fn insert(&mut self, key: NodeKey, prior: [f32; ACTIONS], leaf_value: f32) -> usize {
        let i = self.nodes.len();
        self.index.set(key, i);
        self.nodes.push(NodeStats { prior, ..NodeStats::default() });
        self.keys.push(key);
        self.successors.push(Default::default());
        self.leaf_values.push(leaf_value);
        self.values.push(leaf_value);
        let time = self.time_slot(i);
        self.by_time[time].push(i as u32);
        // A new node holds nothing yet, so its record (what was reported) is empty.
        self.note(i);
        if let Some(reported) = &mut self.reported {
            reported.expanded.set(i);
        }
        i
    }

    /// Records one more sighting of `target` after `action` at `slot` and sets that
    /// action's Q to the expectation over what was seen (a Bellman backup).
    fn back_up(&mut self, slot: usize, action: usize, target: Target, success: f32, failure: f32) {
        see(&mut self.successors[slot][action], target, 1);
        self.nodes[slot].visits[action] += 1;
        self.set_expected_value(slot, action, success, failure);
        self.refresh(slot);
    }

    /// Recomputes every Bellman Q from the successors observed so far, deepest nodes first
    /// (fewest moves left), so that what one simulation learned deep in the tree reaches
    /// every ancestor, not only those on its path: dynamic programming on the empirical
    /// model. Without time-awareness the tree may have cycles; `passes` sweeps are made.
    pub fn sweep(&mut self, success: f32, failure: f32, passes: usize) {
        let by_time = std::mem::take(&mut self.by_time);
        for _ in 0..self.passes(passes) {
            for &slot in by_time.iter().flatten() {
                self.recompute(slot as usize, success, failure);
            }
        }
        self.by_time = by_time;
    }

    /// Values again every node no action has been tried at, by `value` of its product
    /// state. Before the first success a leaf is valued by the frontier (see
    /// `method::exploration`), which moves as the simulator answers: a leaf expanded
    /// episodes ago would otherwise keep the optimism of a place explored since, and
    /// draw the search back to it. A sweep then carries the new values up.
    /// `value` is given the state and its moves left (`usize::MAX` without time-awareness).
    pub fn revalue_leaves(&mut self, product: &Product, value: impl Fn(ProductState, usize) -> f32) {
        for slot in 0..self.nodes.len() {
            if self.nodes[slot].total_visits() == 0 {
                let state = product.state_at(self.keys[slot] as usize / self.time_slots);
                let remaining = if self.time_slots > 1 { self.time_slot(slot) } else { usize::MAX };
                self.leaf_values[slot] = value(state, remaining);
                self.refresh(slot);
            }
        }
    }

    /// How many passes recomputing values takes: one when time slots order the nodes
    /// (successors always have fewer moves left), else `passes` (the tree may have cycles).
    fn passes(&self, passes: usize) -> usize {
        if self.time_slots > 1 { 1 } else { passes.max(1) }
    }

    /// The time slot of the node at `slot` (0: no move left; always 0 without time-awareness).
    fn time_slot(&self, slot: usize) -> usize {
        self.keys[slot] as usize % self.time_slots
    }

    /// Sets every tried action's Q at `slot` to its expectation over the observed
    /// successors, and the node's value with them.
    fn recompute(&mut self, slot: usize, success: f32, failure: f32) {
        for action in 0..ACTIONS {
            if !self.successors[slot][action].is_empty() {
                self.set_expected_value(slot, action, success, failure);
            }
        }
        self.refresh(slot);
    }

    /// Sets Q(slot, action) to its value under the empirical successor distribution.
    fn set_expected_value(&mut self, slot: usize, action: usize, success: f32, failure: f32) {
        let (mut total, mut count) = (0.0f32, 0u32);
        for &(target, n) in &self.successors[slot][action] {
            let v = match target.slot() {
                Some(s) => self.values[s],
                None => target.end_value(success, failure),
            };
            total += v * n as f32;
            count += n;
        }
        let q = total / count.max(1) as f32;
        let stats = &mut self.nodes[slot];
        stats.value_sum[action] = q * stats.visits[action] as f32;
    }

    /// Brings a node's value for Bellman backups up to date with its statistics: its best
    /// tried action's Q, or its leaf value. Every change to a node's visits or values
    /// calls this.
    fn refresh(&mut self, slot: usize) {
        let stats = &self.nodes[slot];
        self.values[slot] = (0..ACTIONS)
            .filter(|&a| stats.visits[a] > 0)
            .map(|a| stats.q(a))
            .fold(None, |best: Option<f32>, q| Some(best.map_or(q, |b| b.max(q))))
            .unwrap_or(self.leaf_values[slot]);
    }

    /// Number of expanded nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Every expanded node with its key.
    pub fn nodes(&self) -> impl Iterator<Item = (NodeKey, &NodeStats)> {
        self.keys.iter().copied().zip(&self.nodes)
    }
}

/// What the search asks of the network about a new node: a prior and a value.
pub trait LeafEvaluator {
    fn evaluate(&mut self, state: ProductState, remaining: usize) -> Result<([f32; ACTIONS], f32), NetworkError>;
}

/// A leaf evaluator with uniform priors and a constant value: the search before any
/// network exists, and in tests.
pub struct UniformLeaf(pub f32);

impl LeafEvaluator for UniformLeaf {
    fn evaluate(&mut self, _: ProductState, _: usize) -> Result<([f32; ACTIONS], f32), NetworkError> {
        Ok(([1.0 / ACTIONS as f32; ACTIONS], self.0))
    }
}

/// One search: the product, the run's semantics, the constants, and the current c.
pub struct Search<'a> {
    pub product: &'a Product,
    pub semantics: Semantics,
    pub config: &'a SearchConfig,
    /// The exploration constant now (the paper's code grows it during training).
    pub c_puct: f64,
    /// Whether an episode has satisfied the formula yet: leaves then ask the network's value.
    pub seen_success: bool,
    /// Until then, what values a new leaf (`None`: `unknown_leaf_value`).
    pub frontier: Option<&'a Frontier>,
    /// Search steps taken (one per simulated move), for speed figures.
    pub steps: u64,
    /// Nodes expanded, each with one leaf evaluation (a network forward pass in training):
    /// where a shared tree saves work, and where two actors duplicate it.
    pub expansions: u64,
}

impl<'a> Search<'a> {
    /// A search with the configured c, before any satisfying episode.
    pub fn new(product: &'a Product, semantics: Semantics, config: &'a SearchConfig) -> Search<'a> {
        Search {
            product,
            semantics,
            config,
            c_puct: config.c_puct,
            seen_success: false,
            frontier: None,
            steps: 0,
            expansions: 0,
        }
    }

    /// Makes sure the node for `state` exists, or, in a full tree, values a new state other
    /// than the `root` without keeping it.
    fn expand(
        &mut self,
        tree: &mut SearchTree,
        key: NodeKey,
        state: ProductState,
        remaining: usize,
        evaluator: &mut dyn LeafEvaluator,
        root: bool,
    ) -> Result<Expanded, NetworkError> {
        if let Some(slot) = tree.slot(key) {
            return Ok(Expanded::Known(slot));
        }
        // In a run with a frontier the network is asked only where it plans from the
        // start (`network_before_success`): on a big map its forward passes were most of
        // an episode's time, and after a first success it is not asked either.
        // A run past the frontier's limit has none, and is asked as a run without one.
        let frontier_run = self.frontier.is_some();
        let ask = self.config.network_before_success || (self.seen_success && !frontier_run);
        let (prior, value) =
            if ask { evaluator.evaluate(state, remaining)? } else { UniformLeaf(0.0).evaluate(state, remaining)? };
        let value = match (self.seen_success, self.frontier) {
            (false, Some(frontier)) => frontier.value(self.product, state, remaining),
            (false, None) => self.config.unknown_leaf_value,
            (true, _) if ask => value,
            (true, Some(frontier)) => frontier.value(self.product, state, remaining),
            (true, None) => self.config.unknown_leaf_value,
        };
        if tree.is_full() && !root {
            return Ok(Expanded::Dropped(value));
        }
        self.expansions += 1;
        Ok(Expanded::New(tree.insert(key, prior, value), value))
    }

    /// PUCT selection with random tie-breaks.
    fn select(&self, stats: &NodeStats, rng: &mut impl Rng) -> usize {
        let total = stats.total_visits() as f64;
        let sqrt_total = total.sqrt();
        // Optionally rescale the tried actions' Q to [0, 1] so that c means the same
        // whatever the scale of the values (MuZero's min–max normalisation, per node).
        let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
        if self.config.normalize_q {
            for a in (0..ACTIONS).filter(|&a| stats.visits[a] > 0) {
                low = low.min(stats.q(a) as f64);
                high = high.max(stats.q(a) as f64);
            }
        }
        let q = |a: usize| -> f64 {
            if high - low > 1e-6 && stats.visits[a] > 0 {
                (stats.q(a) as f64 - low) / (high - low)
            } else if self.config.normalize_q {
                0.0
            } else {
                stats.q(a) as f64
            }
        };
        let mut best = f64::NEG_INFINITY;
        let mut chosen = 0;
        let mut ties = 0;
        for a in 0..ACTIONS {
            let u = self.c_puct * stats.prior[a] as f64 * sqrt_total / (1.0 + stats.visits[a] as f64);
            let score = q(a) + u;
            if score > best + 1e-12 {
                best = score;
                chosen = a;
                ties = 1;
            } else if (score - best).abs() <= 1e-12 {
                ties += 1;
                if rng.random_range(0..ties) == 0 {
                    chosen = a;
                }
            }
        }
        chosen
    }

    /// One simulation from `root` with `remaining` moves left, its moves drawn from `simulator`.
    pub fn simulate(
        &mut self,
        tree: &mut SearchTree,
        simulator: &mut Simulator,
        root: ProductState,
        remaining: usize,
        evaluator: &mut dyn LeafEvaluator,
        rng: &mut impl Rng,
    ) -> Result<(), NetworkError> {
        if remaining == 0 {
            return Ok(()); // no move left to simulate
        }
        // (node, action, what followed): a node, the run's end, or (`None`) a leaf a full
        // tree did not keep, which a mean backup counts and a Bellman backup cannot.
        let mut path: Vec<(usize, usize, Option<Target>)> = Vec::with_capacity(remaining.min(64));
        let mut state = root;
        let mut left = remaining;
        let root_key = tree.key(self.product, root, left);
        let mut slot = match self.expand(tree, root_key, root, left, evaluator, true)? {
            Expanded::Known(slot) | Expanded::New(slot, _) => slot,
            Expanded::Dropped(_) => return Ok(()), // a root is always kept: not reached
        };
        let value = loop {
            let action = self.select(&tree.nodes[slot], rng);
            self.steps += 1;
            let next = simulator.simulate(self.product.world(), state.world, Action::ALL[action], rng);
            state = self.product.advance(state, next);
            left -= 1;
            let end = self
                .product
                .run_outcome(state, self.semantics, left)
                .map(|success| if success { Target::SUCCESS } else { Target::FAILURE });
            if let Some(end) = end {
                path.push((slot, action, Some(end)));
                break self.terminal_value(end);
            }
            let key = tree.key(self.product, state, left);
            match self.expand(tree, key, state, left, evaluator, false)? {
                Expanded::Known(next) => {
                    path.push((slot, action, Some(Target::node(next))));
                    slot = next;
                }
                Expanded::New(next, value) => {
                    path.push((slot, action, Some(Target::node(next))));
                    break value;
                }
                Expanded::Dropped(value) => {
                    path.push((slot, action, None));
                    break value;
                }
            }
        };
        let (success, failure) = (self.config.success_reward, self.config.failure_value);
        for (slot, action, target) in path.into_iter().rev() {
            match self.config.backup {
                Backup::Mean => {
                    tree.note(slot);
                    tree.nodes[slot].visits[action] += 1;
                    tree.nodes[slot].value_sum[action] += value;
                }
                Backup::Bellman => {
                    if let Some(target) = target {
                        tree.note(slot);
                        tree.back_up(slot, action, target, success, failure);
                    }
                }
            }
        }
        Ok(())
    }

    fn terminal_value(&self, end: Target) -> f32 {
        end.end_value(self.config.success_reward, self.config.failure_value)
    }

    /// Runs the configured number of simulations from `root` and returns the step's policy
    /// `π ∝ N^(1/τ)` over the root's actions. (The statistics, the simulator, the root, the
    /// count, the evaluator and the randomness are each the caller's to keep.)
    #[allow(clippy::too_many_arguments)]
    pub fn policy(
        &mut self,
        tree: &mut SearchTree,
        simulator: &mut Simulator,
        root: ProductState,
        remaining: usize,
        simulations: usize,
        evaluator: &mut dyn LeafEvaluator,
        rng: &mut impl Rng,
    ) -> Result<[f32; ACTIONS], NetworkError> {
        for _ in 0..simulations.max(1) {
            self.simulate(tree, simulator, root, remaining, evaluator, rng)?;
        }
        let key = tree.key(self.product, root, remaining);
        Ok(visit_policy(tree.get(key).expect("the root was expanded"), self.config.temperature))
    }
}

/// What [`Search::expand`] found for a state.
enum Expanded {
    /// Its node, already in the tree.
    Known(usize),
    /// Its node, just added, and the evaluator's value.
    New(usize, f32),
    /// The evaluator's value; a full tree did not keep it.
    Dropped(f32),
}

/// `π(a) ∝ N(s, a)^(1/τ)`; τ → 0 is the argmax.
pub fn visit_policy(stats: &NodeStats, temperature: f64) -> [f32; ACTIONS] {
    let max = *stats.visits.iter().max().expect("four actions") as f64;
    let mut policy = [0.0f32; ACTIONS];
    if max == 0.0 {
        return [1.0 / ACTIONS as f32; ACTIONS];
    }
    // Scale by the maximum first so that N^(1/τ) cannot overflow.
    for (p, &n) in policy.iter_mut().zip(&stats.visits) {
        *p = (n as f64 / max).powf(1.0 / temperature.max(1e-3)) as f32;
    }
    let sum: f32 = policy.iter().sum();
    policy.map(|p| p / sum)
}

#[cfg(test)]
pub(in crate::method) mod tests {
    use super::*;
    use crate::ltlf::parse;
    use crate::world::{CellSpec, World};
    use rand::SeedableRng;

    /// A 1×4 corridor with `g` at the right end and `x` (forbidden) at the left.
    pub(in crate::method) fn corridor() -> Product {
        let mut cells = vec![CellSpec::default(); 4];
        cells[0].labels = vec![1];
        cells[3].labels = vec![0];
        let world = World::new(1, 4, cells, vec!["g".into(), "x".into()], vec![], 1.0, vec![1, 2]);
        Product::new(world, &parse("F g & G !x").unwrap()).unwrap()
    }

    #[test]
    fn puct_prefers_prior_when_unvisited_and_value_after() {
        let p = corridor();
        let config = SearchConfig::default();
        let search = Search::new(&p, Semantics::FirstAcceptance, &config);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut stats = NodeStats { prior: [0.1, 0.6, 0.2, 0.1], ..NodeStats::default() };
        // All N = 0: U = 0 for every action (sqrt ΣN = 0), so ties are broken at random.
        let picks: std::collections::HashSet<usize> = (0..64).map(|_| search.select(&stats, &mut rng)).collect();
        assert_eq!(picks.len(), 4, "random tie-breaks at a fresh node");
        stats.visits = [1, 1, 1, 1];
        assert_eq!(search.select(&stats, &mut rng), 1, "equal Q: the prior decides");
        stats.value_sum = [1.0, -0.5, 0.0, 0.0];
        assert_eq!(search.select(&stats, &mut rng), 0, "a high Q wins");
    }

    #[test]
    fn backup_adds_the_leaf_value_along_the_path() {
        let p = corridor();
        let config = SearchConfig { unknown_leaf_value: 0.6, ..SearchConfig::default() };
        let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
        // Time-aware, so that even a blocked move reaches a new node (less time left).
        let mut tree = SearchTree::new(&p, 10, true);
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let root = p.start(1);
        search.simulate(&mut tree, &mut Simulator::default(), root, 5, &mut UniformLeaf(0.0), &mut rng).unwrap();
        let stats = tree.get(tree.key(&p, root, 5)).unwrap();
        assert_eq!(stats.total_visits(), 1);
        let tried = stats.visits.iter().position(|&n| n == 1).unwrap();
        // Left reaches x (failure), anything else reaches a new node (0.6).
        let expected = if tried == 3 { config.failure_value } else { config.unknown_leaf_value };
        assert_eq!(stats.value_sum[tried], expected);
    }

    #[test]
    fn leaf_value_switches_to_the_network_after_the_first_success() {
        let p = corridor();
        let config = SearchConfig::default();
        for (seen, expected) in [(false, config.unknown_leaf_value), (true, 0.25)] {
            let mut search = Search { seen_success: seen, ..Search::new(&p, Semantics::FirstAcceptance, &config) };
            let mut tree = SearchTree::new(&p, 10, false);
            let root = p.start(1);
            // Make "right" the only choice: the other actions look bad.
            let slot = tree.insert(tree.key(&p, root, 5), [0.25; 4], 0.0);
            tree.nodes[slot].visits = [1, 0, 1, 1];
            tree.nodes[slot].value_sum = [-5.0, 0.0, -5.0, -5.0];
            let mut rng = rand::rngs::StdRng::seed_from_u64(3);
            search.simulate(&mut tree, &mut Simulator::default(), root, 5, &mut UniformLeaf(0.25), &mut rng).unwrap();
            // Right from cell 1 reaches cell 2, a node never seen.
            assert_eq!(tree.nodes[slot].visits[1], 1);
            assert_eq!(tree.nodes[slot].value_sum[1], expected, "seen_success = {seen}");
        }
    }

    /// A leaf evaluator that counts its calls.
    struct CountingLeaf(usize);

    impl LeafEvaluator for CountingLeaf {
        fn evaluate(&mut self, _: ProductState, _: usize) -> Result<([f32; ACTIONS], f32), NetworkError> {
            self.0 += 1;
            Ok(([0.7, 0.1, 0.1, 0.1], 0.25))
        }
    }

    #[test]
    fn without_the_network_before_success_new_leaves_cost_no_evaluation_until_one() {
        let p = corridor();
        let config = SearchConfig { network_before_success: false, ..SearchConfig::default() };
        for (seen, prior) in [(false, 0.25), (true, 0.7)] {
            let mut search = Search { seen_success: seen, ..Search::new(&p, Semantics::FirstAcceptance, &config) };
            let mut tree = SearchTree::new(&p, 10, false);
            let mut leaf = CountingLeaf(0);
            let mut rng = rand::rngs::StdRng::seed_from_u64(3);
            search.simulate(&mut tree, &mut Simulator::default(), p.start(1), 5, &mut leaf, &mut rng).unwrap();
            assert_eq!(leaf.0 > 0, seen, "evaluations: {}, seen_success = {seen}", leaf.0);
            let root = tree.get(tree.key(&p, p.start(1), 5)).unwrap();
            assert_eq!(root.prior[0], prior, "uniform priors before a success, the network's after");
        }
    }

    /// Guards runs past the frontier's limit (`MAX_FRONTIER_STATES`: worlds with movers):
    /// their configuration names a frontier they cannot hold, and reading the configuration
    /// alone, their leaves after a first success were worth the constant, never the
    /// network's value.
    #[test]
    fn past_the_frontiers_limit_the_network_is_asked_after_a_first_success() {
        let p = corridor();
        let config =
            SearchConfig { network_before_success: false, frontier_discount: Some(0.99), ..SearchConfig::default() };
        let mut search = Search { seen_success: true, ..Search::new(&p, Semantics::FirstAcceptance, &config) };
        assert!(search.frontier.is_none());
        let mut tree = SearchTree::new(&p, 10, false);
        let mut leaf = CountingLeaf(0);
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        search.simulate(&mut tree, &mut Simulator::default(), p.start(1), 5, &mut leaf, &mut rng).unwrap();
        assert!(leaf.0 > 0, "the network was not asked");
    }

    #[test]
    fn success_gets_the_reward_and_the_search_finds_the_goal() {
        let p = corridor();
        let config = SearchConfig::default();
        let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
        let mut tree = SearchTree::new(&p, 10, false);
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let root = p.start(2);
        let policy =
            search.policy(&mut tree, &mut Simulator::default(), root, 5, 100, &mut UniformLeaf(0.0), &mut rng).unwrap();
        assert!(policy[Action::Right as usize] > 0.9, "{policy:?}");
        let stats = tree.get(tree.key(&p, root, 5)).unwrap();
        assert_eq!(stats.q(Action::Right as usize), config.success_reward);
        assert_eq!(stats.most_visited(), Some(Action::Right));
    }

    #[test]
    fn sweep_carries_a_deep_value_to_every_ancestor() {
        let p = corridor();
        let mut tree = SearchTree::new(&p, 10, true);
        let root = tree.insert(tree.key(&p, p.start(1), 2), [0.25; 4], 0.6);
        let child = tree.insert(tree.key(&p, p.start(2), 1), [0.25; 4], 0.6);
        // The root moved right once into the child, while the child was still a leaf (0.6).
        tree.back_up(root, 1, Target::node(child), 1.0, 0.0);
        assert_eq!(tree.nodes[root].q(1), 0.6);
        // Later, another path tried the child's "right" and failed for good.
        tree.back_up(child, 1, Target::FAILURE, 1.0, 0.0);
        assert_eq!(tree.values[child], 0.0);
        assert_eq!(tree.nodes[root].q(1), 0.6, "a path backup leaves the root stale");
        tree.sweep(1.0, 0.0, 1);
        assert_eq!(tree.nodes[root].q(1), 0.0);
        assert_eq!(tree.values[root], 0.0);
    }

    /// A tree whose index is a hash map (worlds past the dense limit) searches exactly as
    /// one with a dense index: the same visits, values and moves, node for node.
    #[test]
    fn a_sparse_index_searches_as_a_dense_one() {
        let p = corridor();
        for time_aware in [false, true] {
            let mut trees = [SearchTree::new(&p, 10, time_aware), SearchTree::new(&p, 10, time_aware)];
            trees[1].index = NodeIndex::sparse(trees[0].key_space());
            assert!(matches!(trees[0].index, NodeIndex::Dense(_)));
            let policies: Vec<_> = trees
                .iter_mut()
                .map(|tree| {
                    let config = SearchConfig::default();
                    let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
                    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
                    search
                        .policy(tree, &mut Simulator::default(), p.start(1), 6, 60, &mut UniformLeaf(0.2), &mut rng)
                        .unwrap()
                })
                .collect();
            assert_eq!(policies[0], policies[1]);
            assert_eq!(trees[0].snapshot(), trees[1].snapshot(), "time-aware: {time_aware}");
            assert!(trees[1].len() > 1, "the search grew the tree");
            let out_of_range = trees[1].key_space() as NodeKey;
            assert!(trees[1].get(out_of_range).is_none() && trees[0].get(out_of_range).is_none());
        }
    }

    /// Two trees searched apart, merged through their deltas, hold what one tree would
    /// have held had it seen both searches: visits, values and successors add up.
    #[test]
    fn merged_deltas_add_up_to_both_searches() {
        let p = corridor();
        for backup in [Backup::Mean, Backup::Bellman] {
            let config = SearchConfig { backup, ..SearchConfig::default() };
            let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
            let mut rng = rand::rngs::StdRng::seed_from_u64(5);
            let mut parts = Vec::new();
            for start in [1, 2] {
                let mut tree = SearchTree::new(&p, 10, true);
                tree.track_deltas(backup);
                search
                    .policy(
                        &mut tree,
                        &mut Simulator::default(),
                        p.start(start),
                        6,
                        40,
                        &mut UniformLeaf(0.0),
                        &mut rng,
                    )
                    .unwrap();
                let deltas = tree.take_deltas();
                assert_eq!(deltas.len(), tree.len(), "every node was touched");
                assert!(tree.take_deltas().is_empty(), "a second report has nothing new");
                parts.push((tree, deltas));
            }
            let mut merged = SearchTree::new(&p, 10, true);
            for (_, deltas) in &parts {
                assert_eq!(merged.merge(deltas), Ok(0));
            }
            for (key, stats) in merged.nodes() {
                let expected: u32 = parts.iter().filter_map(|(t, _)| t.get(key)).map(|s| s.total_visits()).sum();
                assert_eq!(stats.total_visits(), expected, "{backup:?} key {key}");
            }
            // A snapshot rebuilds the merged tree.
            let mut copy = SearchTree::new(&p, 10, true);
            copy.merge(&merged.snapshot()).unwrap();
            assert_eq!(copy.snapshot(), merged.snapshot());
        }
        let mut tree = SearchTree::new(&p, 10, true);
        let bad = NodeDelta {
            key: 1 << 40,
            expansion: Some(Expansion { prior: [0.25; 4], leaf_value: 0.0 }),
            visits: [1, 0, 0, 0],
            value_sum: [0.0; 4],
            successors: vec![],
        };
        assert!(matches!(tree.merge(&[bad]), Err(MergeError::KeyOutOfRange { .. })));
        assert!(tree.is_empty(), "a refused batch changes nothing");
    }

    /// Searches from each of `starts` in turn, one round each, and merges the actor's report
    /// of every round into the learner's tree, which must take each new node once and skip
    /// nothing.
    fn report_rounds(
        search: &mut Search,
        actor: &mut SearchTree,
        learner: &mut SearchTree,
        starts: &[usize],
        seed: u64,
    ) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        for (round, &start) in starts.iter().enumerate() {
            let root = search.product.start(start);
            search
                .policy(actor, &mut Simulator::default(), root, 6 - round, 15, &mut UniformLeaf(0.3), &mut rng)
                .unwrap();
            let deltas = actor.take_deltas();
            let expanded = deltas.iter().filter(|d| d.expansion.is_some()).count();
            assert_eq!(learner.len() + expanded, actor.len(), "round {round}: each new node once");
            assert_eq!(learner.merge(&deltas), Ok(0), "round {round}: nothing is skipped");
        }
    }

    /// What an actor reports, round after round, rebuilds its tree exactly in the learner's:
    /// every expanded node arrives once with its expansion (leaves included, so that the
    /// edges to them are kept), and visits and successors add up.
    #[test]
    fn reports_rebuild_the_actors_tree() {
        let p = corridor();
        let config = SearchConfig { backup: Backup::Bellman, ..SearchConfig::default() };
        let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
        let mut actor = SearchTree::new(&p, 10, true);
        actor.track_deltas(Backup::Bellman);
        let mut learner = SearchTree::new(&p, 10, true);
        report_rounds(&mut search, &mut actor, &mut learner, &[1, 2, 1, 0], 6);
        actor.sweep(1.0, 0.0, 1);
        learner.sweep(1.0, 0.0, 1);
        assert_eq!(learner.snapshot(), actor.snapshot());
        // A node whose expansion was lost is skipped, and so are edges to it.
        let lost = NodeDelta {
            key: 3,
            expansion: None,
            visits: [1, 0, 0, 0],
            value_sum: [0.0; 4],
            successors: vec![(0, Successor::Failure, 1)],
        };
        let mut fresh = SearchTree::new(&p, 10, true);
        assert_eq!(fresh.merge(&[lost]), Ok(1));
        assert!(fresh.is_empty());
    }

    /// Mean backups report their value sums, round after round, and a tree that starts
    /// tracking counts what it already holds as reported.
    #[test]
    fn mean_backup_reports_carry_value_sums_and_tracking_starts_from_what_is_held() {
        let p = corridor();
        let config = SearchConfig { backup: Backup::Mean, ..SearchConfig::default() };
        let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
        let mut actor = SearchTree::new(&p, 10, true);
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        search
            .policy(&mut actor, &mut Simulator::default(), p.start(1), 6, 10, &mut UniformLeaf(0.3), &mut rng)
            .unwrap();
        let mut learner = SearchTree::new(&p, 10, true);
        learner.merge(&actor.snapshot()).unwrap();
        actor.track_deltas(Backup::Mean);
        assert!(actor.take_deltas().is_empty(), "what the tree held before tracking is not reported");
        report_rounds(&mut search, &mut actor, &mut learner, &[2, 1, 0], 10);
        for (key, stats) in actor.nodes() {
            let merged = learner.get(key).unwrap();
            assert_eq!(merged.visits, stats.visits, "key {key}");
            for a in 0..ACTIONS {
                assert!((merged.value_sum[a] - stats.value_sum[a]).abs() < 1e-4, "key {key} action {a}");
            }
        }
    }

    /// An actor that absorbs another actor's reports holds what the learner's merged tree
    /// holds, and its own next report carries only its own gains (nothing echoes back).
    #[test]
    fn absorbed_statistics_are_not_reported_again() {
        let p = corridor();
        let config = SearchConfig { backup: Backup::Bellman, ..SearchConfig::default() };
        let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        for time_aware in [true, false] {
            let tree = || SearchTree::new(&p, 10, time_aware);
            let (mut mine, mut theirs, mut learner) = (tree(), tree(), tree());
            mine.track_deltas(Backup::Bellman);
            theirs.track_deltas(Backup::Bellman);
            search
                .policy(&mut theirs, &mut Simulator::default(), p.start(2), 6, 20, &mut UniformLeaf(0.3), &mut rng)
                .unwrap();
            let forwarded = theirs.take_deltas();
            learner.merge(&forwarded).unwrap();
            assert_eq!(mine.absorb(&forwarded, Some((1.0, 0.0))), Ok(0));
            assert!(mine.take_deltas().is_empty(), "absorbed gains are not this actor's to report");
            theirs.sweep(1.0, 0.0, SWEEP_PASSES);
            assert_eq!(mine.snapshot(), theirs.snapshot(), "time-aware {time_aware}: Q recomputed as a sweep would");
            search
                .policy(&mut mine, &mut Simulator::default(), p.start(1), 6, 20, &mut UniformLeaf(0.3), &mut rng)
                .unwrap();
            // More of theirs arrives while this actor's own gains wait for its report,
            // on nodes both have touched.
            search
                .policy(&mut theirs, &mut Simulator::default(), p.start(1), 5, 20, &mut UniformLeaf(0.3), &mut rng)
                .unwrap();
            let forwarded = theirs.take_deltas();
            learner.merge(&forwarded).unwrap();
            assert_eq!(mine.absorb(&forwarded, Some((1.0, 0.0))), Ok(0));
            let own = mine.take_deltas();
            assert!(!own.is_empty());
            learner.merge(&own).unwrap();
            mine.sweep(1.0, 0.0, SWEEP_PASSES);
            learner.sweep(1.0, 0.0, SWEEP_PASSES);
            // The two took the same nodes in different orders: compare them node by node.
            let by_key = |tree: &SearchTree| {
                let mut nodes = tree.snapshot();
                nodes.iter_mut().for_each(|d| d.successors.sort_by_key(|&(a, s, _)| (a, format!("{s:?}"))));
                nodes.sort_by_key(|d| d.key);
                nodes
            };
            assert_eq!(by_key(&learner), by_key(&mine), "time-aware {time_aware}: every backup counted once");
        }
    }

    /// Every node a search adds is one leaf evaluation, and a node already in the tree
    /// (here, one another search expanded) costs none.
    /// A full tree stops growing: the root is kept, new leaves are valued and dropped, and
    /// the search still answers (with people walking, trees grew without end).
    #[test]
    fn a_full_tree_keeps_its_roots_and_drops_new_leaves() {
        let p = corridor();
        for backup in [Backup::Mean, Backup::Bellman] {
            let config = SearchConfig { backup, ..SearchConfig::default() };
            let mut tree = SearchTree::new(&p, 6, true);
            tree.max_nodes = 2;
            let mut search = Search::new(&p, Semantics::FirstAcceptance, &config);
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let policy = search
                .policy(&mut tree, &mut Simulator::default(), p.start(1), 5, 50, &mut UniformLeaf(0.5), &mut rng)
                .unwrap();
            assert_eq!(tree.len(), 2, "{backup:?}: the root and one more, then full");
            assert!((policy.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            // Another root is kept all the same; its children are not.
            assert!(tree.get(tree.key(&p, p.start(1), 3)).is_none());
            search
                .policy(&mut tree, &mut Simulator::default(), p.start(1), 3, 20, &mut UniformLeaf(0.5), &mut rng)
                .unwrap();
            assert_eq!(tree.len(), 3);
            assert!(tree.get(tree.key(&p, p.start(1), 3)).is_some());
            // Merged reports add no node either.
            let mut other = SearchTree::new(&p, 6, true);
            other.track_deltas(backup);
            search
                .policy(&mut other, &mut Simulator::default(), p.start(2), 2, 20, &mut UniformLeaf(0.5), &mut rng)
                .unwrap();
            let deltas = other.take_deltas();
            tree.merge(&deltas).unwrap();
            assert_eq!(tree.len(), 3, "{backup:?}");
        }
    }

    #[test]
    fn expansions_count_the_nodes_a_search_adds() {
        let p = corridor();
        let config = SearchConfig { backup: Backup::Bellman, ..SearchConfig::default() };
        let mut rng = rand::rngs::StdRng::seed_from_u64(8);
        let mut tree = SearchTree::new(&p, 10, true);
        let mut first = Search::new(&p, Semantics::FirstAcceptance, &config);
        first.policy(&mut tree, &mut Simulator::default(), p.start(1), 6, 20, &mut UniformLeaf(0.3), &mut rng).unwrap();
        assert_eq!(first.expansions, tree.len() as u64);
        let before = tree.len();
        let mut second = Search::new(&p, Semantics::FirstAcceptance, &config);
        second
            .policy(&mut tree, &mut Simulator::default(), p.start(1), 6, 20, &mut UniformLeaf(0.3), &mut rng)
            .unwrap();
        assert_eq!(second.expansions, (tree.len() - before) as u64);
        assert!(second.expansions < first.expansions, "the second search reuses the first one's nodes");
    }

    /// Guards the best preset's extraction beside a frontier: a move tried twice whose two
    /// answers were lucky has the highest Q, and the move with the highest Q of all
    /// (`best_valued`) is it.
    #[test]
    fn the_best_well_visited_move_passes_over_a_rarely_tried_lucky_one() {
        let stats = NodeStats { visits: [40, 2, 30, 19], value_sum: [24.0, 2.0, 21.0, 17.1], ..NodeStats::default() };
        assert_eq!(stats.best_valued(), Some(Action::Right), "Q = 1 on 2 visits");
        assert_eq!(stats.best_well_visited(), Some(Action::Down), "0.7 on 30 visits, above 0.6 on 40; 19 too few");
        let even = NodeStats { visits: [5, 5, 5, 5], value_sum: [1.0, 4.0, 2.0, 3.0], ..NodeStats::default() };
        assert_eq!(even.best_well_visited(), even.best_valued(), "all as often: the best valued");
        assert_eq!(NodeStats::default().best_well_visited(), None, "nothing tried");
    }

    #[test]
    fn visit_policy_sharpens_with_temperature() {
        let stats = NodeStats { visits: [10, 20, 0, 0], ..NodeStats::default() };
        let warm = visit_policy(&stats, 1.0);
        assert!((warm[1] - 2.0 / 3.0).abs() < 1e-6);
        let cold = visit_policy(&stats, 0.2);
        assert!((cold[1] - 32.0 / 33.0).abs() < 1e-6);
        assert_eq!(cold[2], 0.0);
    }
}
