//! Gauss–Seidel order over the kernel's rows: wavefronts of rows whose indices along the
//! leading axes sum alike, swept one after the other.
//!
//! The stencils are crosses along the axes, so a node reads nodes that differ from it along
//! one axis only: never a node of its own wavefront. Computing a wavefront's rows in parallel
//! and writing them back before the next wavefront is then exactly the lexicographic
//! Gauss–Seidel sweep over the leading axes (the contiguous axis stays Jacobi, so that a row
//! remains one elementwise loop), and its result does not depend on the number of threads.

use crate::numerics::grid::Grid;

/// The rows of a grid in the wavefront order of one sweep.
pub(crate) struct Wavefronts {
    /// Rows ordered by wavefront.
    order: Vec<usize>,
    /// Wavefront `f` is `order[starts[f]..starts[f + 1]]`.
    starts: Vec<usize>,
    shape: Vec<usize>,
}

impl Wavefronts {
    pub fn new(grid: &Grid) -> Wavefronts {
        let d = grid.ndim();
        let shape = grid.shape()[..d - 1].to_vec();
        let rows = shape.iter().product::<usize>();
        let fronts = shape.iter().map(|n| n - 1).sum::<usize>() + 1;
        Wavefronts { order: vec![0; rows], starts: vec![0; fronts + 1], shape }
    }

    /// Orders the rows for sweep number `sweep`: along leading axis `k` the sweep runs
    /// backwards where bit `k` of `sweep` is set, so consecutive sweeps take every
    /// combination of directions in turn (information crosses the grid along each axis in
    /// one sweep or the next, whichever way it travels).
    pub fn arrange(&mut self, sweep: usize) {
        let shape = &self.shape;
        let front = |row: usize| {
            let mut rest = row;
            let mut sum = 0;
            for k in (0..shape.len()).rev() {
                let i = rest % shape[k];
                rest /= shape[k];
                sum += if (sweep >> k) & 1 == 0 { i } else { shape[k] - 1 - i };
            }
            sum
        };
        // A counting sort by wavefront; rows of one wavefront stay in increasing order.
        self.starts.iter_mut().for_each(|s| *s = 0);
        for row in 0..self.order.len() {
            self.starts[front(row) + 1] += 1;
        }
        for f in 1..self.starts.len() {
            self.starts[f] += self.starts[f - 1];
        }
        let mut fill = self.starts.clone();
        for row in 0..self.order.len() {
            let f = front(row);
            self.order[fill[f]] = row;
            fill[f] += 1;
        }
    }

    /// The wavefronts of the last [`arrange`](Self::arrange), in sweep order.
    pub fn fronts(&self) -> impl Iterator<Item = &[usize]> {
        self.starts.windows(2).map(|w| &self.order[w[0]..w[1]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_is_in_one_wavefront_and_no_wavefront_holds_a_stencil_neighbour() {
        let grid = Grid::new(&[-1.0; 4], &[1.0; 4], &[5, 4, 6, 3], &[1]).unwrap();
        let mut w = Wavefronts::new(&grid);
        let shape = [5usize, 4, 6];
        let index = |r: usize| [r / 24, (r / 6) % 4, r % 6];
        for sweep in 0..8 {
            w.arrange(sweep);
            let mut seen = vec![0; 120];
            for (f, rows) in w.fronts().enumerate() {
                for &r in rows {
                    seen[r] += 1;
                    let i = index(r);
                    let sum: usize =
                        (0..3).map(|k| if (sweep >> k) & 1 == 0 { i[k] } else { shape[k] - 1 - i[k] }).sum();
                    assert_eq!(sum, f, "sweep {sweep}: row {r} in wavefront {f}");
                }
                // Rows of one wavefront differ along at least two axes (or not at all).
                for &a in rows {
                    for &b in rows.iter().filter(|&&b| b != a) {
                        let differ = (0..3).filter(|&k| index(a)[k] != index(b)[k]).count();
                        assert!(differ >= 2, "sweep {sweep}: rows {a} and {b} are stencil neighbours");
                    }
                }
            }
            assert!(seen.iter().all(|&s| s == 1), "sweep {sweep}: {seen:?}");
        }
    }
}
