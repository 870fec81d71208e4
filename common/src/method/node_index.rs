//! Node key → slot: a dense array where the key space (product states × time slots) is
//! small enough, a hash map past it. A dense index is several times cheaper to read, and
//! the learner reads it in every simulation and evaluation; but with movers a world's key
//! space reaches billions (the office with two people: 2·10⁹ at T = 150) while a run
//! visits a few million, and only a map holds that.

use super::search::NodeKey;
use crate::solver::MAX_TABLE_ENTRIES;
// Integer keys: Fx hashing is several times cheaper than SipHash.
use rustc_hash::FxHashMap as HashMap;

/// Where each present key's slot is.
#[derive(Clone, Debug, PartialEq)]
pub enum NodeIndex {
    /// `u32::MAX` for an absent key.
    Dense(Vec<u32>),
    Sparse {
        slots: HashMap<NodeKey, u32>,
        key_space: usize,
    },
}

/// The entries a run over `key_space` node keys reserves up front (a learner's budget
/// counts them): the dense index, or none for a map, which grows with what is visited
/// (then the dense limit stands in for it, so that no learner hosts many such runs).
pub fn reserved_entries(key_space: usize) -> usize {
    key_space.min(MAX_TABLE_ENTRIES)
}

impl NodeIndex {
    /// An empty index over keys `0..key_space`: dense up to [`MAX_TABLE_ENTRIES`] keys.
    pub fn new(key_space: usize) -> NodeIndex {
        if key_space <= MAX_TABLE_ENTRIES {
            NodeIndex::Dense(vec![u32::MAX; key_space])
        } else {
            Self::sparse(key_space)
        }
    }

    /// An empty hash-map index over keys `0..key_space`, whatever its size.
    pub fn sparse(key_space: usize) -> NodeIndex {
        NodeIndex::Sparse { slots: HashMap::default(), key_space }
    }

    /// How many keys there can be.
    pub fn key_space(&self) -> usize {
        match self {
            NodeIndex::Dense(slots) => slots.len(),
            NodeIndex::Sparse { key_space, .. } => *key_space,
        }
    }

    /// The slot of `key`; `None` for a key absent or outside the key space.
    #[inline]
    pub fn get(&self, key: NodeKey) -> Option<usize> {
        match self {
            NodeIndex::Dense(slots) => slots.get(key as usize).filter(|&&s| s != u32::MAX).map(|&s| s as usize),
            NodeIndex::Sparse { slots, .. } => slots.get(&key).map(|&s| s as usize),
        }
    }

    /// Records `key` at `slot`; the caller keeps keys inside the key space.
    #[inline]
    pub fn set(&mut self, key: NodeKey, slot: usize) {
        debug_assert!((key as usize) < self.key_space());
        match self {
            NodeIndex::Dense(slots) => slots[key as usize] = slot as u32,
            NodeIndex::Sparse { slots, .. } => {
                slots.insert(key, slot as u32);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_and_sparse_indexes_answer_alike() {
        let mut dense = NodeIndex::new(100);
        let mut sparse = NodeIndex::sparse(100);
        assert!(matches!(dense, NodeIndex::Dense(_)));
        assert!(matches!(NodeIndex::new(MAX_TABLE_ENTRIES + 1), NodeIndex::Sparse { .. }), "past the limit, a map");
        for (key, slot) in [(3, 0), (99, 1), (42, 2)] {
            dense.set(key, slot);
            sparse.set(key, slot);
        }
        for key in [0, 3, 42, 99, 100, u64::MAX] {
            assert_eq!(dense.get(key), sparse.get(key), "key {key}");
        }
        assert_eq!((dense.get(42), dense.get(100)), (Some(2), None));
        assert_eq!((dense.key_space(), sparse.key_space()), (100, 100));
    }
}
