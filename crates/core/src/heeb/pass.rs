//! The per-shot work of Heeb's algorithm, on the fitted shots laid out as columns: the sums of
//! the initialisation (`calibration.md` §3.1.2), the pass of each iteration (§3.1.4 steps 1, 2
//! and the sums of step 4) and the residual and per-shot errors (§3.1.5 steps 2, 3 and 5).
//!
//! Every per-shot quantity is a column of f64, one array per vector component, and every per-run
//! quantity a column over the runs, all in one allocation. Runs of equal length form a class,
//! stored as a block of slots: member `q` of the class's run `r` is slot `q·R + r`, `R` the
//! class's run count with padding. So a run's first member, each of its other members, and the
//! run's own values all lie at offset `r`, and every step, run sums and Opt included, is a loop
//! over [`Lanes`] of `L` runs (or slots) at a time, in vector registers, with neither gathers nor
//! scalar loops over the runs. Sums over a run are added in member order and the dip sums in run
//! order, as TopoDroid adds them; a sum over all shots keeps [`SUM_LANES`] partial sums, added up
//! at the end ([`lane_sum`]).
//!
//! Each class's run count is padded to a multiple of [`PAD`]. A padding run is a copy of the
//! class's last run, so that everything computed for it is finite; it is in no dip sum, and its
//! weight, non-linear design vector and centred vectors are zero, so that it adds nothing to the
//! sums over all shots.
//!
//! The kernels are compiled three times, chosen at run time ([`Isa`]): for the build's baseline
//! target with two lanes, and for AVX2 and AVX-512 with four and eight. The bodies are generic
//! and `#[inline(always)]`; closures stay out of their loops, since one that LLVM leaves out of
//! line is compiled without its caller's features. The sums over all slots have AVX2 and
//! AVX-512 versions written with intrinsics ([`sum_rows_avx2`], [`sum_rows_avx512`]): written
//! portably, LLVM vectorises such sums across the products rather than the lanes. No kernel
//! uses fused multiply-adds, and the partial sums are the same whatever the lane count, so all
//! give the same results, bit for bit.

use nalgebra::{Matrix3, Vector3};

use crate::coeff::Coefficients;
use crate::geometry::{ideal, turned};
use crate::lanes::{add, cross, dot, norm, sub, Lanes, Real, V3};
use crate::shot::FV;

/// Each class's run count is padded to a multiple of this, a multiple of every lane count.
const PAD: usize = 8;
/// Partial sums of a sum over all shots, whatever the kernel's lane count.
const SUM_LANES: usize = 8;
const _: () = assert!(
    PAD.is_multiple_of(SUM_LANES),
    "slot counts are multiples of SUM_LANES"
);

// Slot input columns, set when the shots are laid out and at initialisation: the weight (1 for
// a fitted shot, 0 for padding), the raw scaled g and m, the non-linear design vector
// `d = g∘g − ½` (zero for a linear fit), and the centred `g − ḡ`, `m − m̄` and `d − d̄`; d and
// the centred columns are zero for padding.
const IN_W: usize = 0;
const IN_G: usize = 1;
const IN_M: usize = 4;
const IN_D: usize = 7;
const IN_GC: usize = 10;
const IN_MC: usize = 13;
const IN_DC: usize = 16;
const IN_COLS: usize = 19;

// Slot work columns: calibrated G and M; the targets X and Y (the error evaluation leaves the
// errors in X's first column).
const W_GM: usize = 0;
const W_TARGET: usize = 6;
const W_COLS: usize = 12;

// Run columns: the turned sums Gs, Ms; the ideal pair g*, m*; the dip terms |Ms × g*|, Ms·g*.
const R_SUMS: usize = 0;
const R_IDEAL: usize = 6;
const R_DIP: usize = 12;
const R_COLS: usize = 14;

/// The instruction set the kernels run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Isa {
    /// The build's baseline target (SSE2 on x86-64), two lanes.
    Plain,
    /// AVX2, four lanes.
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    Avx2,
    /// AVX-512 (F), eight lanes.
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    Avx512,
}

impl Isa {
    /// The best instruction set of this CPU. `is_x86_feature_detected!` caches what it finds,
    /// and a [`Pass`] keeps the choice for its whole calibration.
    fn detect() -> Self {
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Self::Avx2;
            }
        }
        Self::Plain
    }
}

/// Runs `$body::<L>($args, sums)` with the kernel of `$isa`: the generic body inlined into a
/// function compiled for the instruction set, `$avx2` or `$avx512`, or the body itself with two
/// lanes and [`sum_rows`].
macro_rules! dispatch {
    ($isa:expr, $body:ident, $avx2:ident, $avx512:ident, ($($arg:expr),*)) => {
        match $isa {
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            // SAFETY: `Isa::Avx2` is only chosen when `is_x86_feature_detected!` found AVX2.
            Isa::Avx2 => unsafe { $avx2($($arg),*) },
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            // SAFETY: `Isa::Avx512` is only chosen when `is_x86_feature_detected!` found
            // AVX-512F.
            Isa::Avx512 => unsafe { $avx512($($arg),*) },
            Isa::Plain => $body::<2>($($arg),*, sum_rows),
        }
    };
}

