//! The fused Lax–Friedrichs Runge–Kutta stage: one parallel pass over the grid that
//! computes upwind derivatives along every axis, the Hamiltonian, the dissipation and the
//! stage combination, writing each node once.
//!
//! Work is organised by *rows* (lines along the last, contiguous axis): a row's neighbours
//! along any axis are again contiguous rows, so every stencil is elementwise code over
//! slices. Ghost rows are materialised only at non-periodic faces.

use crate::model::dynamics::{Dynamics, LastAxisTable, RowTerms};
use crate::model::sets::SetShape;
use crate::numerics::boundary::Boundary;
use crate::numerics::grid::{Grid, MAX_DIM};
use crate::numerics::hamiltonian::Players;
use crate::numerics::hamiltonian_row::{add_input_terms_row, local_dissipation_row, Inputs, RowScratch, Sparsity};
use crate::numerics::scalar::Real;
use crate::numerics::stencil::{Spatial, Window, GHOST};
use crate::numerics::tiles::Tiles;
use rayon::prelude::*;

/// Lax–Friedrichs dissipation coefficients.
#[derive(Debug, Clone)]
pub(crate) enum Dissipation {
    /// One `α_k` per axis, the maximum over the grid.
    Global(Vec<f64>),
    /// `α_k(x)` at every node, from the model's bounds there.
    Local,
}

/// Everything a stage needs that does not change between stages.
pub(crate) struct Operator<'a, D: Dynamics> {
    pub grid: &'a Grid,
    pub model: &'a D,
    pub control: &'a SetShape,
    /// The disturbance set; with per-node bounds, a box holding them all.
    pub disturbance: &'a SetShape,
    /// Per-node disturbance boxes, when the bound is state dependent.
    pub node_boxes: Option<&'a crate::numerics::field::NodeBoxes>,
    pub players: Players,
    pub spatial: Spatial,
    pub boundary: Boundary,
    pub dissipation: Dissipation,
    /// Tubes clip the rate at zero (`min(0, H)`): the set only grows.
    pub clip_nonpositive: bool,
    /// Structural non-zeros of `G` and `H` on this grid.
    pub sparsity: Sparsity,
    /// Coordinates along the last (row) axis.
    pub last_axis: Vec<f64>,
    /// The model's [`Dynamics::last_axis_table`] along it.
    pub last_table: Vec<Vec<f64>>,
    /// March the time-reversed model `−f` (forward reachability).
    pub reverse: bool,
    /// A rate added at every node (the settling finish's frozen correction).
    pub source: Option<Vec<f64>>,
}

/// One Runge–Kutta stage in Shu–Osher form:
/// `out = keep·base + (1 − keep)·(src + dt·L(src))`, then
/// `out = min(max(out, floor), ceiling, cap)`.
pub(crate) struct Stage<'b, T> {
    pub src: &'b [T],
    pub base: &'b [T],
    pub keep: T,
    pub dt: T,
    /// The model's time for `L(src)` (see [`Dynamics::affine_row_at`]).
    pub time: f64,
    /// Local time steps: node i's step is `dt·ratios[i]`.
    pub ratios: Option<&'b [T]>,
    pub floor: Option<&'b [T]>,
    /// Per-node upper clip (tubes with a moving target, reach-avoid).
    pub ceiling: Option<&'b [T]>,
    /// Upper clip applied with the floor (viability only; see `Problem::value_cap`).
    pub cap: T,
}

/// A build of the row kernel: the same code compiled for three instruction sets. The two
/// vector builds (both with FMA) contract WENO5's products and sums into fused multiply-adds
/// ([`Spatial::apply_fused`]) and run every per-node operation in the same order, so their
/// values are equal bit for bit; the portable build computes the unfused operations, and its
/// values differ from theirs by rounding. `tests/spatial_order.rs` checks both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KernelBuild {
    /// AVX-512F/VL with AVX2 and FMA: eight f64 lanes and 32 vector registers.
    Avx512,
    /// AVX2 + FMA: four f64 lanes.
    Avx2,
    /// Whatever the target's baseline is (SSE2 on x86-64).
    Portable,
}

