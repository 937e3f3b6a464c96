//! Disjoint sets over dense `u32` ids, the core of both segmentation paths.
//!
//! Hand-written rather than taken from a crate: the segmenter reuses one buffer across frames
//! (no allocation per frame) and needs only `find` with path halving and `union` by smaller id,
//! which keeps labels deterministic and is a dozen lines.

/// Disjoint-set forest with path halving; roots are the smallest id of their set.
#[derive(Debug, Default, Clone)]
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    /// Resets to `n` singletons, keeping the allocation.
    pub fn reset(&mut self, n: usize) {
        self.parent.clear();
        self.parent.extend(0..n as u32);
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.parent.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.parent.is_empty()
    }

    /// Root of `x`'s set.
    #[inline]
    pub fn find(&mut self, mut x: u32) -> u32 {
        loop {
            let p = self.parent[x as usize];
            if p == x {
                return x;
            }
            let gp = self.parent[p as usize];
            self.parent[x as usize] = gp;
            x = gp;
        }
    }

    /// Points every element straight at its root, in one forward pass: parents never exceed
    /// their children (union links the larger root under the smaller; halving only shortens), so
    /// by the time `i` is visited its parent is already final. After this, [`Self::root`] is a
    /// plain lookup.
    pub fn flatten(&mut self) {
        for i in 0..self.parent.len() {
            let p = self.parent[i] as usize;
            self.parent[i] = self.parent[p];
        }
    }

    /// The parent of `x`: its root after [`Self::flatten`].
    #[inline]
    pub fn root(&self, x: u32) -> u32 {
        self.parent[x as usize]
    }

    /// Joins the sets of `a` and `b`; returns true if they were apart.
    #[inline]
    pub fn union(&mut self, a: u32, b: u32) -> bool {
        let ra = self.find(a);
        let rb = self.find(b);
        if ra == rb {
            return false;
        }
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        self.parent[hi as usize] = lo;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unions_and_finds() {
        let mut uf = UnionFind::default();
        uf.reset(6);
        assert!(uf.union(4, 5));
        assert!(uf.union(5, 1));
        assert!(!uf.union(4, 1));
        assert_eq!(uf.find(5), 1);
        assert_eq!(uf.find(4), 1);
        assert_eq!(uf.find(3), 3);
        uf.reset(8);
        uf.union(7, 6);
        uf.union(6, 2);
        uf.union(5, 7);
        uf.union(3, 4);
        uf.flatten();
        assert_eq!(
            (0..8).map(|i| uf.root(i)).collect::<Vec<_>>(),
            [0, 1, 2, 3, 3, 2, 2, 2]
        );
        uf.reset(2);
        assert_eq!((uf.len(), uf.find(1)), (2, 1));
    }
}
