//! Batch lookups: many points in one call, with optional normals and footprints.
//!
//! This is the one lookup path of `octex sample`, the Python `Octex.sample` and the C
//! `octex_sample`: each checks its input the same way and gets the same numbers. Values come
//! out flat, `components` floats per point (3 for RGB channels, 4 for RGBA, 1 for scalars).
//!
//! ```
//! use octex::{mesh, sample::Footprints, ChannelDesc, Octex, Surface};
//! let m = mesh::builtin("sphere").unwrap();
//! let tex = Octex::new(&Surface::new(&m), vec![ChannelDesc::color("diffuse", [1.0, 0.5, 0.25])]).unwrap();
//! let packed = tex.pack();
//! let c = packed.find_channel("diffuse").unwrap();
//! let mut out = vec![0.0; 2 * 3];
//! packed.sample_into(c, &[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], None, Footprints::Uniform(0.0), &mut out).unwrap();
//! assert!((out[4] - 0.5).abs() < 0.01);
//! ```

use glam::Vec3;
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::packed::PackedOctex;
use crate::tree::Filter;

/// Points per parallel task of [`PackedOctex::par_sample_into`]: large enough that the
/// accessor's path cache pays off within a task and task overhead is noise (about 0.2 ms of
/// lookups), small enough to balance load across cores.
const CHUNK_POINTS: usize = 4096;

/// Packed trees from this size on are large enough that [`PackedOctex::sample_many`]'s
/// sort pays for its box lookups (a share of a server's last-level cache: on this project's
/// machine, 32 MiB of L3, a painted 1 M-node tree of 4.9 MB looked up 1.1x faster unsorted
/// and a painted 5 M-node tree of 24.6 MB 1.2x faster sorted).
const SORT_FROM_BYTES: usize = 8 << 20;

#[cfg(test)]
thread_local! {
    /// The tests' [`SORT_FROM_BYTES`], to take both ways on one small tree (read on the
    /// calling thread, before any task starts).
    static SORT_FROM: std::cell::Cell<usize> = const { std::cell::Cell::new(SORT_FROM_BYTES) };
}

/// Packed bytes from which [`PackedOctex::sample_many`] sorts box lookups.
fn sort_from() -> usize {
    #[cfg(test)]
    return SORT_FROM.with(|s| s.get());
    #[cfg(not(test))]
    SORT_FROM_BYTES
}

/// The filter widths of a batch of lookups (model units; 0 = the finest detail).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Footprints<'a> {
    /// One width for every point.
    Uniform(f32),
    /// One width per point.
    PerPoint(&'a [f32]),
}

impl Footprints<'_> {
    #[inline]
    fn at(&self, i: usize) -> f32 {
        match self {
            Footprints::Uniform(w) => *w,
            Footprints::PerPoint(w) => w[i],
        }
    }
}

fn bad(msg: String) -> Error {
    Error::InvalidParameter(msg)
}

impl PackedOctex {
    /// The index of the channel called `name`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the channels the octex has (the wording of
    /// [`Octex::require_channel`](crate::Octex::require_channel)).
    pub fn find_channel(&self, name: &str) -> Result<usize> {
        self.channel_index(name).ok_or_else(|| {
            let names: Vec<String> = self.channels().into_iter().map(|c| c.name).collect();
            bad(format!("no channel {name:?} (the octex has {})", names.join(", ")))
        })
    }

