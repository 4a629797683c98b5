//! Strokes: a polyline of screen points with pressure, turned into dabs and then into one
//! coverage buffer per stroke.
//!
//! Coverage combines dabs by their **maximum**, as a painter's stroke does: dragging a brush of
//! opacity 0.5 over the same spot many times within one stroke leaves it at 0.5, never more.
//! Successive strokes do stack (each is composited over the result of the previous one).

use std::fmt;

use glam::Vec2;
use rayon::prelude::*;
use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use super::brush::{falloff, Brush};
use super::live::Mirror;
use super::raster::ScreenRect;
use crate::error::{Error, Result};

/// The smallest distance between two dabs, in pixels (bounds the dab count of a stroke).
pub const MIN_DAB_STEP_PX: f32 = 0.25;

/// The most dabs one stroke may lay (about 4 000 screen widths of a 1-pixel brush).
pub const MAX_DABS: usize = 1 << 20;

/// Unpainted pixels kept around a stroke's dabs in its coverage rectangle.
pub const COVERAGE_MARGIN_PX: f32 = 2.0;

/// Rows per parallel band of the coverage buffer.
const BAND_ROWS: usize = 16;

/// Pixels below which coverage is computed on one thread.
const PARALLEL_MIN: usize = 64 * 1024;

/// One point of a stroke, in screen pixels from the top-left corner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrokePoint {
    /// Pixels from the left edge.
    pub x: f32,
    /// Pixels from the top edge.
    pub y: f32,
    /// Pen pressure, 0..1 (1 when the device has none); scales radius and opacity.
    pub pressure: f32,
}

impl StrokePoint {
    /// A point at full pressure.
    pub fn new(x: f32, y: f32) -> StrokePoint {
        StrokePoint { x, y, pressure: 1.0 }
    }

    /// The position.
    pub fn pos(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }
}

impl Serialize for StrokePoint {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        if self.pressure == 1.0 {
            [self.x, self.y].serialize(s)
        } else {
            [self.x, self.y, self.pressure].serialize(s)
        }
    }
}

impl<'de> Deserialize<'de> for StrokePoint {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = StrokePoint;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("[x, y] or [x, y, pressure]")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<StrokePoint, A::Error> {
                let mut c = [0f32, 0.0, 1.0];
                let mut n = 0;
                while let Some(x) = seq.next_element::<f32>()? {
                    if n == 3 {
                        return Err(de::Error::invalid_length(4, &self));
                    }
                    c[n] = x;
                    n += 1;
                }
                if n < 2 {
                    return Err(de::Error::invalid_length(n, &self));
                }
                Ok(StrokePoint { x: c[0], y: c[1], pressure: c[2] })
            }
        }
        d.deserialize_seq(V)
    }
}

/// The most work one stroke may cost, in pixel-dabs: the pixels of every dab's square
/// (clipped to the image) summed over the dabs, plus one per point (see [`stroke_work`]). About
/// 4.3 G: a few seconds of coverage on one core; a full-view brush (4096 x 4096 pixels) may
/// lay 256 dabs, a brush 100 pixels across 400 000. Checked before anything is painted.
pub const MAX_STROKE_WORK: u64 = 1 << 32;

/// The work of laying `dabs` over a `width` x `height` image: the pixels of each dab's
/// bounding square clipped to the image (what [`Coverage::from_dabs`] evaluates), summed.
pub fn dab_work(dabs: &[Dab], width: u32, height: u32) -> u64 {
    dabs.iter()
        .filter(|d| d.radius > 0.0 && d.opacity > 0.0)
        .map(|d| ScreenRect::covering(d.center - d.radius, d.center + d.radius, width, height).area() as u64)
        .sum()
}

/// The work of a stroke laying `dabs` through `points` points over a `width` x `height`
/// image ([`dab_work`] plus one per point), checked against [`MAX_STROKE_WORK`] with
/// `earlier` (the work of the pieces of the same stroke laid before) added.
///
/// # Errors
/// [`Error::Limits`] past the limit, saying by how much.
pub fn stroke_work(dabs: &[Dab], points: usize, width: u32, height: u32, earlier: u64) -> Result<u64> {
    let work = earlier.saturating_add(dab_work(dabs, width, height)).saturating_add(points as u64);
    if work > MAX_STROKE_WORK {
        return Err(Error::Limits(format!(
            "stroke: it would cost {work} pixel-dabs (every dab times the pixels it covers, plus its points), \
             {:.1}x the limit of {MAX_STROKE_WORK}; use a smaller radius, a larger spacing or a shorter stroke",
            work as f64 / MAX_STROKE_WORK as f64
        )));
    }
    Ok(work)
}