impl KernelBuild {
    /// Widest first.
    pub const ALL: [KernelBuild; 3] = [KernelBuild::Avx512, KernelBuild::Avx2, KernelBuild::Portable];

    pub fn name(self) -> &'static str {
        match self {
            KernelBuild::Avx512 => "avx512",
            KernelBuild::Avx2 => "avx2",
            KernelBuild::Portable => "portable",
        }
    }

    /// The build of this [`name`](Self::name), if this CPU runs it; errors name `key`.
    pub fn parse(name: &str, key: &str) -> crate::error::Result<KernelBuild> {
        use crate::error::Error;
        let build = KernelBuild::ALL
            .into_iter()
            .find(|b| b.name() == name)
            .ok_or_else(|| Error::input(key, format!("expected avx512, avx2 or portable, got `{name}`")))?;
        match build.supported() {
            true => Ok(build),
            false => Err(Error::input(key, format!("this CPU does not run the {name} build"))),
        }
    }

    /// Whether this CPU runs the build.
    pub fn supported(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let wide = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
            match self {
                KernelBuild::Avx512 => {
                    wide && std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("avx512vl")
                }
                KernelBuild::Avx2 => wide,
                KernelBuild::Portable => true,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == KernelBuild::Portable
        }
    }

    /// The widest build this CPU runs.
    pub fn widest() -> KernelBuild {
        KernelBuild::ALL.into_iter().find(|b| b.supported()).unwrap_or(KernelBuild::Portable)
    }
}

/// 0: not decided yet; else `1 +` the build's index in [`KernelBuild::ALL`].
static CHOICE: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// The build every stage runs from now on, for comparisons and benchmarks (process-wide; the
/// builds' values are equal, so a change never changes an answer). `None`: the default, the
/// widest build, unless `HJR_KERNEL` (`avx512`, `avx2`, `portable`) or `HJR_NO_AVX512` says
/// otherwise.
pub fn set_kernel(build: Option<KernelBuild>) -> crate::error::Result<()> {
    let build = match build {
        Some(b) if !b.supported() => {
            return Err(crate::error::Error::input("kernel", format!("this CPU does not run the {} build", b.name())))
        }
        Some(b) => b,
        None => default_kernel()?,
    };
    CHOICE.store(encode(build), std::sync::atomic::Ordering::Relaxed);
    Ok(())
}

fn encode(build: KernelBuild) -> u8 {
    1 + KernelBuild::ALL.iter().position(|b| *b == build).unwrap_or(0) as u8
}

/// The build stages run now.
pub fn kernel_in_use() -> KernelBuild {
    let code = match CHOICE.load(std::sync::atomic::Ordering::Relaxed) {
        0 => {
            // An unknown or unsupported `HJR_KERNEL` falls back to the widest build here (a
            // library cannot fail a stage); the `hjr` command refuses it at its start.
            let code = encode(default_kernel().unwrap_or(KernelBuild::widest()));
            CHOICE.store(code, std::sync::atomic::Ordering::Relaxed);
            code
        }
        c => c,
    };
    KernelBuild::ALL[usize::from(code - 1)]
}

/// The build the environment asks for.
fn default_kernel() -> crate::error::Result<KernelBuild> {
    match std::env::var("HJR_KERNEL").ok().as_deref() {
        None | Some("") if std::env::var_os("HJR_NO_AVX512").is_some() && KernelBuild::Avx2.supported() => {
            Ok(KernelBuild::Avx2)
        }
        None | Some("") => Ok(KernelBuild::widest()),
        Some(name) => KernelBuild::parse(name, "HJR_KERNEL"),
    }
}

/// What a row computes: the tiles, which are on (`None`: all), and the kernel build.
#[derive(Clone, Copy)]
struct Runs<'b> {
    tiles: &'b Tiles,
    on: Option<&'b [bool]>,
    build: KernelBuild,
}