    /// Checks a batch: the channel exists, lengths agree, points are finite, footprints are
    /// finite and non-negative. Returns the channel's component count.
    fn check_batch(
        &self,
        channel: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        out: &[f32],
    ) -> Result<usize> {
        let channels = self.channels();
        let Some(desc) = channels.get(channel) else {
            return Err(bad(format!("channel {channel}: the octex has {} channels", channels.len())));
        };
        let n = points.len();
        if let Some(nr) = normals {
            if nr.len() != n {
                return Err(bad(format!("normals: {} for {n} points", nr.len())));
            }
            if let Some(i) = nr.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
                return Err(bad(format!("normals[{i}]: not finite")));
            }
        }
        match footprints {
            Footprints::Uniform(w) => {
                if !(w >= 0.0 && w.is_finite()) {
                    return Err(bad(format!("footprint: {w} is not a non-negative number")));
                }
            }
            Footprints::PerPoint(w) => {
                if w.len() != n {
                    return Err(bad(format!("footprint: {} widths for {n} points", w.len())));
                }
                if let Some(i) = w.iter().position(|w| !(*w >= 0.0 && w.is_finite())) {
                    return Err(bad(format!("footprint[{i}]: {} is not a non-negative number", w[i])));
                }
            }
        }
        if let Some(i) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(bad(format!("points[{i}]: not finite")));
        }
        let c = desc.ty.components();
        if out.len() != n * c {
            return Err(bad(format!("out: {} floats for {n} points of {c} components", out.len())));
        }
        Ok(c)
    }

    /// Looks up `points` (model space, reference pose) in `channel`, on the calling thread,
    /// writing `components` floats per point to `out` (the layout `octex sample` prints and
    /// the C API returns).
    ///
    /// `normals` (one per point; a zero normal means none) pick among normal-tagged samples
    /// on thin parts; `footprints` are filter widths in model units (see
    /// [`PackedOctex::filtered`]). Box-filtered lookups run 16 at a time side by side, each
    /// lane an [`Accessor`](crate::Accessor) over its own run of consecutive points: coherent
    /// points (scan lines, neighbouring texels) keep the accessor's cached path, and the cache
    /// misses of scattered points overlap instead of following one another (1.5-4x faster
    /// than one accessor on the benchmark's shuffled points). [`Filter::Smooth`] lookups go through
    /// one accessor in order. Each value is the one [`PackedOctex::filtered`] (or
    /// [`PackedOctex::smooth`]) gives for that point alone, bit for bit.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the argument: an unknown channel index, lengths that
    /// disagree, a non-finite point or normal, a negative or non-finite footprint. Nothing is
    /// written to `out` then.
    ///
    /// # Complexity
    /// O(n * depth) at worst, O(n) for coherent points.
    pub fn sample_into(
        &self,
        channel: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        out: &mut [f32],
    ) -> Result<()> {
        self.sample_into_with(channel, points, normals, footprints, Filter::Box, out)
    }

    /// [`PackedOctex::sample_into`] with either filter ([`Filter::Smooth`]: continuous across
    /// cell faces).
    ///
    /// # Errors
    /// As [`PackedOctex::sample_into`].
    pub fn sample_into_with(
        &self,
        channel: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        filter: Filter,
        out: &mut [f32],
    ) -> Result<()> {
        let c = self.check_batch(channel, points, normals, footprints, out)?;
        self.sample_unchecked(channel, c, 0, points, normals, footprints, filter, out);
        Ok(())
    }

    /// [`PackedOctex::sample_into`] on all cores (rayon), in tasks of a few thousand
    /// consecutive points; the values are the same, bit for bit.
    ///
    /// # Errors
    /// As [`PackedOctex::sample_into`].
    pub fn par_sample_into(
        &self,
        channel: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        out: &mut [f32],
    ) -> Result<()> {
        self.par_sample_into_with(channel, points, normals, footprints, Filter::Box, out)
    }

    /// [`PackedOctex::par_sample_into`] with either filter.
    ///
    /// # Errors
    /// As [`PackedOctex::sample_into`].
    pub fn par_sample_into_with(
        &self,
        channel: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        filter: Filter,
        out: &mut [f32],
    ) -> Result<()> {
        let c = self.check_batch(channel, points, normals, footprints, out)?;
        out.par_chunks_mut(CHUNK_POINTS * c).enumerate().for_each(|(k, o)| {
            let start = k * CHUNK_POINTS;
            let end = (start + CHUNK_POINTS).min(points.len());
            let nr = normals.map(|n| &n[start..end]);
            self.sample_unchecked(channel, c, start, &points[start..end], nr, footprints, filter, o);
        });
        Ok(())
    }

    /// [`PackedOctex::sample_into`] for points in any order, on all cores: the points are
    /// sorted by the Morton code of their lattice cell, so that neighbouring lookups share
    /// most of their path and hit the accessor's cache, looked up in tasks of a few thousand
    /// (rayon; each as [`PackedOctex::sample_into`] looks up its points), and the values are written back in input order. Each value is the same, bit
    /// for bit, as the one [`PackedOctex::filtered`] gives for that point alone.
    ///
    /// Use it for scattered points (a point cloud, a shuffled batch, texels of a texture
    /// atlas); points already coherent (scan lines) gain less from the sort than it costs
    /// and [`PackedOctex::par_sample_into`] suits them better. Box lookups in a tree small
    /// enough to stay in cache (under 8 MiB packed) are not sorted: the sort buys no locality
    /// there, and they run as [`PackedOctex::par_sample_into`] runs them.
    ///
    /// # Errors
    /// As [`PackedOctex::sample_into`]; nothing is written to `out` then.
    ///
    /// # Complexity
    /// O(n log n) for the sort (parallel), then as [`PackedOctex::sample_into`] on coherent
    /// points; O(n) extra memory (a key and an index per point, and the values once).
    pub fn sample_many(
        &self,
        channel: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        out: &mut [f32],
    ) -> Result<()> {
        self.sample_many_with(channel, points, normals, footprints, Filter::Box, out)
    }

    /// [`PackedOctex::sample_many`] with either filter.
    ///
    /// # Errors
    /// As [`PackedOctex::sample_into`].
    pub fn sample_many_with(
        &self,
        channel: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        filter: Filter,
        out: &mut [f32],
    ) -> Result<()> {
        let c = self.check_batch(channel, points, normals, footprints, out)?;
        // Indices that would not fit the sort keys, or box lookups in a tree that stays in
        // cache (see [`SORT_FROM_BYTES`]: the sort buys no locality there, and took two
        // fifths of the call on the lookup benchmark's square): the values are the same
        // unsorted. Smooth lookups are sorted whatever the tree's size: their cell cache
        // needs neighbouring points one after the other.
        let in_cache = filter == Filter::Box && self.memory_bytes() < sort_from();
        if u32::try_from(points.len()).is_err() || in_cache {
            self.par_sample_into_with(channel, points, normals, footprints, filter, out)?;
            return Ok(());
        }
        let root = self.root_cube();
        // One u64 per point: the top 32 bits of its Morton code (cells about 2^-10.7 of the
        // root across: finer order gains nothing) above its index, so that a plain integer
        // sort orders the points and carries the index along.
        let mut order: Vec<u64> = points
            .par_iter()
            .enumerate()
            // Points outside the root cube all take the root's value: sort them last.
            .map(|(i, p)| {
                let code = root.lattice(Vec3::from_array(*p)).map_or(u64::MAX, morton);
                (code >> 31) << 32 | i as u64
            })
            .collect();
        order.par_sort_unstable();
        let mut sorted = vec![0.0f32; out.len()];
        sorted.par_chunks_mut(CHUNK_POINTS * c).zip(order.par_chunks(CHUNK_POINTS)).for_each(|(o, idx)| {
            let input = |j: usize| {
                let i = (idx[j] & 0xffff_ffff) as usize;
                (Vec3::from_array(points[i]), normals.map(|n| Vec3::from_array(n[i])), footprints.at(i))
            };
            match filter {
                Filter::Box => self.batch_filtered(channel, c, idx.len(), input, o),
                Filter::Smooth => {
                    let mut acc = self.accessor();
                    for (j, o) in o.chunks_exact_mut(c).enumerate() {
                        let (p, n, w) = input(j);
                        o.copy_from_slice(&acc.smooth(p, n, w, channel)[..c]);
                    }
                }
            }
        });
        for (&k, v) in order.iter().zip(sorted.chunks_exact(c)) {
            let i = (k & 0xffff_ffff) as usize;
            out[i * c..i * c + c].copy_from_slice(v);
        }
        Ok(())
    }

    /// The lookups of a checked batch; `offset` is the index of `points[0]` in the batch
    /// (for per-point footprints).
    #[allow(clippy::too_many_arguments)]
    fn sample_unchecked(
        &self,
        channel: usize,
        components: usize,
        offset: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        filter: Filter,
        out: &mut [f32],
    ) {
        let input = |i: usize| {
            (Vec3::from_array(points[i]), normals.map(|n| Vec3::from_array(n[i])), footprints.at(offset + i))
        };
        match filter {
            // Box lookups descend side by side, their cache misses overlapping (packed/batch.rs).
            Filter::Box => self.batch_filtered(channel, components, points.len(), input, out),
            // Smooth lookups reuse the accessor's cached cells of the lookups before (each new
            // cell one child step below a cached one): one at a time, in input order.
            Filter::Smooth => {
                let mut acc = self.accessor();
                for (i, o) in out.chunks_exact_mut(components).enumerate() {
                    let (p, n, w) = input(i);
                    o.copy_from_slice(&acc.smooth(p, n, w, channel)[..components]);
                }
            }
        }
    }
}