/// A brush dragged along a polyline.
#[derive(Debug, Clone, PartialEq)]
pub struct Stroke {
    /// The brush.
    pub brush: Brush,
    /// The polyline, in screen pixels; at least one point.
    pub points: Vec<StrokePoint>,
    /// Also paint the stroke mirrored across a model-space plane (symmetry painting; see
    /// [`Mirror`]). Applied by [`Session`](super::Session).
    pub mirror: Option<Mirror>,
    /// How a live stroke arrived: it was applied after its first `pieces[0]` points, then
    /// after `pieces[1]`, ..., then whole (strictly increasing, each below `points.len()`;
    /// the last may equal it: the stroke ended with a piece of no new point).
    /// Empty: applied at once. Replaying the same pieces gives the same tree bit for bit
    /// (see [`Session::begin_stroke`](super::Session::begin_stroke)).
    pub pieces: Vec<u32>,
}

/// One stamp of the brush.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dab {
    /// Centre, screen pixels.
    pub center: Vec2,
    /// Radius in pixels (pressure applied).
    pub radius: f32,
    /// Peak strength 0..1 (opacity times pressure).
    pub opacity: f32,
}

impl Stroke {
    /// A stroke of `brush` through `points` at full pressure.
    pub fn new(brush: Brush, points: &[[f32; 2]]) -> Stroke {
        Stroke {
            brush,
            points: points.iter().map(|p| StrokePoint::new(p[0], p[1])).collect(),
            mirror: None,
            pieces: Vec::new(),
        }
    }

    /// A stroke of `brush` swept in rows over a whole `width` x `height` view, left to
    /// right then back, the rows a brush radius apart from half a radius down: a hard brush
    /// covers every pixel (a fill of everything the view sees). A view over about a
    /// million rows of the radius makes as many points: keep `height / radius` sensible.
    pub fn covering(brush: Brush, width: f32, height: f32) -> Stroke {
        let r = brush.radius.max(0.5);
        let mut pts = Vec::new();
        // (One row at least: a view lower than half the radius has it through its middle.)
        let (mut y, mut left) = ((r * 0.5).min(height * 0.5), true);
        loop {
            let (a, b) = if left { (0.0, width) } else { (width, 0.0) };
            pts.push([a, y]);
            pts.push([b, y]);
            left = !left;
            y += r;
            if y >= height || !y.is_finite() {
                break;
            }
        }
        Stroke::new(brush, &pts)
    }

    /// Checks the brush and the points; messages start with the field's name.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a bad brush, no points, a non-finite coordinate or a
    /// pressure outside 0..=1.
    pub fn validate(&self) -> Result<()> {
        self.brush.validate()?;
        if self.points.is_empty() {
            return Err(Error::InvalidParameter("points: a stroke needs at least one point".into()));
        }
        for (i, p) in self.points.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(Error::InvalidParameter(format!("points[{i}]: coordinates must be finite")));
            }
            if !(0.0..=1.0).contains(&p.pressure) {
                return Err(Error::InvalidParameter(format!("points[{i}]: pressure must be between 0 and 1")));
            }
        }
        let mut last = 0;
        let n = self.points.len();
        for (i, &k) in self.pieces.iter().enumerate() {
            // The last piece may be empty (a live stroke ended with no new point).
            if k <= last || k as usize > n || (k as usize == n && i + 1 != self.pieces.len()) {
                return Err(Error::InvalidParameter(format!(
                    "pieces[{i}]: must be more than the previous piece and at most the point count ({n})"
                )));
            }
            last = k;
        }
        Ok(())
    }

    /// The dabs along the polyline: one at the first point, then one every `spacing` times
    /// the local (pressure-scaled) radius, and one at the last point unless a dab lies within
    /// half a step of it. Pressure is interpolated linearly along each segment. A
    /// [`DabTrail`] lays the same dabs as the points arrive.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an invalid stroke; [`Error::Limits`] past
    /// [`MAX_DABS`] dabs.
    pub fn dabs(&self) -> Result<Vec<Dab>> {
        self.validate()?;
        let mut trail = DabTrail::new(&self.brush);
        let mut out = Vec::new();
        trail.extend(&self.points, &mut out)?;
        out.extend(trail.finish());
        Ok(out)
    }
}