/// A buffer whose distinct rows parallel tasks write.
struct SharedRows<T>(*mut T);
// SAFETY: only used to hand distinct rows to distinct tasks.
unsafe impl<T> Send for SharedRows<T> {}
// SAFETY: as above.
unsafe impl<T> Sync for SharedRows<T> {}

/// Nodes `[a, b)` of row `row`: what one call of the row kernel computes.
#[derive(Clone, Copy)]
struct Span {
    row: usize,
    a: usize,
    b: usize,
}

/// Per-thread row scratch that lives for a whole solve.
pub(crate) struct ScratchPool<T> {
    slots: Vec<std::sync::Mutex<Option<Scratch<T>>>>,
}

impl<T> ScratchPool<T> {
    pub fn new() -> Self {
        ScratchPool { slots: (0..rayon::current_num_threads().max(1)).map(|_| std::sync::Mutex::new(None)).collect() }
    }
}

struct Scratch<T> {
    padded: Vec<T>,
    ghosts: Vec<Vec<T>>,
    left: Vec<Vec<T>>,
    right: Vec<Vec<T>>,
    /// `p̄_k` and `(p⁺_k − p⁻_k)/2` rows, axis-major.
    p: Vec<f64>,
    jump: Vec<f64>,
    rows: RowTerms,
    hamiltonian: RowScratch,
    rate: Vec<f64>,
    dissipation: Vec<f64>,
    /// `dt·L` per node.
    step: Vec<T>,
    x: Vec<f64>,
}

/// Which tiles a stage computes, and where it reports how far each one moved.
pub(crate) struct Active<'b> {
    pub tiles: &'b Tiles,
    /// Per tile: compute it (`None`: every tile).
    pub on: Option<&'b [bool]>,
    /// Per tile: `max |out − base|` over its nodes (0 for tiles not computed), when asked.
    pub change: Option<&'b mut [f64]>,
}

