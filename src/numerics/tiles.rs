//! The grid cut into tiles for active-set marching: every row (line along the last,
//! contiguous axis) split into segments of about [`SEGMENT`] nodes. Rows alone are too
//! coarse in 4-D — the zero level crosses most lines along any one axis — while segments
//! keep the kernel's elementwise loops long enough to vectorize.

use crate::numerics::grid::Grid;
use rayon::prelude::*;

/// Target segment length: one AVX-512 vector of f64. Longer segments vectorize no better
/// (adjacent active segments run as one range) and make the front's footprint coarser: a
/// 2-D front crosses every row, and each crossing keeps its segment and both neighbours on.
pub const SEGMENT: usize = 8;

#[derive(Debug, Clone, PartialEq)]
pub struct Tiles {
    /// Nodes per row.
    pub row_len: usize,
    /// Segments per row.
    pub per_row: usize,
    /// Rows of the grid.
    pub rows: usize,
    /// Rows along each leading axis (the grid's shape without its last axis).
    lead_shape: Vec<usize>,
    lead_periodic: Vec<bool>,
    last_periodic: bool,
}

impl Tiles {
    pub fn new(grid: &Grid) -> Tiles {
        let d = grid.ndim();
        let row_len = grid.shape()[d - 1];
        // Segments of SEGMENT..2·SEGMENT nodes; a short row is one tile.
        let per_row = (row_len / SEGMENT).max(1);
        Tiles {
            row_len,
            per_row,
            rows: grid.len() / row_len,
            lead_shape: grid.shape()[..d - 1].to_vec(),
            lead_periodic: (0..d - 1).map(|k| grid.is_periodic(k)).collect(),
            last_periodic: grid.is_periodic(d - 1),
        }
    }