/// The dabs of a stroke laid as its points arrive (live painting): after any prefix of the
/// points, [`DabTrail::extend`] has laid exactly the dabs [`Stroke::dabs`] lays along that
/// prefix, except the closing dab at its last point, which only [`DabTrail::finish`] adds
/// (a polyline that goes on does not end there). So the dabs of a stroke fed in pieces are
/// the dabs of the whole stroke, whatever the pieces.
#[derive(Debug, Clone)]
pub struct DabTrail {
    radius: f32,
    opacity: f32,
    spacing: f32,
    last: Option<StrokePoint>,
    /// Distance along the polyline since the last dab.
    since: f32,
    count: usize,
}

impl DabTrail {
    /// A trail of `brush` with no points yet.
    pub fn new(brush: &Brush) -> DabTrail {
        DabTrail {
            radius: brush.radius,
            opacity: brush.opacity,
            spacing: brush.spacing,
            last: None,
            since: 0.0,
            count: 0,
        }
    }

    fn dab(&self, p: Vec2, pressure: f32) -> Dab {
        Dab { center: p, radius: self.radius * pressure, opacity: self.opacity * pressure }
    }

    fn step_at(&self, pressure: f32) -> f32 {
        (self.spacing * self.radius * pressure).max(MIN_DAB_STEP_PX)
    }

    /// Dabs laid so far.
    pub fn dab_count(&self) -> usize {
        self.count
    }

    /// Extends the polyline by `points` (already validated), appending the new dabs to `out`.
    ///
    /// # Errors
    /// [`Error::Limits`] when the stroke passes [`MAX_DABS`] dabs.
    pub fn extend(&mut self, points: &[StrokePoint], out: &mut Vec<Dab>) -> Result<()> {
        for &c in points {
            let Some(a) = self.last.replace(c) else {
                out.push(self.dab(c.pos(), c.pressure));
                self.count = 1;
                continue;
            };
            let len = a.pos().distance(c.pos());
            if len <= 0.0 || len.is_nan() {
                continue;
            }
            let mut s = 0.0f32;
            loop {
                let pressure = a.pressure + (c.pressure - a.pressure) * (s / len);
                let need = self.step_at(pressure) - self.since;
                if s + need > len {
                    self.since += len - s;
                    break;
                }
                s += need;
                self.since = 0.0;
                let t = s / len;
                out.push(self.dab(a.pos().lerp(c.pos(), t), a.pressure + (c.pressure - a.pressure) * t));
                self.count += 1;
                if self.count > MAX_DABS {
                    return Err(Error::Limits(format!(
                        "a stroke may lay at most {MAX_DABS} dabs; use a larger spacing"
                    )));
                }
            }
        }
        Ok(())
    }

    /// The closing dab at the last point (when the last dab lies half a step or more before
    /// it), as [`Stroke::dabs`] ends.
    pub fn finish(&self) -> Option<Dab> {
        let last = self.last?;
        (self.count > 0 && self.since >= 0.5 * self.step_at(last.pressure)).then(|| self.dab(last.pos(), last.pressure))
    }
}

/// The paint strength of one stroke per pixel of a rectangle: the maximum over its dabs.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    rect: ScreenRect,
    values: Vec<f32>,
}

impl Coverage {
    /// Rasterizes `dabs` of a brush of `hardness` into a `width` x `height` image; the buffer
    /// covers only the dabs' bounding rectangle (clipped to the image).
    pub fn from_dabs(dabs: &[Dab], hardness: f32, width: u32, height: u32) -> Coverage {
        Coverage::from_dabs_reusing(dabs, hardness, width, height, Vec::new())
    }

