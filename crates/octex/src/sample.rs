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

/// Points per parallel task of [`PackedOctex::par_sample_into`]: large enough that the
/// accessor's path cache pays off within a task and task overhead is noise (about 0.2 ms of
/// lookups), small enough to balance load across cores.
const CHUNK_POINTS: usize = 4096;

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
    /// [`PackedOctex::filtered`]). Points are looked up in order through one
    /// [`Accessor`](crate::Accessor), so coherent points (scan lines, neighbouring texels) are
    /// fast.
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
        let c = self.check_batch(channel, points, normals, footprints, out)?;
        self.sample_unchecked(channel, c, 0, points, normals, footprints, out);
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
        let c = self.check_batch(channel, points, normals, footprints, out)?;
        out.par_chunks_mut(CHUNK_POINTS * c).enumerate().for_each(|(k, o)| {
            let start = k * CHUNK_POINTS;
            let end = (start + CHUNK_POINTS).min(points.len());
            let nr = normals.map(|n| &n[start..end]);
            self.sample_unchecked(channel, c, start, &points[start..end], nr, footprints, o);
        });
        Ok(())
    }

    /// The lookups of a checked batch; `offset` is the index of `points[0]` in the batch
    /// (for per-point footprints).
    fn sample_unchecked(
        &self,
        channel: usize,
        components: usize,
        offset: usize,
        points: &[[f32; 3]],
        normals: Option<&[[f32; 3]]>,
        footprints: Footprints,
        out: &mut [f32],
    ) {
        let mut acc = self.accessor();
        for (i, (p, o)) in points.iter().zip(out.chunks_exact_mut(components)).enumerate() {
            let n = normals.map(|n| Vec3::from_array(n[i]));
            let v = acc.filtered(Vec3::from_array(*p), n, footprints.at(offset + i), channel);
            o.copy_from_slice(&v[..components]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
    use crate::{mesh, ChannelDesc, Octex, Surface};

    /// A sphere with a few strokes on it (so lookups cross many cells), two channels.
    fn painted() -> PackedOctex {
        let m = mesh::builtin("sphere").unwrap();
        let surface = Surface::new(&m);
        let tex = Octex::new(
            &surface,
            vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]), ChannelDesc::scalar("bump", 0.25)],
        )
        .unwrap();
        let mut s = Session::with_undo_budget(tex, surface, 0);
        let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 128, 128);
        for (k, color) in [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]].into_iter().enumerate() {
            let brush = Brush { color: BrushColor::Rgb(color), radius: 6.0, ..Brush::default() };
            let y = 50.0 + 20.0 * k as f32;
            s.apply_stroke(&cam, &Stroke::new(brush, &[[40.0, y], [90.0, y + 5.0]]), &Settings::default()).unwrap();
        }
        s.into_octex().pack()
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