/// Defines `$avx2` and `$avx512`: `$body` compiled for AVX2 with four lanes and
/// [`sum_rows_avx2`], and for AVX-512 with eight and [`sum_rows_avx512`]. The closures that pass
/// those on are defined in the compiled functions, so they have their features.
macro_rules! kernels {
    ($body:ident, $avx2:ident, $avx512:ident, ($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        #[doc = concat!("[`", stringify!($body), "`] compiled for AVX2.")]
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        #[target_feature(enable = "avx2")]
        fn $avx2($($arg: $ty),*) -> $ret {
            $body::<4>($($arg),*, |v, u, w| sum_rows_avx2(v, u, w))
        }

        #[doc = concat!("[`", stringify!($body), "`] compiled for AVX-512.")]
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        #[target_feature(enable = "avx512f")]
        fn $avx512($($arg: $ty),*) -> $ret {
            $body::<8>($($arg),*, |v, u, w| sum_rows_avx512(v, u, w))
        }
    };
}

kernels!(initial_body, initial_avx2, initial_avx512, (p: &mut Pass, nonlinear: bool) -> Initial);
kernels!(
    pass_body,
    pass_avx2,
    pass_avx512,
    (p: &mut Pass, c: &Coefficients, s: f64, cos: f64, nonlinear: bool) -> Sums
);
kernels!(
    evaluate_body,
    evaluate_avx2,
    evaluate_avx512,
    (p: &mut Pass, c: &Coefficients, s: f64, cos: f64) -> f64
);

/// The sums of the initialisation (§3.1.2), over the fitted shots.
#[derive(Debug, Clone, Copy)]
pub(super) struct Initial {
    /// `s_a = Σ|g × m|` and `c_a = Σ g·m` of step 1.
    pub sa: f64,
    /// See `sa`.
    pub ca: f64,
    /// `ḡ` and the scatter `Σ(g − ḡ)(g − ḡ)ᵀ` (steps 2–4).
    pub g_mean: Vector3<f64>,
    /// See `g_mean`.
    pub g_scatter: Matrix3<f64>,
    /// `m̄` and the scatter `Σ(m − m̄)(m − m̄)ᵀ`.
    pub m_mean: Vector3<f64>,
    /// See `m_mean`.
    pub m_scatter: Matrix3<f64>,
    /// The constant sums of the non-linear fit; `None` for a linear fit.
    pub nonlinear: Option<NonlinearSums>,
}

/// Constant sums of the non-linear fit (§3.1.4 step 8), over the fitted shots, with
/// `gc = g − ḡ` and `dc = d − d̄`.
#[derive(Debug, Clone, Copy)]
pub(super) struct NonlinearSums {
    /// `d̄`.
    pub d_mean: Vector3<f64>,
    /// `Σd`.
    pub d_sum: Vector3<f64>,
    /// `Σ d dᵀ`.
    pub dd: Matrix3<f64>,
    /// `Σ d gᵀ`.
    pub dg: Matrix3<f64>,
    /// `Σ gc gcᵀ`.
    pub gcgc: Matrix3<f64>,
    /// `Σ gc dcᵀ`.
    pub gcdc: Matrix3<f64>,
    /// `Σ dc dcᵀ`.
    pub dcdc: Matrix3<f64>,
}

/// Sums over all fitted shots of one pass (§3.1.4 steps 2 and 4), in the centred form the update
/// uses (see the module `heeb`): `X`, `Y` are the targets, `gc = g − ḡ`, `mc = m − m̄` and
/// `dc = d − d̄` the centred raw vectors.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sums {
    /// Dip sum `s_a = Σ|Ms × g*|` over the runs.
    pub sa: f64,
    /// Dip sum `c_a = Σ Ms·g*` over the runs.
    pub ca: f64,
    /// `ΣX`.
    pub sx: Vector3<f64>,
    /// `ΣY`.
    pub sy: Vector3<f64>,
    /// `Σ X gcᵀ`.
    pub xg: Matrix3<f64>,
    /// `Σ X dcᵀ`; zero for a linear fit.
    pub xd: Matrix3<f64>,
    /// `Σ Y mcᵀ`.
    pub ym: Matrix3<f64>,
}

/// The runs of one length, as a block of slots.
#[derive(Debug, Clone, Copy)]
struct Class {
    /// Members of each run.
    len: usize,
    /// Runs without padding.
    count: usize,
    /// Runs, with padding (a multiple of [`PAD`]): the block's stride from one member to the
    /// next.
    runs: usize,
    /// First slot of the block.
    slot: usize,
    /// First entry of the class's runs in the run columns.
    run: usize,
}

/// The fitted shots of one sensor set, scaled, as columns of slots, with the runs' bounds and
/// the work space of a pass.
#[derive(Debug, Clone)]
pub(super) struct Pass {
    /// Slots, padding included.
    slots: usize,
    /// Run entries, padding included.
    run_entries: usize,
    classes: Vec<Class>,
    /// End (exclusive) of each run, counting fitted shots in run order.
    ends: Vec<usize>,
    /// Shot index of each fitted shot, in run order.
    index: Vec<usize>,
    /// Slot of each fitted shot, in run order.
    slot_of: Vec<usize>,
    /// Run entry of each run, in run order.
    run_of: Vec<usize>,
    /// Slot input, slot work and run columns, in this order.
    buf: Vec<f64>,
    isa: Isa,
}

/// `K` consecutive columns of `len` entries of `s`, from column `at`.
#[inline(always)]
fn cols<const K: usize>(s: &[f64], len: usize, at: usize) -> [&[f64]; K] {
    let mut out: [&[f64]; K] = [&[]; K];
    for (j, o) in out.iter_mut().enumerate() {
        *o = &s[(at + j) * len..(at + j + 1) * len];
    }
    out
}

/// `K` consecutive mutable columns of `len` entries of `s`, from column `at`.
#[inline(always)]
fn cols_mut<const K: usize>(s: &mut [f64], len: usize, at: usize) -> [&mut [f64]; K] {
    let mut out: [&mut [f64]; K] = std::array::from_fn(|_| Default::default());
    for (o, col) in out
        .iter_mut()
        .zip(s[at * len..(at + K) * len].chunks_exact_mut(len))
    {
        *o = col;
    }
    out
}

/// Shared views of mutable columns.
#[inline(always)]
fn ro<'b, const K: usize>(c: &'b [&mut [f64]; K]) -> [&'b [f64]; K] {
    let mut out: [&[f64]; K] = [&[]; K];
    for (o, c) in out.iter_mut().zip(c) {
        *o = c;
    }
    out
}