    /// The rectangle the coverage of `dabs` over a `width` x `height` image covers (what
    /// [`Coverage::from_dabs_reusing`] allocates a value for, pixel by pixel).
    pub(crate) fn rect_of(dabs: &[Dab], width: u32, height: u32) -> ScreenRect {
        let mut min = Vec2::splat(f32::INFINITY);
        let mut max = Vec2::splat(f32::NEG_INFINITY);
        for d in dabs.iter().filter(|d| d.radius > 0.0 && d.opacity > 0.0) {
            min = min.min(d.center - d.radius);
            max = max.max(d.center + d.radius);
        }
        // A margin of unpainted pixels all round: the walk sees that a cell reaching past the
        // paint is not uniformly painted (without it, a cell straddling the rectangle's edge
        // would look uniform, its outside part having no samples at all).
        let margin = Vec2::splat(COVERAGE_MARGIN_PX);
        ScreenRect::covering(min - margin, max + margin, width, height)
    }

    /// [`Coverage::from_dabs`] writing into `buffer`'s memory (see [`Coverage::into_values`]):
    /// a painting session reuses its buffers so that a large stroke does not pay for fresh
    /// pages every time.
    pub fn from_dabs_reusing(dabs: &[Dab], hardness: f32, width: u32, height: u32, buffer: Vec<f32>) -> Coverage {
        let rect = Coverage::rect_of(dabs, width, height);
        let mut values = buffer;
        values.clear();
        values.resize(rect.area(), 0.0);
        if values.is_empty() {
            return Coverage { rect, values };
        }
        let w = rect.width() as usize;
        let draw_band = |(bi, band): (usize, &mut [f32])| {
            let y0 = rect.y0 + (bi * BAND_ROWS) as u32;
            let y1 = y0 + (band.len() / w) as u32;
            for d in dabs {
                if !(d.radius > 0.0 && d.opacity > 0.0) {
                    continue;
                }
                let r = ScreenRect::covering(d.center - d.radius, d.center + d.radius, rect.x1, y1);
                let (ya, yb) = (r.y0.max(y0), r.y1);
                let (xa, xb) = (r.x0.max(rect.x0), r.x1);
                for y in ya..yb {
                    let dy = y as f32 + 0.5 - d.center.y;
                    let row = &mut band[(y - y0) as usize * w..][..w];
                    for x in xa..xb {
                        let dx = x as f32 + 0.5 - d.center.x;
                        let a = falloff((dx * dx + dy * dy).sqrt(), d.radius, hardness) * d.opacity;
                        let v = &mut row[(x - rect.x0) as usize];
                        if a > *v {
                            *v = a;
                        }
                    }
                }
            }
        };
        if values.len() >= PARALLEL_MIN {
            values.par_chunks_mut(w * BAND_ROWS).enumerate().for_each(draw_band);
        } else {
            values.chunks_mut(w * BAND_ROWS).enumerate().for_each(draw_band);
        }
        Coverage { rect, values }
    }

    /// Gives the buffer back for reuse.
    pub fn into_values(self) -> Vec<f32> {
        self.values
    }

    /// The rectangle covered.
    pub fn rect(&self) -> ScreenRect {
        self.rect
    }