    pub fn len(&self) -> usize {
        self.rows * self.per_row
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The nodes `[a, b)` of its row that segment `s` covers.
    #[inline]
    pub fn segment(&self, s: usize) -> (usize, usize) {
        let base = self.row_len / self.per_row;
        let extra = self.row_len % self.per_row;
        // The first `extra` segments take one node more.
        let a = s * base + s.min(extra);
        (a, a + base + usize::from(s < extra))
    }

    /// The tile holding node `n`.
    pub fn of_node(&self, n: usize) -> usize {
        let (row, i) = (n / self.row_len, n % self.row_len);
        let base = self.row_len / self.per_row;
        let extra = self.row_len % self.per_row;
        let s = if i < extra * (base + 1) { i / (base + 1) } else { extra + (i - extra * (base + 1)) / base };
        row * self.per_row + s
    }

    /// Nodes in the tiles marked `on`.
    pub fn nodes_in(&self, on: &[bool]) -> usize {
        on.par_chunks(self.per_row)
            .map(|row| {
                let width = |s: usize| {
                    let (a, b) = self.segment(s);
                    b - a
                };
                (0..row.len()).filter(|&s| row[s]).map(width).sum::<usize>()
            })
            .sum()
    }

    /// Every tile within `reach` nodes of a marked tile along one axis (a cross, the shape of
    /// the axis-by-axis stencils), marked tiles included.
    pub fn dilate(&self, marked: &[bool], reach: usize, out: &mut [bool]) {
        let per_row = self.per_row;
        // Along the row, `reach` nodes span at most this many neighbouring segments.
        let shortest = self.row_len / per_row;
        let seg_reach = if per_row == 1 { 0 } else { reach.div_ceil(shortest.max(1)) };
        let lead = self.lead_shape.len();
        out.par_chunks_mut(per_row).enumerate().for_each(|(row, out_row)| {
            // Multi-index of the row over the leading axes.
            let mut index = [0usize; crate::numerics::grid::MAX_DIM];
            let mut rest = row;
            for k in (0..lead).rev() {
                index[k] = rest % self.lead_shape[k];
                rest /= self.lead_shape[k];
            }
            let own = &marked[row * per_row..][..per_row];
            for (s, o) in out_row.iter_mut().enumerate() {
                *o = own[s]
                    || (1..=seg_reach).any(|off| {
                        let left = if s >= off {
                            Some(s - off)
                        } else if self.last_periodic {
                            Some((s + per_row - off % per_row) % per_row)
                        } else {
                            None
                        };
                        let right = if s + off < per_row {
                            Some(s + off)
                        } else if self.last_periodic {
                            Some((s + off) % per_row)
                        } else {
                            None
                        };
                        left.is_some_and(|t| own[t]) || right.is_some_and(|t| own[t])
                    });
            }
            // Along each leading axis: the same segment of the rows up to `reach` away.
            let mut stride = 1;
            for k in (0..lead).rev() {
                let (len, i) = (self.lead_shape[k], index[k]);
                let base_row = row - i * stride;
                for off in 1..=reach.min(len) {
                    for j in [i as isize - off as isize, (i + off) as isize] {
                        let j = if self.lead_periodic[k] {
                            j.rem_euclid(len as isize) as usize
                        } else if (0..len as isize).contains(&j) {
                            j as usize
                        } else {
                            continue;
                        };
                        let other = &marked[(base_row + j * stride) * per_row..][..per_row];
                        for (o, &m) in out_row.iter_mut().zip(other) {
                            *o |= m;
                        }
                    }
                }
                stride *= len;
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(shape: &[usize], periodic: &[usize]) -> Grid {
        let d = shape.len();
        Grid::new(&vec![0.0; d], &vec![1.0; d], shape, periodic).unwrap()
    }

    #[test]
    fn segments_cover_each_row_once_and_find_their_nodes() {
        for n in [3, 5, 8, 9, 16, 17, 31, 32, 49, 101] {
            let g = grid(&[3, n], &[]);
            let t = Tiles::new(&g);
            let mut covered = vec![0; n];
            for s in 0..t.per_row {
                let (a, b) = t.segment(s);
                assert!(b > a && b <= n);
                assert!(n < SEGMENT || b - a >= SEGMENT.min(n), "segment {s} of a row of {n}: {a}..{b}");
                for c in &mut covered[a..b] {
                    *c += 1;
                }
            }
            assert!(covered.iter().all(|&c| c == 1), "row of {n}");
            for node in 0..g.len() {
                let tile = t.of_node(node);
                let (a, b) = t.segment(tile % t.per_row);
                assert_eq!(tile / t.per_row, node / n);
                assert!((a..b).contains(&(node % n)), "node {node} in tile {tile}");
            }
        }
    }

    /// The tile dilation marks exactly the tiles holding a node within `reach` of a marked
    /// tile's node along one axis: checked against the node-level definition.
    #[test]
    fn dilation_matches_the_node_level_cross() {
        for (shape, periodic) in [(vec![9, 7, 40], vec![]), (vec![6, 5, 33], vec![0, 2]), (vec![50], vec![])] {
            let g = grid(&shape, &periodic);
            let t = Tiles::new(&g);
            let mut marked = vec![false; t.len()];
            for i in [0, t.len() / 3, t.len() - 1] {
                marked[i] = true;
            }
            let mut got = vec![false; t.len()];
            t.dilate(&marked, 3, &mut got);
            // Node-level: every node within 3 of a marked tile's node along one axis.
            let d = g.ndim();
            let mut want = vec![false; t.len()];
            let mut idx = vec![0; d];
            for n in 0..g.len() {
                if !marked[t.of_node(n)] {
                    continue;
                }
                g.unravel(n, &mut idx);
                for k in 0..d {
                    for off in -3isize..=3 {
                        let len = g.shape()[k] as isize;
                        let j = idx[k] as isize + off;
                        let j = if g.is_periodic(k) {
                            j.rem_euclid(len)
                        } else if (0..len).contains(&j) {
                            j
                        } else {
                            continue;
                        };
                        let m = n - idx[k] * g.strides()[k] + j as usize * g.strides()[k];
                        want[t.of_node(m)] = true;
                    }
                }
            }
            // The tile rule may mark a whole neighbouring segment the node rule reaches only in part:
            // it must hold every wanted tile, and only tiles one segment away beyond.
            for i in 0..t.len() {
                assert!(!want[i] || got[i], "{shape:?}: tile {i} should be active");
                assert!(want[i] || !got[i], "{shape:?}: tile {i} should stay frozen");
            }
        }
    }
}