/// The Morton code (Z order) of a lattice point: its bits interleaved, x lowest.
#[inline]
fn morton(q: [u32; 3]) -> u64 {
    spread3(q[0]) | spread3(q[1]) << 1 | spread3(q[2]) << 2
}

/// The low 21 bits of `x`, two zero bits between each.
#[inline]
fn spread3(x: u32) -> u64 {
    let mut v = u64::from(x) & 0x1f_ffff;
    v = (v | v << 32) & 0x001f_0000_0000_ffff;
    v = (v | v << 16) & 0x001f_0000_ff00_00ff;
    v = (v | v << 8) & 0x100f_00f0_0f00_f00f;
    v = (v | v << 4) & 0x10c3_0c30_c30c_30c3;
    v = (v | v << 2) & 0x1249_2492_4924_9249;
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
    use crate::{mesh, ChannelDesc, Octex, Surface};

    /// A sphere with a few strokes on it (so lookups cross many cells), two channels.
    fn painted() -> PackedOctex {
        painted_editable().pack()
    }

    fn painted_editable() -> Octex {
        painted_at(128, 6.0)
    }

    /// The painted sphere seen at `res` pixels square with brushes of `radius` pixels: a
    /// finer view makes finer cells.
    fn painted_at(res: u32, radius: f32) -> Octex {
        let m = mesh::builtin("sphere").unwrap();
        let surface = Surface::new(&m);
        let tex = Octex::new(
            &surface,
            vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]), ChannelDesc::scalar("bump", 0.25)],
        )
        .unwrap();
        let mut s = Session::with_undo_budget(tex, surface, 0);
        let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, res, res);
        let f = res as f32 / 128.0;
        for (k, color) in [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]].into_iter().enumerate() {
            let brush = Brush { color: BrushColor::Rgb(color), radius, ..Brush::default() };
            let y = (50.0 + 20.0 * k as f32) * f;
            let stroke = Stroke::new(brush, &[[40.0 * f, y], [90.0 * f, y + 5.0 * f]]);
            s.apply_stroke(&cam, &stroke, &Settings::default()).unwrap();
        }
        s.into_octex()
    }

    /// Points spread over the sphere (a golden-angle spiral), not chosen by the tree.
    fn spiral(n: usize) -> Vec<[f32; 3]> {
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - z * z).sqrt();
                let a = i as f32 * 2.399_963;
                [r * a.cos(), r * a.sin(), z]
            })
            .collect()
    }

    #[test]
    fn batches_equal_single_lookups_serial_and_parallel() {
        let t = painted();
        let pts = spiral(3 * CHUNK_POINTS + 17);
        let widths: Vec<f32> = (0..pts.len()).map(|i| (i % 7) as f32 * 0.01).collect();
        for (channel, c) in [(0usize, 3usize), (1, 1)] {
            let mut a = vec![0.0; pts.len() * c];
            let mut b = vec![-1.0; pts.len() * c];
            t.sample_into(channel, &pts, Some(&pts), Footprints::PerPoint(&widths), &mut a).unwrap();
            t.par_sample_into(channel, &pts, Some(&pts), Footprints::PerPoint(&widths), &mut b).unwrap();
            assert_eq!(a, b, "parallel batches give the same bits");
            for (i, p) in pts.iter().enumerate() {
                let v = t.filtered(Vec3::from_array(*p), Some(Vec3::from_array(*p)), widths[i], channel);
                assert_eq!(&a[i * c..i * c + c], &v[..c], "point {i}");
            }
        }
        // The strokes really are in there: some points are red-ish, most white.
        let mut rgb = vec![0.0; pts.len() * 3];
        t.sample_into(0, &pts, None, Footprints::Uniform(0.0), &mut rgb).unwrap();
        let red = rgb.chunks(3).filter(|v| v[0] > 0.9 && v[1] < 0.1).count();
        let white = rgb.chunks(3).filter(|v| v.iter().all(|&x| x > 0.99)).count();
        assert!(red > 0 && white > pts.len() / 2, "{red} red, {white} white");
    }

    #[test]
    fn grid_starts_give_the_values_of_root_descents_and_the_editable_tree() {
        use rand::{Rng, SeedableRng};
        let tree = painted_at(1024, 12.0);
        let with = tree.pack();
        assert!(with.grid_depth().is_some(), "{} nodes: big enough for a grid", with.node_count());
        assert!(with.grid_bytes() > 0 && with.memory_bytes() > with.grid_bytes());
        let without = with.clone().without_grid();
        assert_eq!(without.grid_depth(), None);
        let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
        // Runs of neighbouring points, random jumps, and widths from the finest to coarser
        // than the grid's cells interleaved, so that grid starts, cached paths and root
        // restarts follow one another in one accessor.
        let (mut a, mut b) = (with.accessor(), without.accessor());
        let mut p = Vec3::Z;
        for i in 0..20_000 {
            if i % 16 == 0 {
                let d = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
                p = d.normalize_or(Vec3::Z) * rng.gen_range(0.98..1.02);
            } else {
                p += Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)) * 0.003;
            }
            let w = [0.0, 0.0, 0.001, 0.01, 0.05, 0.3][rng.gen_range(0..6)];
            let n = if rng.gen_bool(0.5) { Some(p) } else { None };
            let c = rng.gen_range(0..2);
            let va = a.filtered(p, n, w, c);
            assert_eq!(va, b.filtered(p, n, w, c), "p {p} w {w} channel {c}");
            assert_eq!(va, with.filtered(p, n, w, c), "p {p} w {w} channel {c}, fresh accessor");
            let e = tree.get_filtered(p, n, w, c);
            assert!((0..4).all(|k| (va[k] - e[k]).abs() < 1e-6), "p {p} w {w}: {va:?} vs editable {e:?}");
            if w == 0.0 {
                assert_eq!(va, tree.get_value(p, n, c), "point lookup at {p}");
            }
        }
    }

    #[test]
    fn morton_interleaves_the_bits_of_each_axis() {
        let brute =
            |q: [u32; 3]| (0..21).fold(0u64, |m, b| (0..3).fold(m, |m, a| m | u64::from(q[a] >> b & 1) << (3 * b + a)));
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..1000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let q = [x as u32 & 0x1f_ffff, (x >> 21) as u32 & 0x1f_ffff, (x >> 42) as u32 & 0x1f_ffff];
            assert_eq!(morton(q), brute(q), "{q:?}");
        }
        assert_eq!(morton([0x1f_ffff; 3]), (1u64 << 63) - 1);
    }

    #[test]
    fn sample_many_equals_single_lookups_on_random_points() {
        use rand::{Rng, SeedableRng};
        let t = painted();
        let mut rng = rand::rngs::StdRng::seed_from_u64(20021);
        let n = 5 * CHUNK_POINTS + 3;
        // Random directions at radii around the sphere's, some outside the root cube.
        let pts: Vec<[f32; 3]> = (0..n)
            .map(|_| {
                let d = Vec3::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
                (d.normalize_or(Vec3::Z) * rng.gen_range(0.9..1.1) * if rng.gen_bool(0.02) { 3.0 } else { 1.0 })
                    .to_array()
            })
            .collect();
        let normals: Vec<[f32; 3]> = pts.iter().map(|p| if rng.gen_bool(0.5) { *p } else { [0.0; 3] }).collect();
        let widths: Vec<f32> = (0..n).map(|_| if rng.gen_bool(0.3) { 0.0 } else { rng.gen_range(0.0..0.2) }).collect();
        // Sorted (the tree counts as large), unsorted (as small), and as the tree's size has it.
        assert!(t.memory_bytes() < SORT_FROM_BYTES, "the painted sphere stays in cache");
        for (w, from) in [Some(0), Some(usize::MAX), None].into_iter().enumerate() {
            SORT_FROM.with(|s| s.set(from.unwrap_or(SORT_FROM_BYTES)));
            let many = |channel: usize, normals: Option<&[[f32; 3]]>, fp: Footprints, out: &mut [f32]| {
                t.sample_many(channel, &pts, normals, fp, out).unwrap()
            };
            for (channel, c) in [(0usize, 3usize), (1, 1)] {
                let mut a = vec![-1.0; n * c];
                many(channel, Some(&normals), Footprints::PerPoint(&widths), &mut a);
                for (i, p) in pts.iter().enumerate() {
                    let v = t.filtered(Vec3::from_array(*p), Some(Vec3::from_array(normals[i])), widths[i], channel);
                    assert_eq!(&a[i * c..i * c + c], &v[..c], "way {w}, point {i}");
                }
                let mut b = vec![-1.0; n * c];
                many(channel, None, Footprints::Uniform(0.0), &mut b);
                for (i, p) in pts.iter().enumerate() {
                    let want = &t.lookup(Vec3::from_array(*p), None, channel)[..c];
                    assert_eq!(&b[i * c..i * c + c], want, "way {w}, point {i}");
                }
            }
        }
        let mut out = vec![7.0; 3];
        let e = t.sample_many(0, &[[0.0, f32::NAN, 0.0]], None, Footprints::Uniform(0.0), &mut out).unwrap_err();
        assert!(e.to_string().contains("points[0]: not finite"), "{e}");
        assert_eq!(out, [7.0; 3]);
    }

    #[test]
    fn bad_batches_name_the_argument_and_write_nothing() {
        let t = painted();
        let pts = [[0.0, 0.0, 1.0], [f32::NAN, 0.0, 0.0]];
        let mut out = vec![7.0; 6];
        let err = |r: Result<()>| r.unwrap_err().to_string();
        let e = err(t.sample_into(0, &pts, None, Footprints::Uniform(0.0), &mut out));
        assert!(e.contains("points[1]: not finite"), "{e}");
        assert!(out.iter().all(|&x| x == 7.0));
        let ok = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]];
        let e = err(t.sample_into(0, &ok, None, Footprints::Uniform(-1.0), &mut out));
        assert!(e.contains("footprint: -1"), "{e}");
        let e = err(t.sample_into(0, &ok, None, Footprints::PerPoint(&[0.0]), &mut out));
        assert!(e.contains("footprint: 1 widths for 2 points"), "{e}");
        let e = err(t.sample_into(0, &ok, Some(&ok[..1]), Footprints::Uniform(0.0), &mut out));
        assert!(e.contains("normals: 1 for 2 points"), "{e}");
        let e = err(t.sample_into(1, &ok, None, Footprints::Uniform(0.0), &mut out));
        assert!(e.contains("out: 6 floats for 2 points of 1 components"), "{e}");
        let e = err(t.sample_into(5, &ok, None, Footprints::Uniform(0.0), &mut out));
        assert!(e.contains("channel 5: the octex has 2 channels"), "{e}");
        let e = t.find_channel("specular").unwrap_err().to_string();
        assert!(e.contains("no channel \"specular\" (the octex has diffuse, bump)"), "{e}");
        assert_eq!(t.find_channel("bump").unwrap(), 1);
    }
}