    /// Coverage values, row-major over [`Coverage::rect`].
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Coverage values, to be rewritten in place (a live stroke turns them into the increase
    /// over what its earlier pieces laid).
    pub fn values_mut(&mut self) -> &mut [f32] {
        &mut self.values
    }

    /// The coverage at pixel `(x, y)` (0 outside the rectangle).
    pub fn at(&self, x: u32, y: u32) -> f32 {
        if self.rect.contains(x, y) {
            self.values[self.rect.index(x, y)]
        } else {
            0.0
        }
    }

    /// True when no pixel receives paint.
    pub fn is_empty(&self) -> bool {
        self.values.iter().all(|&v| v <= 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brush(radius: f32, spacing: f32) -> Brush {
        Brush { radius, spacing, hardness: 1.0, ..Brush::default() }
    }

    #[test]
    fn covering_strokes_reach_every_pixel() {
        for (w, h, r) in [(64u32, 48u32, 4.0f32), (37, 101, 8.4), (10, 10, 30.0), (200, 3, 0.7)] {
            let s = Stroke::covering(Brush { radius: r, hardness: 1.0, ..Brush::default() }, w as f32, h as f32);
            let c = Coverage::from_dabs(&s.dabs().unwrap(), 1.0, w, h);
            let missed = c.values().iter().filter(|&&v| v < 1.0).count();
            assert_eq!(missed, 0, "{w}x{h}, radius {r}");
        }
    }

    #[test]
    fn dabs_are_spaced_by_a_fraction_of_the_radius() {
        let s = Stroke::new(brush(10.0, 0.25), &[[0.0, 0.0], [100.0, 0.0]]);
        let d = s.dabs().unwrap();
        assert_eq!(d.len(), 41);
        for w in d.windows(2) {
            assert!((w[1].center.x - w[0].center.x - 2.5).abs() < 1e-3);
        }
        assert_eq!(d.last().unwrap().center, Vec2::new(100.0, 0.0));
    }

    #[test]
    fn a_single_point_gives_one_dab_and_pressure_scales() {
        let mut s = Stroke::new(brush(10.0, 0.25), &[[5.0, 5.0]]);
        s.points[0].pressure = 0.5;
        let d = s.dabs().unwrap();
        assert_eq!(d.len(), 1);
        assert_eq!(d[0].radius, 5.0);
        assert_eq!(d[0].opacity, 0.5);
    }

    #[test]
    fn pressure_is_interpolated_along_segments() {
        let mut s = Stroke::new(brush(10.0, 0.1), &[[0.0, 0.0], [100.0, 0.0]]);
        s.points[0].pressure = 0.2;
        let d = s.dabs().unwrap();
        for w in d.windows(2) {
            assert!(w[1].radius >= w[0].radius - 1e-4);
        }
        assert!(d[0].radius < 2.1 && d.last().unwrap().radius > 9.9);
    }

    #[test]
    fn the_work_of_a_stroke_is_its_dabs_times_their_pixels_and_is_bounded() {
        // One dab of radius 10 inside a 100 x 100 image: its 20 x 20 square, give or take a
        // row and a column of rounding; at the corner, clipped to a quarter of that.
        let d = Dab { center: Vec2::new(50.3, 49.8), radius: 10.0, opacity: 1.0 };
        let w = dab_work(&[d], 100, 100);
        assert!((400..=441).contains(&w), "{w}");
        let corner = Dab { center: Vec2::ZERO, ..d };
        assert!((100..=121).contains(&dab_work(&[corner], 100, 100)));
        assert_eq!(dab_work(&[Dab { opacity: 0.0, ..d }], 100, 100), 0);
        // Never less than the pixels the dabs' coverage actually reaches (counted from the
        // coverage buffer, dab by dab).
        let s = Stroke::new(brush(7.5, 0.3), &[[3.0, 4.0], [60.0, 90.0], [95.0, 20.0]]);
        let dabs = s.dabs().unwrap();
        let reached: u64 = dabs
            .iter()
            .map(|d| Coverage::from_dabs(&[*d], 1.0, 100, 100).values().iter().filter(|&&v| v > 0.0).count() as u64)
            .sum();
        let work = stroke_work(&dabs, s.points.len(), 100, 100, 0).unwrap();
        assert!(work >= reached + 3 && work <= 2 * reached, "{work} vs {reached} pixels reached");
        // The work bomb: radius 2048 and spacing 1e-30 (a dab every quarter pixel)
        // along ten segments of a full-HD view: refused before painting, saying by how much.
        let pts: Vec<[f32; 2]> = (0..11).map(|i| [100.0 + 170.0 * i as f32, 540.0]).collect();
        let bomb = Stroke::new(brush(2048.0, 1e-30), &pts);
        let dabs = bomb.dabs().unwrap();
        let Err(Error::Limits(msg)) = stroke_work(&dabs, pts.len(), 1920, 1080, 0) else { panic!("not refused") };
        let want = dabs.len() as u64 * 1920 * 1080 + 11;
        assert!(msg.contains(&want.to_string()) && msg.contains("3.3x the limit"), "{msg}");
        // Earlier pieces count: a piece within the budget alone is refused after them.
        let one = [Dab { center: Vec2::new(960.0, 540.0), radius: 4000.0, opacity: 1.0 }];
        assert_eq!(stroke_work(&one, 1, 1920, 1080, 0).unwrap(), 1920 * 1080 + 1);
        assert!(stroke_work(&one, 1, 1920, 1080, MAX_STROKE_WORK - 1000).is_err());
    }

    #[test]
    fn dab_count_is_bounded() {
        let s = Stroke::new(brush(0.001, 0.01), &[[0.0, 0.0], [1e9, 0.0]]);
        assert!(matches!(s.dabs(), Err(Error::Limits(_))));
    }

    #[test]
    fn overlapping_dabs_do_not_stack_beyond_the_opacity() {
        let b = Brush { opacity: 0.5, ..brush(8.0, 0.05) };
        let s = Stroke::new(b, &[[50.0, 50.0], [60.0, 50.0]]);
        let c = Coverage::from_dabs(&s.dabs().unwrap(), 1.0, 200, 100);
        assert!(c.values().iter().all(|&v| v <= 0.5));
        assert_eq!(c.at(55, 50), 0.5);
        assert_eq!(c.at(90, 50), 0.0);
    }

    #[test]
    fn coverage_is_clipped_to_the_image_and_matches_the_disc() {
        let s = Stroke::new(brush(10.0, 0.25), &[[2.0, 2.0]]);
        let c = Coverage::from_dabs(&s.dabs().unwrap(), 1.0, 50, 50);
        assert_eq!(c.rect().x0, 0);
        let painted = c.values().iter().filter(|&&v| v > 0.0).count();
        // A quarter-ish of a disc of radius 10 around (2, 2), clipped at the corner.
        assert!(painted > 100 && painted < 200, "{painted}");
        let s = Stroke::new(brush(10.0, 0.25), &[[25.0, 25.0]]);
        let c = Coverage::from_dabs(&s.dabs().unwrap(), 1.0, 50, 50);
        let painted = c.values().iter().filter(|&&v| v > 0.0).count() as f32;
        assert!((painted - std::f32::consts::PI * 100.0).abs() < 12.0);
    }

    #[test]
    fn a_trail_fed_in_pieces_lays_the_dabs_of_the_whole_stroke() {
        let mut x = 11u64;
        let mut next = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 40) as f32 / (1u64 << 24) as f32
        };
        for case in 0..40 {
            let b = Brush { radius: 2.0 + 30.0 * next(), spacing: 0.05 + 0.5 * next(), ..brush(1.0, 1.0) };
            let n = 2 + (next() * 30.0) as usize;
            let points: Vec<StrokePoint> = (0..n)
                .map(|_| StrokePoint { x: 400.0 * next(), y: 300.0 * next(), pressure: 0.2 + 0.8 * next() })
                .collect();
            let whole = Stroke { brush: b.clone(), points: points.clone(), mirror: None, pieces: Vec::new() };
            let want = whole.dabs().unwrap();
            let mut trail = DabTrail::new(&b);
            let mut got = Vec::new();
            let mut at = 0;
            while at < n {
                let k = (1 + (next() * 5.0) as usize).min(n - at);
                trail.extend(&points[at..at + k], &mut got).unwrap();
                at += k;
            }
            got.extend(trail.finish());
            assert_eq!(got, want, "case {case}");
            assert_eq!(trail.dab_count() + usize::from(trail.finish().is_some()), want.len());
        }
    }

    #[test]
    fn pieces_must_increase_within_the_points() {
        let mut s = Stroke::new(brush(5.0, 0.25), &[[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]);
        s.pieces = vec![1, 2];
        s.validate().unwrap();
        s.pieces = vec![1, 3];
        s.validate().unwrap();
        for bad in [vec![0], vec![2, 1], vec![1, 1], vec![4], vec![3, 3]] {
            s.pieces = bad.clone();
            assert!(s.validate().unwrap_err().to_string().contains("pieces["), "{bad:?}");
        }
    }

    #[test]
    fn points_parse_with_optional_pressure() {
        let p: Vec<StrokePoint> = serde_json::from_str("[[1, 2], [3, 4, 0.5]]").unwrap();
        assert_eq!(p[0].pressure, 1.0);
        assert_eq!(p[1].pressure, 0.5);
        assert!(serde_json::from_str::<StrokePoint>("[1]").is_err());
        assert!(serde_json::from_str::<StrokePoint>("[1, 2, 3, 4]").is_err());
    }
}