impl<D: Dynamics> Operator<'_, D> {
    /// Runs one stage over the active tiles (parallel over blocks of rows). Tiles left out
    /// are not written: the caller keeps them equal to the stage's result.
    pub fn stage<T: Real>(&self, stage: &Stage<T>, out: &mut [T], pool: &ScratchPool<T>, active: Active) {
        let Active { tiles, on, change } = active;
        let (row_len, per_row) = (tiles.row_len, tiles.per_row);
        let blocks = rayon::current_num_threads() * 16;
        let rows_per_block = tiles.rows.div_ceil(blocks).max(1);
        let runs = Runs { tiles, on, build: kernel_in_use() };
        let block = |b: usize, block: &mut [T], mut change: Option<&mut [f64]>| {
            self.with_scratch(pool, row_len, |scratch| {
                for (j, out_row) in block.chunks_exact_mut(row_len).enumerate() {
                    let row = b * rows_per_block + j;
                    let moved = change.as_deref_mut().map(|c| &mut c[j * per_row..(j + 1) * per_row]);
                    self.row_runs(&runs, row, stage, scratch, out_row, moved);
                }
            })
        };
        let chunk = rows_per_block * row_len;
        match change {
            Some(change) => out
                .par_chunks_mut(chunk)
                .zip(change.par_chunks_mut(rows_per_block * per_row))
                .enumerate()
                .for_each(|(b, (out, change))| block(b, out, Some(change))),
            None => out.par_chunks_mut(chunk).enumerate().for_each(|(b, out)| block(b, out, None)),
        }
    }

    /// One stage over the rows `rows` (strictly increasing) in parallel: the active segments of
    /// each (all with `on = None`) into `out`, each tile's `max |out − base|` into `change`.
    /// A Gauss–Seidel step calls it once per wavefront of rows ([`crate::numerics::sweep`]).
    pub fn stage_rows<T: Real>(
        &self,
        stage: &Stage<T>,
        out: &mut [T],
        pool: &ScratchPool<T>,
        rows: &[usize],
        active: Active,
    ) {
        let Active { tiles, on, change } = active;
        let (row_len, per_row) = (tiles.row_len, tiles.per_row);
        // Strictly increasing: distinct rows, which the writes below rely on.
        assert!(rows.windows(2).all(|w| w[0] < w[1]) && rows.last().map_or(true, |r| (r + 1) * row_len <= out.len()));
        let runs = Runs { tiles, on, build: kernel_in_use() };
        let out = SharedRows(out.as_mut_ptr());
        let change = change.map(|c| SharedRows(c.as_mut_ptr()));
        let (out, change) = (&out, &change);
        rows.par_chunks(8).for_each(|chunk| {
            self.with_scratch(pool, row_len, |scratch| {
                for &row in chunk {
                    // SAFETY: the rows are distinct and inside `out` (asserted above), so no two
                    // tasks touch the same row of `out` or the same tiles of `change`.
                    let out_row = unsafe { std::slice::from_raw_parts_mut(out.0.add(row * row_len), row_len) };
                    let moved = change
                        .as_ref()
                        .map(|c| unsafe { std::slice::from_raw_parts_mut(c.0.add(row * per_row), per_row) });
                    self.row_runs(&runs, row, stage, scratch, out_row, moved);
                }
            })
        });
    }

    /// Copies the active segments (all with `on = None`) of the rows `rows` (strictly
    /// increasing) from `from` into `to`, in parallel: a Gauss–Seidel wavefront's new values.
    pub fn copy_rows<T: Real>(from: &[T], to: &mut [T], rows: &[usize], tiles: &Tiles, on: Option<&[bool]>) {
        let (row_len, per_row) = (tiles.row_len, tiles.per_row);
        assert!(from.len() == to.len() && rows.windows(2).all(|w| w[0] < w[1]));
        assert!(rows.last().map_or(true, |r| (r + 1) * row_len <= to.len()));
        let to = SharedRows(to.as_mut_ptr());
        let to = &to;
        rows.par_chunks(64).for_each(|chunk| {
            for &row in chunk {
                // SAFETY: the rows are distinct and inside `to` (asserted above).
                let out = unsafe { std::slice::from_raw_parts_mut(to.0.add(row * row_len), row_len) };
                let src = &from[row * row_len..][..row_len];
                match on {
                    None => out.copy_from_slice(src),
                    Some(on) => {
                        for t in (0..per_row).filter(|&t| on[row * per_row + t]) {
                            let (a, b) = tiles.segment(t);
                            out[a..b].copy_from_slice(&src[a..b]);
                        }
                    }
                }
            }
        });
    }

    /// Runs `f` with this worker thread's scratch, reused across blocks and stages. `try_lock`:
    /// a model that itself uses rayon can make this thread steal another block while it holds
    /// its slot; that block then works on a scratch of its own.
    fn with_scratch<T: Real, R>(
        &self,
        pool: &ScratchPool<T>,
        row_len: usize,
        f: impl FnOnce(&mut Scratch<T>) -> R,
    ) -> R {
        let slot = rayon::current_thread_index().unwrap_or(0) % pool.slots.len();
        let mut own = None;
        let mut guard = pool.slots[slot].try_lock().ok();
        let scratch = match guard.as_mut() {
            Some(g) => g.get_or_insert_with(|| self.scratch(row_len)),
            None => own.insert(self.scratch(row_len)),
        };
        f(scratch)
    }

    /// One row's active segments (`runs.on = None`: all) in maximal runs, each computed as one
    /// range of nodes into `out_row`, and each tile's `max |out − base|` into `moved`.
    #[inline(always)]
    fn row_runs<T: Real>(
        &self,
        runs: &Runs,
        row: usize,
        stage: &Stage<T>,
        scratch: &mut Scratch<T>,
        out_row: &mut [T],
        mut moved: Option<&mut [f64]>,
    ) {
        let Runs { tiles, on, build } = *runs;
        let (row_len, per_row) = (tiles.row_len, tiles.per_row);
        let is_on = |s: usize| on.map_or(true, |on| on[row * per_row + s]);
        let mut s = 0;
        while s < per_row {
            if !is_on(s) {
                if let Some(m) = moved.as_deref_mut() {
                    m[s] = 0.0;
                }
                s += 1;
                continue;
            }
            let first = s;
            while s < per_row && is_on(s) {
                s += 1;
            }
            let span = Span { row, a: tiles.segment(first).0, b: tiles.segment(s - 1).1 };
            self.span(span, stage, scratch, out_row, build);
            if let Some(m) = moved.as_deref_mut() {
                let base = &stage.base[row * row_len..][..row_len];
                for t in first..s {
                    let (a, b) = tiles.segment(t);
                    // A NaN drops out of `max`; the next convergence check reports it.
                    m[t] = out_row[a..b]
                        .iter()
                        .zip(&base[a..b])
                        .fold(0.0, |m: f64, (o, v)| m.max((*o - *v).abs().to_f64_lossy()));
                }
            }
        }
    }

    /// One span through the chosen build.
    #[inline(always)]
    fn span<T: Real>(&self, span: Span, stage: &Stage<T>, s: &mut Scratch<T>, out: &mut [T], build: KernelBuild) {
        match build {
            // SAFETY: `set_kernel` and the default choose only builds the CPU supports.
            #[cfg(target_arch = "x86_64")]
            KernelBuild::Avx512 => unsafe { self.row_avx512(span, stage, s, out) },
            // SAFETY: as above.
            #[cfg(target_arch = "x86_64")]
            KernelBuild::Avx2 => unsafe { self.row_avx2(span, stage, s, out) },
            _ => self.row::<T, false>(span, stage, s, out),
        }
    }

    /// The row code compiled for AVX-512: eight f64 lanes and 32 vector registers.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx2,fma")]
    unsafe fn row_avx512<T: Real>(&self, span: Span, stage: &Stage<T>, s: &mut Scratch<T>, out: &mut [T]) {
        self.row::<T, true>(span, stage, s, out)
    }

    /// The row code compiled for AVX2 + FMA: the stencils vectorize four f64 wide.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn row_avx2<T: Real>(&self, span: Span, stage: &Stage<T>, s: &mut Scratch<T>, out: &mut [T]) {
        self.row::<T, true>(span, stage, s, out)
    }

    fn scratch<T: Real>(&self, row_len: usize) -> Scratch<T> {
        let d = self.grid.ndim();
        Scratch {
            padded: vec![T::zero(); row_len + 2 * GHOST],
            ghosts: vec![vec![T::zero(); row_len]; 2 * GHOST],
            left: vec![vec![T::zero(); row_len]; d],
            right: vec![vec![T::zero(); row_len]; d],
            p: vec![0.0; d * row_len],
            jump: vec![0.0; d * row_len],
            rows: RowTerms::new(self.model.dims(), row_len),
            hamiltonian: RowScratch::new(row_len),
            rate: vec![0.0; row_len],
            dissipation: vec![0.0; row_len],
            step: vec![T::zero(); row_len],
            x: vec![0.0; d],
        }
    }

    /// A span of a row: the upwind derivatives along every axis, then [`combine`].
    ///
    /// [`combine`]: Self::combine
    #[inline(always)]
    fn row<T: Real, const FUSED: bool>(&self, span: Span, stage: &Stage<T>, s: &mut Scratch<T>, out: &mut [T]) {
        let Span { row: r, a, b } = span;
        let g = self.grid;
        let d = g.ndim();
        let shape = g.shape();
        let strides = g.strides();
        let n = shape[d - 1];
        let m = b - a;
        let start = r * n;
        // Multi-index of the row over the leading axes, and their coordinates.
        let mut index = [0usize; MAX_DIM];
        let mut rest = r;
        for k in (0..d - 1).rev() {
            index[k] = rest % shape[k];
            rest /= shape[k];
            s.x[k] = g.coordinate(k, index[k]);
        }
        let src = stage.src;
        for k in 0..d - 1 {
            let (i, len, stride) = (index[k], shape[k], strides[k]);
            let row_at = |j: usize| &src[start + a - i * stride + j * stride..][..m];
            // Ghost rows for offsets that fall off a non-periodic face.
            if !g.is_periodic(k) {
                for (slot, o) in (-(GHOST as isize)..=GHOST as isize).filter(|o| *o != 0).enumerate() {
                    let j = i as isize + o;
                    if j < 0 {
                        self.boundary.ghost_row(row_at(0), row_at(1), (-j) as usize, &mut s.ghosts[slot][..m]);
                    } else if j >= len as isize {
                        let off = j as usize - (len - 1);
                        self.boundary.ghost_row(row_at(len - 1), row_at(len - 2), off, &mut s.ghosts[slot][..m]);
                    }
                }
            }
            let pick = |o: isize| -> &[T] {
                let j = i as isize + o;
                if (0..len as isize).contains(&j) {
                    row_at(j as usize)
                } else if g.is_periodic(k) {
                    row_at(j.rem_euclid(len as isize) as usize)
                } else {
                    let slot = if o < 0 { (o + GHOST as isize) as usize } else { (o + GHOST as isize - 1) as usize };
                    &s.ghosts[slot][..m]
                }
            };
            let w: Window<T> = [pick(-3), pick(-2), pick(-1), pick(0), pick(1), pick(2), pick(3)];
            let inv_dx = T::from_f64(1.0 / g.spacing()[k]);
            self.spatial.apply_fused::<T, FUSED>(&w, inv_dx, &mut s.left[k][..m], &mut s.right[k][..m]);
        }
        // The contiguous axis: pad the row itself.
        {
            let k = d - 1;
            let row = &src[start..start + n];
            let p = &mut s.padded;
            p[GHOST..GHOST + n].copy_from_slice(row);
            for o in 1..=GHOST {
                if g.is_periodic(k) {
                    p[GHOST - o] = row[(n - o % n) % n];
                    p[GHOST + n - 1 + o] = row[(o - 1) % n];
                } else {
                    let oo = T::from_f64(o as f64);
                    p[GHOST - o] = self.boundary.ghost(row[0], row[1], oo);
                    p[GHOST + n - 1 + o] = self.boundary.ghost(row[n - 1], row[n - 2], oo);
                }
            }
            let p = &s.padded[a..];
            let w: Window<T> = [&p[0..], &p[1..], &p[2..], &p[3..], &p[4..], &p[5..], &p[6..]];
            let inv_dx = T::from_f64(1.0 / g.spacing()[k]);
            self.spatial.apply_fused::<T, FUSED>(&w, inv_dx, &mut s.left[k][..m], &mut s.right[k][..m]);
        }
        self.combine(start, a, stage, s, &mut out[a..b]);
    }

    /// Hamiltonian, dissipation and the stage update for every node of a row, as
    /// elementwise loops over structure-of-arrays row buffers.
    #[inline(always)]
    fn combine<T: Real>(&self, row_start: usize, a: usize, stage: &Stage<T>, s: &mut Scratch<T>, out: &mut [T]) {
        let d = self.grid.ndim();
        let n = out.len();
        let start = row_start + a;
        // The row terms of this range only: `len` sets their stride.
        s.rows.len = n;
        s.rows.clear();
        let table = LastAxisTable::new(&self.last_table, a, n);
        self.model.affine_row_at(stage.time, &mut s.x, &self.last_axis[a..a + n], table, &mut s.rows);
        if self.reverse {
            let rows = &mut s.rows;
            let used = rows.dims.state * rows.len;
            rows.f0[..used].iter_mut().for_each(|v| *v = -*v);
            rows.g[..used * rows.dims.control].iter_mut().for_each(|v| *v = -*v);
            rows.h[..used * rows.dims.disturbance].iter_mut().for_each(|v| *v = -*v);
        }
        // One pass per axis: p̄_k, the half jump, the drift term p̄_k·f0_k and (global LF) the
        // dissipation α_k·(p⁺_k − p⁻_k)/2, accumulated straight into the rate.
        let rate = &mut s.rate[..n];
        rate.fill(0.0);
        let global = match &self.dissipation {
            Dissipation::Global(alpha) => Some(alpha),
            Dissipation::Local => None,
        };
        for k in 0..d {
            let (l, r) = (&s.left[k][..n], &s.right[k][..n]);
            let (pk, jk) = (&mut s.p[k * n..][..n], &mut s.jump[k * n..][..n]);
            let f0 = s.rows.f0(k);
            let a = global.map_or(0.0, |alpha| alpha[k]);
            for i in 0..n {
                let (l, r) = (l[i].to_f64_lossy(), r[i].to_f64_lossy());
                let (p, j) = (0.5 * (l + r), 0.5 * (r - l));
                pk[i] = p;
                jk[i] = j;
                rate[i] += f0[i] * p + a * j;
            }
        }
        let inputs = Inputs {
            control: self.control,
            disturbance: self.disturbance,
            players: self.players,
            node_boxes: self.node_boxes.map(|b| (b, start)),
        };
        add_input_terms_row(&s.rows, &self.sparsity, &s.p[..d * n], inputs, &mut s.hamiltonian, rate);
        if global.is_none() {
            let (jump, dissipation) = (&s.jump[..d * n], &mut s.dissipation[..n]);
            local_dissipation_row(&s.rows, &self.sparsity, inputs, jump, &mut s.hamiltonian, dissipation);
            for i in 0..n {
                rate[i] += s.dissipation[i];
            }
        }
        if let Some(source) = &self.source {
            for i in 0..n {
                rate[i] += source[start + i];
            }
        }
        if self.clip_nonpositive {
            for r in rate.iter_mut() {
                if *r > 0.0 {
                    *r = 0.0;
                }
            }
        }
        let one_minus_keep = T::one() - stage.keep;
        let (src, base) = (&stage.src[start..start + n], &stage.base[start..start + n]);
        // dt·L per node; with local steps each node scales its own.
        let step = &mut s.step[..n];
        match stage.ratios {
            None => step.iter_mut().zip(rate.iter()).for_each(|(s, &r)| *s = stage.dt * T::from_f64(r)),
            Some(ratios) => {
                let ratios = &ratios[start..start + n];
                for i in 0..n {
                    step[i] = stage.dt * ratios[i] * T::from_f64(rate[i]);
                }
            }
        }
        match (stage.floor, stage.ceiling) {
            (None, None) => {
                for i in 0..n {
                    out[i] = stage.keep * base[i] + one_minus_keep * (src[i] + step[i]);
                }
            }
            (floor, Some(ceiling)) => {
                let ceiling = &ceiling[start..start + n];
                for i in 0..n {
                    let mut v = stage.keep * base[i] + one_minus_keep * (src[i] + step[i]);
                    if let Some(floor) = floor {
                        if v < floor[start + i] {
                            v = floor[start + i];
                        }
                    }
                    if v > ceiling[i] {
                        v = ceiling[i];
                    }
                    if v > stage.cap {
                        v = stage.cap;
                    }
                    out[i] = v;
                }
            }
            (Some(floor), None) => {
                let floor = &floor[start..start + n];
                for i in 0..n {
                    let mut v = stage.keep * base[i] + one_minus_keep * (src[i] + step[i]);
                    // `<` rather than `max`: a NaN must survive the floor so the march reports it.
                    if v < floor[i] {
                        v = floor[i];
                    }
                    if v > stage.cap {
                        v = stage.cap;
                    }
                    out[i] = v;
                }
            }
        }
    }
}