/// The slot input columns.
struct Inputs<'a> {
    w: &'a [f64],
    g: [&'a [f64]; 3],
    m: [&'a [f64]; 3],
    d: [&'a [f64]; 3],
    gc: [&'a [f64]; 3],
    mc: [&'a [f64]; 3],
    dc: [&'a [f64]; 3],
}

impl<'a> Inputs<'a> {
    #[inline(always)]
    fn new(s: &'a [f64], slots: usize) -> Self {
        Inputs {
            w: cols::<1>(s, slots, IN_W)[0],
            g: cols(s, slots, IN_G),
            m: cols(s, slots, IN_M),
            d: cols(s, slots, IN_D),
            gc: cols(s, slots, IN_GC),
            mc: cols(s, slots, IN_MC),
            dc: cols(s, slots, IN_DC),
        }
    }
}

/// Columns as chunks of `L` lanes.
#[inline(always)]
fn chunks<const L: usize, const K: usize>(c: [&[f64]; K]) -> [&[[f64; L]]; K] {
    let mut out: [&[[f64; L]]; K] = [&[]; K];
    for (o, s) in out.iter_mut().zip(c) {
        *o = s.as_chunks::<L>().0;
    }
    out
}

/// Columns as their first `k` chunks of `L` lanes.
#[inline(always)]
fn first_chunks<const L: usize, const K: usize>(c: [&[f64]; K], k: usize) -> [&[[f64; L]]; K] {
    let mut out = chunks::<L, K>(c);
    for o in &mut out {
        *o = &o[..k];
    }
    out
}

/// Mutable columns as chunks of `L` lanes.
#[inline(always)]
fn chunks_mut<'b, const L: usize, const K: usize>(
    c: &'b mut [&mut [f64]; K],
) -> [&'b mut [[f64; L]]; K] {
    let mut out: [&mut [[f64; L]]; K] = std::array::from_fn(|_| Default::default());
    for (o, s) in out.iter_mut().zip(c) {
        *o = s.as_chunks_mut::<L>().0;
    }
    out
}

/// Chunk `i` of every column.
#[inline(always)]
fn load<const L: usize, const K: usize>(c: &[&[[f64; L]]; K], i: usize) -> [Lanes<L>; K] {
    let mut v = [Lanes([0.0; L]); K];
    for j in 0..K {
        v[j] = Lanes(c[j][i]);
    }
    v
}

/// Stores `v` as chunk `i` of every column.
#[inline(always)]
fn store<const L: usize, const K: usize>(c: &mut [&mut [[f64; L]]; K], i: usize, v: [Lanes<L>; K]) {
    for j in 0..K {
        c[j][i] = v[j].0;
    }
}

/// The G and M of a chunk of six columns.
#[inline(always)]
fn pair<const L: usize>(v: [Lanes<L>; 6]) -> (V3<Lanes<L>>, V3<Lanes<L>>) {
    ([v[0], v[1], v[2]], [v[3], v[4], v[5]])
}

impl Pass {
    /// Lays out the fitted shots: `index` lists their shot indices in run order, `ends` the end
    /// (exclusive) of each run in `index`, and `reading(i)` gives shot `i`'s raw g and m, which
    /// are scaled by 1/[`FV`] as [`crate::Reading::g_scaled`] does.
    pub(super) fn new(
        index: Vec<usize>,
        ends: Vec<usize>,
        reading: impl Fn(usize) -> (Vector3<f64>, Vector3<f64>),
    ) -> Self {
        // Classes, in order of first appearance, counting their runs; each run's class and
        // place in it.
        let mut classes: Vec<Class> = Vec::with_capacity(4);
        let mut place = Vec::with_capacity(ends.len());
        let mut start = 0;
        for &end in &ends {
            let len = end - start;
            let c = match classes.iter().position(|c| c.len == len) {
                Some(c) => c,
                None => {
                    classes.push(Class {
                        len,
                        count: 0,
                        runs: 0,
                        slot: 0,
                        run: 0,
                    });
                    classes.len() - 1
                }
            };
            place.push((c, classes[c].count));
            classes[c].count += 1;
            start = end;
        }
        let (mut slots, mut run_entries) = (0, 0);
        for c in &mut classes {
            c.runs = c.count.next_multiple_of(PAD);
            (c.slot, c.run) = (slots, run_entries);
            slots += c.len * c.runs;
            run_entries += c.runs;
        }
        let mut buf = vec![0.0; (IN_COLS + W_COLS) * slots + R_COLS * run_entries];
        let (w, gm) = buf[..IN_D * slots].split_at_mut(IN_G * slots);
        let mut gm = cols_mut::<6>(gm, slots, 0);
        let mut slot_of = Vec::with_capacity(index.len());
        let mut run_of = Vec::with_capacity(ends.len());
        let mut start = 0;
        for (&end, &(c, r)) in ends.iter().zip(&place) {
            let class = classes[c];
            // A class's last run also fills the class's padding runs, with weight 0.
            let copies = if r + 1 == class.count {
                class.runs - r
            } else {
                1
            };
            for (q, &shot) in index[start..end].iter().enumerate() {
                let slot = class.slot + q * class.runs + r;
                let (g, m) = reading(shot);
                let v = [g.x, g.y, g.z, m.x, m.y, m.z];
                for (col, v) in gm.iter_mut().zip(v) {
                    col[slot..slot + copies].fill(v / FV);
                }
                w[slot] = 1.0;
                slot_of.push(slot);
            }
            run_of.push(class.run + r);
            start = end;
        }
        Self {
            slots,
            run_entries,
            classes,
            ends,
            index,
            slot_of,
            run_of,
            buf,
            isa: Isa::detect(),
        }
    }

    /// Fitted shots.
    pub(super) fn len(&self) -> usize {
        self.index.len()
    }

    /// End (exclusive) of each run, counting fitted shots in run order.
    pub(super) fn ends(&self) -> &[usize] {
        &self.ends
    }

    /// Shot index of each fitted shot, in run order.
    pub(super) fn index(&self) -> &[usize] {
        &self.index
    }

    /// Entry `slot` of work columns `at..at + 3`.
    fn work3(&self, at: usize, slot: usize) -> Vector3<f64> {
        let c = |j: usize| self.buf[(IN_COLS + at + j) * self.slots + slot];
        Vector3::new(c(0), c(1), c(2))
    }

    /// Calibrated G and M of fitted shot `k` (in run order) from the last pass or
    /// [`Pass::evaluate`].
    pub(super) fn calibrated(&self, k: usize) -> (Vector3<f64>, Vector3<f64>) {
        let slot = self.slot_of[k];
        (self.work3(W_GM, slot), self.work3(W_GM + 3, slot))
    }

    /// The sums of the initialisation (§3.1.2), for a non-linear fit if `nonlinear`; sets the
    /// centred and non-linear columns on the way.
    pub(super) fn initial(&mut self, nonlinear: bool) -> Initial {
        dispatch!(
            self.isa,
            initial_body,
            initial_avx2,
            initial_avx512,
            (self, nonlinear)
        )
    }

    /// One pass over the groups (§3.1.4 steps 1, 2 and the sums of step 4) with coefficients `c`
    /// and the previous iteration's dip sine and cosine `s`, `cos`. `nonlinear` adds `Σ X dcᵀ`.
    pub(super) fn pass(&mut self, c: &Coefficients, s: f64, cos: f64, nonlinear: bool) -> Sums {
        dispatch!(
            self.isa,
            pass_body,
            pass_avx2,
            pass_avx512,
            (self, c, s, cos, nonlinear)
        )
    }

    /// After the last pass: its residual `Σ(|X − G|² + |Y − M|²)` (§3.1.5 step 2), which it
    /// returns, then G and M with the final coefficients `c` (step 3, for [`Pass::calibrated`])
    /// and the per-shot errors with the dip sine and cosine `s`, `cos` (step 5, for
    /// [`Pass::error`]).
    pub(super) fn evaluate(&mut self, c: &Coefficients, s: f64, cos: f64) -> f64 {
        dispatch!(
            self.isa,
            evaluate_body,
            evaluate_avx2,
            evaluate_avx512,
            (self, c, s, cos)
        )
    }

    /// The error of fitted shot `k` (in run order) from [`Pass::evaluate`], as a chord.
    pub(super) fn error(&self, k: usize) -> f64 {
        self.buf[(IN_COLS + W_TARGET) * self.slots + self.slot_of[k]]
    }
}

/// The initialisation's sums (§3.1.2): the angle sums of step 1, the means and scatters of
/// steps 2–4 with the centred columns, and, `nonlinear`, the design vectors and the constant
/// sums of the non-linear fit (step 7). These sums run on [`SUM_LANES`] lanes whatever `L` is.
#[inline(always)]
fn initial_body<const L: usize>(p: &mut Pass, nonlinear: bool, sums: impl SumRows) -> Initial {
    let (slots, n) = (p.slots, p.len() as f64);
    let (raw, centred) = p.buf[..IN_COLS * slots].split_at_mut(IN_GC * slots);
    let (w, raw) = raw.split_at_mut(IN_G * slots);
    let (gm, d) = raw.split_at_mut((IN_D - IN_G) * slots);
    let (w, [gx, gy, gz, mx, my, mz]) = (&*w, cols::<6>(gm, slots, 0));
    let (g, m) = ([gx, gy, gz], [mx, my, mz]);
    let [gcx, gcy, gcz, mcx, mcy, mcz, dcx, dcy, dcz] = cols_mut::<9>(centred, slots, 0);
    let (mut gc, mut mc, mut dc) = ([gcx, gcy, gcz], [mcx, mcy, mcz], [dcx, dcy, dcz]);
    let (sa, ca) = angle_sums(g, m, w);
    let g_mean = centre(g, w, n, &mut gc, sums);
    let m_mean = centre(m, w, n, &mut mc, sums);
    let (gc, mc) = (ro(&gc), ro(&mc));
    let g_scatter = moments(gc, gc, w, sums).1;
    let m_scatter = moments(mc, mc, w, sums).1;
    let mut fit = None;
    if nonlinear {
        let mut d = cols_mut::<3>(d, slots, 0);
        for (d, g) in d.iter_mut().zip(g) {
            for ((d, g), w) in d.iter_mut().zip(g).zip(w) {
                *d = w * (g * g - 0.5);
            }
        }
        let d = ro(&d);
        let d_mean = centre(d, w, n, &mut dc, sums);
        let dc = ro(&dc);
        let (d_sum, dd) = moments(d, d, w, sums);
        fit = Some(NonlinearSums {
            d_mean,
            d_sum,
            dd,
            dg: moments(d, g, w, sums).1,
            gcgc: g_scatter,
            gcdc: moments(gc, dc, w, sums).1,
            dcdc: moments(dc, dc, w, sums).1,
        });
    }
    Initial {
        sa,
        ca,
        g_mean,
        g_scatter,
        m_mean,
        m_scatter,
        nonlinear: fit,
    }
}

/// `Σ|g × m|` and `Σ g·m` over the fitted shots (§3.1.2 step 1).
#[inline(always)]
fn angle_sums(g: [&[f64]; 3], m: [&[f64]; 3], w: &[f64]) -> (f64, f64) {
    const B: usize = SUM_LANES;
    let k = w.len() / B;
    let (g, m, [w]) = (
        first_chunks::<B, 3>(g, k),
        first_chunks(m, k),
        first_chunks([w], k),
    );
    let (mut sa, mut ca) = (Lanes::<B>::splat(0.0), Lanes::<B>::splat(0.0));
    for i in 0..k {
        let (g, m, w) = (load(&g, i), load(&m, i), Lanes(w[i]));
        sa = sa + w * norm(cross(g, m));
        ca = ca + w * dot(g, m);
    }
    (lane_sum(sa.0), lane_sum(ca.0))
}

/// Sets `to` to the columns `v` minus their mean over the fitted shots (`n` of them, weight
/// `w`), zero for padding; returns the mean.
#[inline(always)]
fn centre(
    v: [&[f64]; 3],
    w: &[f64],
    n: f64,
    to: &mut [&mut [f64]; 3],
    sums: impl SumRows,
) -> Vector3<f64> {
    let mean = moments(v, v, w, sums).0 / n;
    for ((to, v), mean) in to.iter_mut().zip(v).zip(mean.iter()) {
        for ((t, v), w) in to.iter_mut().zip(v).zip(w) {
            *t = w * (v - mean);
        }
    }
    mean
}

/// `Σ w·v`, and `Σ v uᵀ`, from `sums` ([`sum_rows`] or a version of it): over the fitted shots
/// when `v` or `u` is zero on padding.
#[inline(always)]
fn moments(
    v: [&[f64]; 3],
    u: [&[f64]; 3],
    w: &[f64],
    sums: impl SumRows,
) -> (Vector3<f64>, Matrix3<f64>) {
    outer_sums(sums(v, u, w))
}

/// One pass (§3.1.4 steps 1, 2 and the sums of step 4): calibrated G and M, each run's ideal
/// pair, each member's targets, then the sums.
#[inline(always)]
fn pass_body<const L: usize>(
    p: &mut Pass,
    c: &Coefficients,
    s: f64,
    cos: f64,
    nonlinear: bool,
    sum_rows: impl SumRows,
) -> Sums {
    let slots = p.slots;
    let (input, rest) = p.buf.split_at_mut(IN_COLS * slots);
    let (work, runs) = rest.split_at_mut(W_COLS * slots);
    let (gm, target) = work.split_at_mut(W_TARGET * slots);
    let inp = Inputs::new(input, slots);
    let mut gm = cols_mut::<6>(gm, slots, 0);
    calibrate_all::<L>(c, inp.g, inp.d, inp.m, &mut gm);
    let gm = chunks::<L, 6>(ro(&gm));
    let runs = ideal_pairs::<L>(&p.classes, &gm, s, cos, runs, p.run_entries);
    let ideal = chunks::<L, 6>(cols(runs, p.run_entries, R_IDEAL));
    let mut target = cols_mut::<6>(target, slots, 0);
    {
        let mut t = chunks_mut::<L, 6>(&mut target);
        for class in &p.classes {
            targets::<L>(class, &gm, &ideal, &mut t);
        }
    }
    let t = ro(&target);
    let (x, y) = ([t[0], t[1], t[2]], [t[3], t[4], t[5]]);
    let (sx, xg) = outer_sums(sum_rows(x, inp.gc, inp.w));
    let (sy, ym) = outer_sums(sum_rows(y, inp.mc, inp.w));
    let xd = if nonlinear {
        outer_sums(sum_rows(x, inp.dc, inp.w)).1
    } else {
        Matrix3::zeros()
    };
    let dip = cols::<2>(runs, p.run_entries, R_DIP);
    let (mut sa, mut ca) = (0.0, 0.0);
    for &r in &p.run_of {
        sa += dip[0][r];
        ca += dip[1][r];
    }
    Sums {
        sa,
        ca,
        sx,
        sy,
        xg,
        xd,
        ym,
    }
}

/// After the last pass: its residual (§3.1.5 step 2), then G and M with the final coefficients
/// and each class's chords (steps 3 and 5). Returns the residual.
#[inline(always)]
fn evaluate_body<const L: usize>(
    p: &mut Pass,
    c: &Coefficients,
    s: f64,
    cos: f64,
    _: impl SumRows,
) -> f64 {
    let slots = p.slots;
    let (input, rest) = p.buf.split_at_mut(IN_COLS * slots);
    let (work, runs) = rest.split_at_mut(W_COLS * slots);
    let (gm, target) = work.split_at_mut(W_TARGET * slots);
    let inp = Inputs::new(input, slots);
    let mut gm = cols_mut::<6>(gm, slots, 0);
    let residual = residual(ro(&gm), cols(target, slots, 0), inp.w);
    calibrate_all::<L>(c, inp.g, inp.d, inp.m, &mut gm);
    let gm = chunks::<L, 6>(ro(&gm));
    let runs = ideal_pairs::<L>(&p.classes, &gm, s, cos, runs, p.run_entries);
    let ideal = chunks::<L, 6>(cols(runs, p.run_entries, R_IDEAL));
    let err = target[..slots].as_chunks_mut::<L>().0;
    for class in &p.classes {
        chords::<L>(class, &gm, &ideal, err);
    }
    residual
}

/// `Σ(|X − G|² + |Y − M|²)` over the fitted shots (§3.1.5 step 2), from the columns of G, M
/// and X, Y.
#[inline(always)]
fn residual(gm: [&[f64]; 6], xy: [&[f64]; 6], w: &[f64]) -> f64 {
    const B: usize = SUM_LANES;
    let k = w.len() / B;
    let (gm, xy, [w]) = (
        first_chunks::<B, 6>(gm, k),
        first_chunks(xy, k),
        first_chunks([w], k),
    );
    let mut acc = Lanes::<B>::splat(0.0);
    for (i, w) in w.iter().enumerate() {
        let ((g, m), (x, y)) = (pair(load(&gm, i)), pair(load(&xy, i)));
        let (dg, dm) = (sub(x, g), sub(y, m));
        acc = acc + Lanes(*w) * (dot(dg, dg) + dot(dm, dm));
    }
    lane_sum(acc.0)
}

/// §3.1.4 step 1: `G = b_G + a_G·(g + D(g)·nL)` and `M = b_M + a_M·m` for every slot. Without
/// a non-linear term `g + D(g)·nL` is `g`, exactly, and is taken as it is.
#[inline(always)]
fn calibrate_all<const L: usize>(
    c: &Coefficients,
    g: [&[f64]; 3],
    d: [&[f64]; 3],
    m: [&[f64]; 3],
    gm: &mut [&mut [f64]; 6],
) {
    if c.is_nonlinear() {
        calibrate_chunks::<L, true>(c, g, d, m, gm);
    } else {
        calibrate_chunks::<L, false>(c, g, d, m, gm);
    }
}

/// [`calibrate_all`], with or without the non-linear term.
#[inline(always)]
fn calibrate_chunks<const L: usize, const NL: bool>(
    c: &Coefficients,
    g: [&[f64]; 3],
    d: [&[f64]; 3],
    m: [&[f64]; 3],
    gm: &mut [&mut [f64]; 6],
) {
    let mut out = chunks_mut::<L, 6>(gm);
    let k = out[0].len();
    for o in &mut out {
        assert_eq!(o.len(), k, "columns of equal length");
    }
    let (g, d, m) = (
        first_chunks::<L, 3>(g, k),
        first_chunks(d, k),
        first_chunks(m, k),
    );
    let (ag, bg, nl) = (rows_of(&c.a_g), lanes_of(&c.b_g), lanes_of(&c.n_l));
    let (am, bm) = (rows_of(&c.a_m), lanes_of(&c.b_m));
    for i in 0..k {
        let (mut gl, m) = (load(&g, i), load(&m, i));
        if NL {
            let d = load(&d, i);
            gl = [
                gl[0] + d[0] * nl[0],
                gl[1] + d[1] * nl[1],
                gl[2] + d[2] * nl[2],
            ];
        }
        let v = [
            bg[0] + dot(ag[0], gl),
            bg[1] + dot(ag[1], gl),
            bg[2] + dot(ag[2], gl),
            bm[0] + dot(am[0], m),
            bm[1] + dot(am[1], m),
            bm[2] + dot(am[2], m),
        ];
        store(&mut out, i, v);
    }
}

/// `v` in every lane.
#[inline(always)]
fn lanes_of<const L: usize>(v: &Vector3<f64>) -> V3<Lanes<L>> {
    [Lanes::splat(v.x), Lanes::splat(v.y), Lanes::splat(v.z)]
}

/// The rows of `a` in every lane.
#[inline(always)]
fn rows_of<const L: usize>(a: &Matrix3<f64>) -> [V3<Lanes<L>>; 3] {
    let row = |r: usize| {
        [
            Lanes::splat(a[(r, 0)]),
            Lanes::splat(a[(r, 1)]),
            Lanes::splat(a[(r, 2)]),
        ]
    };
    [row(0), row(1), row(2)]
}

/// §3.1.4 step 2 up to Opt, for every run: its members' (G, M) turned onto the first member's
/// (Turn, §3.1.3) and summed in member order, the first taken as it is, into Gs and Ms; then
/// the ideal pair `(g*, m*) = Opt(Gs, Ms; s, c)` (§3.1.3) and the dip terms `|Ms × g*|` and
/// `Ms·g*`, into the run columns `runs` of `entries` runs each, which it returns. The sums are
/// all taken first, so that the Opt of every run can overlap the others'.
#[inline(always)]
fn ideal_pairs<'r, const L: usize>(
    classes: &[Class],
    gm: &[&[[f64; L]]; 6],
    s: f64,
    c: f64,
    runs: &'r mut [f64],
    entries: usize,
) -> &'r [f64] {
    let (sums, rest) = runs.split_at_mut(R_IDEAL * entries);
    let (pairs, dip) = rest.split_at_mut((R_DIP - R_IDEAL) * entries);
    let mut sums = cols_mut::<6>(sums, entries, R_SUMS);
    {
        let mut out = chunks_mut::<L, 6>(&mut sums);
        for class in classes {
            let stride = class.runs / L;
            for i in 0..stride {
                let first = (class.slot + i * L) / L;
                let (fg, fm) = pair(load(gm, first));
                let (mut gs, mut ms) = (fg, fm);
                for q in 1..class.len {
                    let (g, m) = pair(load(gm, first + q * stride));
                    let (tg, tm) = turned(g, m, fg, fm);
                    gs = add(gs, tg);
                    ms = add(ms, tm);
                }
                store(
                    &mut out,
                    class.run / L + i,
                    [gs[0], gs[1], gs[2], ms[0], ms[1], ms[2]],
                );
            }
        }
    }
    let sums = chunks::<L, 6>(ro(&sums));
    let mut pairs = cols_mut::<6>(pairs, entries, 0);
    let mut dip = cols_mut::<2>(dip, entries, 0);
    let (mut out, mut dip) = (chunks_mut::<L, 6>(&mut pairs), chunks_mut::<L, 2>(&mut dip));
    let (s, c) = (Lanes::splat(s), Lanes::splat(c));
    for i in 0..entries / L {
        let (gs, ms) = pair(load(&sums, i));
        let (g, m) = ideal(gs, ms, s, c);
        store(&mut out, i, [g[0], g[1], g[2], m[0], m[1], m[2]]);
        store(&mut dip, i, [norm(cross(ms, g)), dot(ms, g)]);
    }
    &*runs
}

/// §3.1.4 step 2, last bullet, for one class: every member's targets `(X, Y)`, its run's ideal
/// pair turned onto its (G, M) (Turn, §3.1.3).
#[inline(always)]
fn targets<const L: usize>(
    class: &Class,
    gm: &[&[[f64; L]]; 6],
    ideal: &[&[[f64; L]]; 6],
    target: &mut [&mut [[f64; L]]; 6],
) {
    let stride = class.runs / L;
    for i in 0..stride {
        let (gi, mi) = pair(load(ideal, class.run / L + i));
        for q in 0..class.len {
            let slot = (class.slot + i * L) / L + q * stride;
            let (g, m) = pair(load(gm, slot));
            let (x, y) = turned(gi, mi, g, m);
            store(target, slot, [x[0], x[1], x[2], y[0], y[1], y[2]]);
        }
    }
}

/// The sums over all slots of §3.1.4 step 4 for vectors `v` and `u` and weights `w`: for each
/// component `a` of `v`, `Σ v_a·w`, `Σ v_a·u_x`, `Σ v_a·u_y` and `Σ v_a·u_z`.
type Rows = [[f64; 4]; 3];

/// [`sum_rows`] or one of its versions for an instruction set, which add in the same order.
trait SumRows: Fn([&[f64]; 3], [&[f64]; 3], &[f64]) -> Rows + Copy {}

impl<F: Fn([&[f64]; 3], [&[f64]; 3], &[f64]) -> Rows + Copy> SumRows for F {}

/// `Σ w·v` and `Σ v uᵀ` from their [`Rows`].
#[inline(always)]
fn outer_sums(t: Rows) -> (Vector3<f64>, Matrix3<f64>) {
    let m = Matrix3::new(
        t[0][1], t[0][2], t[0][3], t[1][1], t[1][2], t[1][3], t[2][1], t[2][2], t[2][3],
    );
    (Vector3::new(t[0][0], t[1][0], t[2][0]), m)
}

/// The sum of the [`SUM_LANES`] partial sums of an entry, in a fixed order (halves, then
/// halves of the halves).
#[inline(always)]
fn lane_sum(a: [f64; SUM_LANES]) -> f64 {
    let t = [a[0] + a[4], a[1] + a[5], a[2] + a[6], a[3] + a[7]];
    (t[0] + t[2]) + (t[1] + t[3])
}

/// §3.1.4 step 4: the [`Rows`] of `v`, `u`, `w` over all slots, each entry as [`SUM_LANES`]
/// partial sums over the slots in order, then [`lane_sum`]. One entry at a time: a loop that
/// sums several products of a common factor is vectorised across the products, not the lanes.
#[inline(always)]
fn sum_rows(v: [&[f64]; 3], u: [&[f64]; 3], w: &[f64]) -> Rows {
    const B: usize = SUM_LANES;
    let k = w.len() / B;
    let (v, u) = (
        first_chunks::<B, 3>(v, k),
        first_chunks::<B, 4>([w, u[0], u[1], u[2]], k),
    );
    let mut t = [[0.0; 4]; 3];
    for (t, v) in t.iter_mut().zip(v) {
        for (t, u) in t.iter_mut().zip(u) {
            let mut acc = Lanes::<B>::splat(0.0);
            for (v, u) in v.iter().zip(u) {
                acc = acc + Lanes(*v) * Lanes(*u);
            }
            *t = lane_sum(acc.0);
        }
    }
    t
}

#[cfg(target_arch = "x86")]
use std::arch::x86::*;
#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// [`sum_rows`] with AVX2 intrinsics, a row's four sums in one loop, adding in the same order.
#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
#[inline]
fn sum_rows_avx2(v: [&[f64]; 3], u: [&[f64]; 3], w: &[f64]) -> Rows {
    const _: () = assert!(SUM_LANES == 8);
    let k = w.len() / 8;
    let u = first_chunks::<8, 4>([w, u[0], u[1], u[2]], k);
    let v = first_chunks::<8, 3>(v, k);
    // Lanes 0–3 and 4–7 of a chunk.
    let ld =
        |a: &[f64; 8], h: usize| _mm256_set_pd(a[4 * h + 3], a[4 * h + 2], a[4 * h + 1], a[4 * h]);
    let mut t = [[0.0; 4]; 3];
    for (t, v) in t.iter_mut().zip(v) {
        let mut acc = [[_mm256_setzero_pd(); 2]; 4];
        for (i, v) in v.iter().enumerate() {
            for (acc, u) in acc.iter_mut().zip(u) {
                for (h, acc) in acc.iter_mut().enumerate() {
                    *acc = _mm256_add_pd(*acc, _mm256_mul_pd(ld(v, h), ld(&u[i], h)));
                }
            }
        }
        for (t, acc) in t.iter_mut().zip(acc) {
            *t = lane_sum_avx2(_mm256_add_pd(acc[0], acc[1]));
        }
    }
    t
}

/// [`lane_sum`] of the partial sums `a + b`, `a` lanes 0–3 and `b` lanes 4–7, given as their
/// first step `a + b`.
#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "avx2")]
#[inline]
fn lane_sum_avx2(t: __m256d) -> f64 {
    let u = _mm_add_pd(_mm256_castpd256_pd128(t), _mm256_extractf128_pd::<1>(t));
    _mm_cvtsd_f64(_mm_add_sd(u, _mm_unpackhi_pd(u, u)))
}

/// [`sum_rows`] with AVX-512 intrinsics, all twelve sums in one loop, adding in the same order.
#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "avx512f")]
#[inline]
fn sum_rows_avx512(v: [&[f64]; 3], u: [&[f64]; 3], w: &[f64]) -> Rows {
    const _: () = assert!(SUM_LANES == 8);
    let k = w.len() / 8;
    let u = first_chunks::<8, 4>([w, u[0], u[1], u[2]], k);
    let v = first_chunks::<8, 3>(v, k);
    let ld = |a: &[f64; 8]| _mm512_set_pd(a[7], a[6], a[5], a[4], a[3], a[2], a[1], a[0]);
    let mut acc = [[_mm512_setzero_pd(); 4]; 3];
    for i in 0..k {
        let u = [ld(&u[0][i]), ld(&u[1][i]), ld(&u[2][i]), ld(&u[3][i])];
        for a in 0..3 {
            let v = ld(&v[a][i]);
            for b in 0..4 {
                acc[a][b] = _mm512_add_pd(acc[a][b], _mm512_mul_pd(v, u[b]));
            }
        }
    }
    let sum = |x: __m512d| {
        lane_sum_avx2(_mm256_add_pd(
            _mm512_castpd512_pd256(x),
            _mm512_extractf64x4_pd::<1>(x),
        ))
    };
    let mut t = [[0.0; 4]; 3];
    for a in 0..3 {
        for b in 0..4 {
            t[a][b] = sum(acc[a][b]);
        }
    }
    t
}

/// The laser direction `U(azimuth, clino)` of G and M (`calibration.md` §4.5), as
/// [`crate::angles::direction`] computes it but with two roots: with `u = m × g` and
/// `v = g × u`, the laser axis's north, west and down components are `v.x/(|g||u|)`, `u.x/|u|`
/// and `g.x/|g|`.
#[inline(always)]
fn unit_direction<T: Real>(g: V3<T>, m: V3<T>) -> V3<T> {
    let u = cross(m, g);
    let v = cross(g, u);
    let one = T::splat(1.0);
    let (rg, ru) = (one / norm(g), one / norm(u));
    [v[0] * (rg * ru), -(u[0] * ru), -(g[0] * rg)]
}

/// §3.1.5 step 5 for one class: every member's chord `|U(g*, m*) − U(G, M)|` from its run's
/// ideal direction.
#[inline(always)]
fn chords<const L: usize>(
    class: &Class,
    gm: &[&[[f64; L]]; 6],
    ideal: &[&[[f64; L]]; 6],
    err: &mut [[f64; L]],
) {
    let stride = class.runs / L;
    for i in 0..stride {
        let (gi, mi) = pair(load(ideal, class.run / L + i));
        let v0 = unit_direction(gi, mi);
        for q in 0..class.len {
            let slot = (class.slot + i * L) / L + q * stride;
            let (g, m) = pair(load(gm, slot));
            err[slot] = norm(sub(v0, unit_direction(g, m))).0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn unit_direction_is_the_laser_direction(
            gx in -1.0f64..1.0, gy in -1.0f64..1.0, gz in 0.2f64..1.0,
            mx in -1.0f64..1.0, my in -1.0f64..1.0, mz in -1.0f64..1.0,
        ) {
            let (g, m) = (Vector3::new(gx, gy, gz), Vector3::new(mx, my, mz));
            prop_assume!(m.cross(&g).norm() > 1e-3);
            let want = crate::angles::direction(&g, &m).into_inner();
            let got = Vector3::from(unit_direction([gx, gy, gz], [mx, my, mz]));
            prop_assert!((got - want).norm() < 1e-14);
        }
    }

    /// Runs of 4, 3, 1 and 2 members, so that every class has padding, with shot indices out
    /// of order.
    fn runs() -> Vec<Vec<usize>> {
        let mut runs = Vec::new();
        let mut next = 0;
        for len in [4, 4, 3, 1, 4, 2, 1, 4, 3, 4, 1] {
            runs.push((next..next + len).map(|i| (7 * i) % 31).collect());
            next += len;
        }
        runs
    }

    /// Raw readings of shot `i`.
    fn reading(i: usize) -> (Vector3<f64>, Vector3<f64>) {
        let t = i as f64;
        let g = Vector3::new((0.7 * t).sin(), (1.3 * t).cos(), 0.5 + 0.1 * t.sin());
        let m = Vector3::new((0.3 * t).cos(), 0.2 + (0.9 * t).sin(), (1.7 * t).sin());
        (g * 14000.0, m * 19000.0)
    }

    fn pass_of(
        runs: &[Vec<usize>],
        reading: impl Fn(usize) -> (Vector3<f64>, Vector3<f64>),
    ) -> Pass {
        let ends = runs.iter().scan(0, |n, r| {
            *n += r.len();
            Some(*n)
        });
        Pass::new(runs.concat(), ends.collect(), reading)
    }

    #[test]
    fn every_kernel_gives_the_same_bits() {
        let runs = runs();
        let mut plain = pass_of(&runs, reading);
        let n = plain.len();
        assert_eq!(plain.index(), runs.concat());
        // The instruction sets this CPU has, besides the baseline.
        let others: Vec<Isa> = match plain.isa {
            Isa::Plain => vec![],
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            Isa::Avx2 => vec![Isa::Avx2],
            #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
            Isa::Avx512 => vec![Isa::Avx2, Isa::Avx512],
        };
        let c = Coefficients {
            b_g: Vector3::new(0.01, -0.02, 0.03),
            n_l: Vector3::new(0.01, 0.0, -0.02),
            ..Coefficients::default()
        };
        let run = |p: &mut Pass| {
            let initial = p.initial(true);
            let sums = p.pass(&c, 0.8, 0.6, true);
            let residual = p.evaluate(&c, 0.8, 0.6);
            let errors: Vec<f64> = (0..n).map(|k| p.error(k)).collect();
            let calibrated: Vec<_> = (0..n).map(|k| p.calibrated(k)).collect();
            (
                format!("{initial:?}"),
                format!("{sums:?}"),
                residual,
                errors,
                calibrated,
            )
        };
        plain.isa = Isa::Plain;
        let want = run(&mut plain.clone());
        assert!(want.3.iter().all(|e| e.is_finite() && *e > 0.0));
        for isa in others {
            let mut p = plain.clone();
            p.isa = isa;
            assert_eq!(run(&mut p), want, "{isa:?}");
        }
    }

    /// The initialisation, a pass and the evaluation against a plain transcription of §3.1.2,
    /// §3.1.4 steps 1–2 and 4 and §3.1.5 step 2 on one shot at a time.
    #[test]
    fn kernels_match_the_steps_shot_by_shot() {
        let runs = runs();
        let mut p = pass_of(&runs, reading);
        let scaled = |i: usize| (reading(i).0 / FV, reading(i).1 / FV);
        let shots = runs.concat();
        let initial = p.initial(false);
        let n = shots.len() as f64;
        let g_mean = shots.iter().map(|&i| scaled(i).0).sum::<Vector3<f64>>() / n;
        let g_scatter: Matrix3<f64> = shots
            .iter()
            .map(|&i| (scaled(i).0 - g_mean) * (scaled(i).0 - g_mean).transpose())
            .sum();
        let sa: f64 = shots
            .iter()
            .map(|&i| scaled(i).0.cross(&scaled(i).1).norm())
            .sum();
        assert!((initial.g_mean - g_mean).amax() < 1e-15);
        assert!((initial.g_scatter - g_scatter).amax() < 1e-13);
        assert!((initial.sa - sa).abs() < 1e-13);
        let c = Coefficients {
            b_g: Vector3::new(0.01, -0.02, 0.03),
            ..Coefficients::default()
        };
        let (s, cos) = (0.8, 0.6);
        let sums = p.pass(&c, s, cos, false);
        let (mut sa, mut ca, mut sx, mut xg) = (0.0, 0.0, Vector3::zeros(), Matrix3::zeros());
        let mut residual = 0.0;
        for run in &runs {
            let big = |i: usize| (c.apply_g(&scaled(i).0), c.apply_m(&scaled(i).1));
            let (gf, mf) = big(run[0]);
            let (mut gs, mut ms) = (gf, mf);
            for &i in &run[1..] {
                let (g, m) = big(i);
                let (tg, tm) = crate::geometry::turn(&g, &m, &gf, &mf);
                gs += tg;
                ms += tm;
            }
            let (gi, mi) = crate::geometry::opt(&gs, &ms, s, cos);
            sa += ms.cross(&gi).norm();
            ca += ms.dot(&gi);
            for &i in run {
                let (g, m) = big(i);
                let (x, y) = crate::geometry::turn(&gi, &mi, &g, &m);
                sx += x;
                xg += x * (scaled(i).0 - g_mean).transpose();
                residual += (x - g).norm_squared() + (y - m).norm_squared();
            }
        }
        assert_eq!((sums.sa, sums.ca), (sa, ca));
        assert!((sums.sx - sx).amax() < 1e-13);
        assert!((sums.xg - xg).amax() < 1e-13);
        assert!((p.evaluate(&c, s, cos) - residual).abs() < 1e-13);
    }
}
