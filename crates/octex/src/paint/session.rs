//! [`Session`]: the paint engine's facade for the CLI, the studio and the bindings.
//!
//! ```
//! use glam::Vec3;
//! use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
//! use octex::{mesh, ChannelDesc, Octex, Surface};
//!
//! let m = mesh::builtin("sphere").unwrap();
//! let surface = Surface::new(&m);
//! let tex = Octex::new(&surface, vec![ChannelDesc::color("diffuse", [1.0, 1.0, 1.0])]).unwrap();
//! let mut session = Session::new(tex, surface);
//! let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 256, 256);
//! let brush = Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: 8.0, ..Brush::default() };
//! let g0 = session.generation();
//! let report = session.apply_stroke(&cam, &Stroke::new(brush, &[[128.0, 128.0]]), &Settings::default()).unwrap();
//! assert!(report.nodes_added > 0);
//! assert!(!session.changes_since(g0).unwrap().is_empty()); // the region to re-upload
//! session.undo();
//! assert_eq!(session.octex().node_count(), 1);
//! session.redo();
//! ```

use std::collections::VecDeque;
use std::sync::Arc;
use std::thread::JoinHandle;

use super::apply::{apply_stroke_with, paint_target, Scratch, Settings, StrokeReport, MAX_PAINT_PIXELS};
use super::brush::Brush;
use super::camera::Camera;
use super::live::{LiveStroke, Mirror};
use super::raster::ProjectedSurface;
use super::stroke::stroke_work;
use super::stroke::{Stroke, StrokePoint};
use super::undo::{Journal, DEFAULT_UNDO_BUDGET_BYTES};
use crate::error::{Error, Result};
use crate::geom::Aabb;
use crate::surface::Surface;
use crate::tree::{CompactPolicy, Octex};

/// How many changes [`Session::changes_since`] remembers.
const CHANGE_LOG_LEN: usize = 1024;

/// The region every viewer must refresh when a stroke was interrupted part-way (a panic):
/// what it had changed is not known.
const EVERYWHERE: Aabb = Aabb { min: glam::Vec3::splat(f32::NEG_INFINITY), max: glam::Vec3::splat(f32::INFINITY) };

/// A stroke being applied: the tree before it (restored if it fails, is cancelled or was
/// interrupted by a panic) and, for a live stroke, its state between pieces.
#[derive(Debug)]
struct Open {
    before: Arc<Octex>,
    live: Option<LiveStroke>,
    report: StrokeReport,
    generation: u64,
    /// A piece (or a one-shot stroke) is being painted: set while the tree is being edited.
    busy: bool,
}

/// An octex being painted: the tree, its surface, the undo journal, and the caches a
/// sequence of strokes shares (the surface projected by the last camera).
///
/// Every change (stroke, undo, redo, replace) bumps [`Session::generation`] and logs the
/// model-space region it touched, so a viewer that uploaded the tree at generation `g` asks
/// [`Session::changes_since`]`(g)` for the box to refresh instead of re-uploading everything.
///
/// After a stroke, when the slots allocated and freed since the last compaction reach a
/// share of the tree ([`Session::compaction`]), the session renumbers the tree's slots in
/// breadth-first order ([`Octex::compact`]) so that strokes stay fast in long sessions; that
/// change is logged as everywhere (node ids change, lookups do not). By default it compacts
/// inside the stroke call; with [`Session::set_background_compaction`] it compacts a shared
/// copy of the tree on a thread of its own instead, and [`Session::poll_compaction`] (the
/// caller's idle time) puts the result in place if nothing changed since.
#[derive(Debug)]
pub struct Session {
    octex: Octex,
    surface: Surface,
    journal: Journal,
    projected: Option<ProjectedSurface>,
    scratch: Scratch,
    /// A copy of `octex` taken in idle time, with the generation it equals; shared with
    /// whoever holds a [`Session::snapshot`] (a save in progress).
    spare: Option<(u64, Arc<Octex>)>,
    generation: u64,
    changes: VecDeque<(u64, Aabb)>,
    open: Option<Open>,
    /// The surface projected for the last mirrored camera.
    mirror_projected: Option<ProjectedSurface>,
    /// When the tree's layout is compacted after a stroke (`None`: never).
    compaction: Option<CompactPolicy>,
    /// Compactions done so far.
    compactions: u64,
    /// Whether a due compaction runs on a thread of its own ([`Session::poll_compaction`]).
    background: bool,
    /// The compaction running in the background: the generation of the tree it compacts,
    /// and the thread giving it back.
    job: Option<(u64, JoinHandle<Octex>)>,
}

impl Session {
    /// A session on `octex`, painted over `surface` (the mesh it was made for).
    pub fn new(octex: Octex, surface: Surface) -> Session {
        Session::with_undo_budget(octex, surface, DEFAULT_UNDO_BUDGET_BYTES)
    }

    /// [`Session::new`] with an undo memory budget in bytes.
    pub fn with_undo_budget(mut octex: Octex, surface: Surface, budget_bytes: usize) -> Session {
        // A tree read from a file does not store how much surface each normal-tagged sample
        // stands for: work it out from the surface, so filtered samples weigh them by it.
        octex.update_sample_areas(&surface);
        Session {
            octex,
            surface,
            journal: Journal::new(budget_bytes),
            projected: None,
            scratch: Scratch::default(),
            spare: None,
            generation: 0,
            changes: VecDeque::new(),
            open: None,
            mirror_projected: None,
            compaction: Some(CompactPolicy::default()),
            compactions: 0,
            background: false,
            job: None,
        }
    }

    /// The tree.
    pub fn octex(&self) -> &Octex {
        &self.octex
    }

    /// The surface painted on.
    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    /// The journal (for its sizes).
    pub fn journal(&self) -> &Journal {
        &self.journal
    }

    /// Gives the tree back, ending the session.
    pub fn into_octex(self) -> Octex {
        self.octex
    }

    /// Replaces the tree (e.g. a file reloaded); forgets undo history and any stroke being
    /// painted.
    pub fn replace_octex(&mut self, mut octex: Octex) {
        octex.update_sample_areas(&self.surface);
        self.open = None;
        self.octex = octex;
        self.journal.clear();
        self.spare = None;
        self.job = None;
        self.bump(Aabb { min: glam::Vec3::splat(f32::NEG_INFINITY), max: glam::Vec3::splat(f32::INFINITY) });
    }

    /// Projects the surface for `camera` now, if it is not the camera of the last stroke or
    /// view: idle-time work (a viewer calls it when the user stops orbiting), so the next
    /// stroke from that view does not pay for it (about 30 ns a triangle).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an invalid camera.
    pub fn prepare_view(&mut self, camera: &Camera) -> Result<()> {
        camera.validate()?;
        if self.projected.as_ref().map(|p| p.camera()) != Some(camera) {
            self.projected = Some(ProjectedSurface::new(&self.surface, camera));
        }
        Ok(())
    }

    /// The camera the surface is projected for now (that of the last stroke or view).
    pub fn projected_camera(&self) -> Option<&Camera> {
        self.projected.as_ref().map(|p| p.camera())
    }

    /// Applies one stroke seen through `camera`, with `settings`, and
    /// records it for undo (see [`apply_stroke`](super::apply_stroke)). A stroke that paints
    /// no pixel records nothing. A stroke with a [`Stroke::mirror`] is painted mirrored too,
    /// and one with [`Stroke::pieces`] is painted in those pieces, as it was live
    /// ([`Session::begin_stroke`]); both are one undo step.
    ///
    /// # Errors
    /// As [`apply_stroke`](super::apply_stroke), and when a live stroke is being painted; the
    /// tree is unchanged after an error.
    pub fn apply_stroke(&mut self, camera: &Camera, stroke: &Stroke, settings: &Settings) -> Result<StrokeReport> {
        self.check_no_open_stroke()?;
        if stroke.mirror.is_some() || !stroke.pieces.is_empty() {
            stroke.validate()?;
            // The work budget of the whole stroke (both images when mirrored), before any
            // piece is painted (the pieces check it again as they go).
            let work = stroke_work(&stroke.dabs()?, stroke.points.len(), camera.width, camera.height, 0)?;
            if stroke.mirror.is_some() {
                stroke_work(&[], 0, 0, 0, work.saturating_mul(2))?;
            }
            self.begin_stroke(camera, &stroke.brush, stroke.mirror, settings)?;
            let mut at = 0;
            for &k in &stroke.pieces {
                self.extend_stroke(&stroke.points[at..k as usize])?;
                at = k as usize;
            }
            return self.end_stroke(&stroke.points[at..]);
        }
        self.prepare_view(camera)?;
        let before = self.take_before();
        self.open =
            Some(Open { before, live: None, report: StrokeReport::default(), generation: self.generation, busy: true });
        let projected = self.projected.as_ref().expect("projected surface set above");
        let r = apply_stroke_with(&mut self.octex, &self.surface, projected, stroke, settings, &mut self.scratch);
        let open = self.open.take().expect("the stroke is open");
        match r {
            Ok(report) => {
                if report.pixels_painted == 0 && self.octex == *open.before {
                    self.spare = Some((self.generation, open.before));
                    return Ok(report);
                }
                self.journal.record(owned(open.before), &self.octex, report.dirty);
                self.bump(report.dirty);
                self.compact_if_due();
                Ok(report)
            }
            Err(e) => {
                self.octex = owned(open.before);
                Err(e)
            }
        }
    }

    /// Starts a live stroke of `brush` seen through `camera` (and mirrored by `mirror`):
    /// its points then arrive in pieces ([`Session::extend_stroke`]), each painted at once,
    /// until [`Session::end_stroke`] (or [`Session::cancel_stroke`]). Each piece composites
    /// only the increase of coverage it brings, so the finished stroke is the whole stroke
    /// up to the rounding of the samples (see [`live`](super::live)), and one undo step;
    /// [`Stroke::pieces`] records the pieces for an exact replay.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for an invalid camera, brush or settings, an unknown
    /// channel or a colour that does not fit it, or when a stroke is already open.
    pub fn begin_stroke(
        &mut self,
        camera: &Camera,
        brush: &Brush,
        mirror: Option<Mirror>,
        settings: &Settings,
    ) -> Result<()> {
        self.check_no_open_stroke()?;
        brush.validate()?;
        settings.validate()?;
        camera.validate()?;
        if camera.width as usize * camera.height as usize > MAX_PAINT_PIXELS {
            return Err(Error::InvalidParameter(format!(
                "camera: at most {MAX_PAINT_PIXELS} pixels may be painted through"
            )));
        }
        paint_target(&self.octex, brush)?;
        self.prepare_view(camera)?;
        let projected = self.projected.take().expect("projected surface set above");
        let mirrored = mirror.map(|m| {
            let cam = m.camera(camera, m.offset(&self.surface.bounds()));
            let p = match self.mirror_projected.take() {
                Some(p) if *p.camera() == cam => p,
                _ => ProjectedSurface::new(&self.surface, &cam),
            };
            (m, p)
        });
        let live = LiveStroke::new(projected, mirrored, brush.clone(), *settings);
        let before = self.take_before();
        self.open = Some(Open {
            before,
            live: Some(live),
            report: StrokeReport::default(),
            generation: self.generation,
            busy: false,
        });
        Ok(())
    }

    /// Paints the next piece of the live stroke: the dabs `points` add to it. Returns what
    /// this piece did (its [`StrokeReport::dirty`] is the region to refresh).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] when no live stroke is open or a point is invalid,
    /// [`Error::Limits`] past the dab limit; the stroke is cancelled then (the tree is as it
    /// was before the stroke).
    pub fn extend_stroke(&mut self, points: &[StrokePoint]) -> Result<StrokeReport> {
        self.piece(points, false)
    }

    /// Paints the last piece of the live stroke (`points`, possibly none, and the closing dab)
    /// and records the stroke as one undo step, unless it painted nothing. Returns what the
    /// whole stroke did.
    ///
    /// # Errors
    /// As [`Session::extend_stroke`].
    pub fn end_stroke(&mut self, points: &[StrokePoint]) -> Result<StrokeReport> {
        self.piece(points, true)?;
        let open = self.open.take().expect("the stroke is open");
        self.restore_projections(open.live);
        let report = open.report;
        if report.pixels_painted == 0 && self.octex == *open.before {
            self.spare = Some((self.generation, open.before));
            return Ok(report);
        }
        self.journal.record(owned(open.before), &self.octex, report.dirty);
        if self.generation == open.generation {
            // Only the settings changed: still a change.
            self.bump(report.dirty);
        }
        self.compact_if_due();
        Ok(report)
    }

    /// Abandons the stroke being painted and puts the tree back as it was before it: a live
    /// stroke the user cancelled, or any stroke interrupted by a panic (call it after
    /// catching one, so that nothing half-painted is kept or saved). Returns the region that
    /// changed (everything, after an interruption), or `None` when no stroke was open.
    pub fn cancel_stroke(&mut self) -> Option<Aabb> {
        let open = self.open.take()?;
        let dirty = if open.busy { EVERYWHERE } else { open.report.dirty };
        self.restore_projections(open.live);
        self.octex = owned(open.before);
        if open.busy || self.generation != open.generation {
            self.bump(dirty);
        }
        Some(dirty)
    }

    /// The live stroke being painted, if any.
    pub fn live_stroke(&self) -> Option<&LiveStroke> {
        self.open.as_ref().and_then(|o| o.live.as_ref())
    }

    fn piece(&mut self, points: &[StrokePoint], finish: bool) -> Result<StrokeReport> {
        let Some(open) = self.open.as_mut() else {
            return Err(Error::InvalidParameter("stroke: no live stroke is being painted".into()));
        };
        let Some(live) = open.live.as_mut() else {
            return Err(Error::InvalidParameter("stroke: no live stroke is being painted".into()));
        };
        open.busy = true;
        let r = live.extend(&mut self.octex, &self.surface, points, finish, &mut self.scratch);
        open.busy = false;
        match r {
            Ok(report) => {
                open.report.absorb(report.clone());
                if !report.dirty.is_empty() {
                    self.bump(report.dirty);
                }
                Ok(report)
            }
            Err(e) => {
                // A failed piece may have left part of its edit: give the whole stroke back.
                self.cancel_stroke();
                Err(e)
            }
        }
    }

    fn check_no_open_stroke(&self) -> Result<()> {
        match &self.open {
            Some(_) => {
                Err(Error::InvalidParameter("stroke: another stroke is being painted (end or cancel it first)".into()))
            }
            None => Ok(()),
        }
    }

    fn restore_projections(&mut self, live: Option<LiveStroke>) {
        if let Some(live) = live {
            let (p, m) = live.into_projected();
            self.projected = Some(p);
            if m.is_some() {
                self.mirror_projected = m;
            }
        }
    }

    /// The copy of the tree an undo step needs: the idle-time one if it is current.
    fn take_before(&mut self) -> Arc<Octex> {
        match self.spare.take() {
            Some((g, t)) if g == self.generation => t,
            _ => Arc::new(self.octex.clone()),
        }
    }

    /// Ends a live stroke left open (undo, redo and replacing the tree act on whole strokes).
    fn settle(&mut self) {
        match &self.open {
            Some(o) if o.live.is_some() && !o.busy => {
                let _ = self.end_stroke(&[]);
            }
            Some(_) => {
                self.cancel_stroke();
            }
            None => {}
        }
    }

    /// Undoes the last stroke (ending a live stroke first); returns the region that changed,
    /// `None` when there was none.
    pub fn undo(&mut self) -> Option<Aabb> {
        self.settle();
        let d = self.journal.undo(&mut self.octex)?;
        self.bump(d);
        Some(d)
    }

    /// Redoes the last undone stroke (ending a live stroke first); returns the region that
    /// changed, `None` when there was none.
    pub fn redo(&mut self) -> Option<Aabb> {
        self.settle();
        let d = self.journal.redo(&mut self.octex)?;
        self.bump(d);
        Some(d)
    }

    /// True when [`Session::undo`] would do something.
    pub fn can_undo(&self) -> bool {
        self.journal.undo_len() > 0
    }

    /// True when [`Session::redo`] would do something.
    pub fn can_redo(&self) -> bool {
        self.journal.redo_len() > 0
    }

    /// Takes the copy of the tree that the next stroke's undo step needs now, in idle time
    /// (after the viewer got its update). The copy is copy-on-write (one pointer per chunk of
    /// 64 pages of 1,024 slots), so this saves the next stroke only microseconds; it is the copy a
    /// [`Session::snapshot`] shares.
    pub fn prepare(&mut self) {
        if self.open.is_some() {
            return;
        }
        if !matches!(self.spare, Some((g, _)) if g == self.generation) {
            self.spare = Some((self.generation, Arc::new(self.octex.clone())));
        }
    }

    /// The tree as it is now, as a shared immutable copy: the one [`Session::prepare`] takes
    /// (taking it now if it is not current), so that a save can serialize it on another
    /// thread while painting goes on, without a second copy. While a stroke is being painted,
    /// the tree as it was before it: a save never holds half a stroke.
    pub fn snapshot(&mut self) -> Arc<Octex> {
        if let Some(o) = &self.open {
            return Arc::clone(&o.before);
        }
        self.prepare();
        match &self.spare {
            Some((_, t)) => Arc::clone(t),
            None => Arc::new(self.octex.clone()),
        }
    }

    /// When the session compacts its tree's layout ([`Octex::compact`]) after a stroke;
    /// `None` never. By default [`CompactPolicy::default`]: a tree grown by painting
    /// scatters each stroke's nodes over many pages, which makes strokes slower the longer
    /// a session goes on (README, "Painting at scale").
    pub fn compaction(&self) -> Option<CompactPolicy> {
        self.compaction
    }

    /// Sets when the session compacts its tree (see [`Session::compaction`]).
    pub fn set_compaction(&mut self, policy: Option<CompactPolicy>) {
        self.compaction = policy;
    }

    /// Compactions done so far (by the policy and by [`Session::compact`]).
    pub fn compactions(&self) -> u64 {
        self.compactions
    }

    /// Compacts the tree's layout now ([`Octex::compact`]), as part of the last undo step:
    /// undo gives back the tree before that step exactly (in its old layout), redo the
    /// compacted one. Every lookup is as before, but node ids change: the change is logged
    /// as everywhere, so viewers that mirror slots re-read the tree, and so are undoing and
    /// redoing the step beside it. Does nothing while a stroke is being painted (returns
    /// false).
    pub fn compact(&mut self) -> bool {
        if self.open.is_some() {
            return false;
        }
        // A compaction running in the background is of this tree or an older one: not needed.
        self.job = None;
        self.octex.compact();
        self.record_compaction();
        true
    }

    /// Records the tree just compacted (lookups equal, slots renumbered) as part of the last
    /// undo step, logged as everywhere.
    fn record_compaction(&mut self) {
        self.journal.rebase(&self.octex, EVERYWHERE);
        self.spare = None;
        self.compactions += 1;
        self.bump(EVERYWHERE);
    }

    /// Compacts after a stroke when the policy says the layout has scattered enough: now, or
    /// on a thread of its own ([`Session::set_background_compaction`]).
    fn compact_if_due(&mut self) {
        if !self.compaction.is_some_and(|p| p.due(&self.octex)) {
            return;
        }
        if self.background {
            self.start_compaction();
        } else {
            self.compact();
        }
    }

    /// Starts compacting a copy of the tree (pages shared, copied on write) on a thread of
    /// its own, unless one is running (a finished one is left for
    /// [`Session::poll_compaction`]). If the thread cannot be made, nothing is compacted.
    fn start_compaction(&mut self) {
        if self.job.is_some() || self.open.is_some() {
            return;
        }
        let mut t = self.octex.clone();
        let spawned = std::thread::Builder::new().name("octex-compact".into()).spawn(move || {
            // A pool of its own: on the global one its page tasks would queue ahead of the
            // strokes' (rayon's workers take their own queue's tasks first).
            match rayon::ThreadPoolBuilder::new().thread_name(|i| format!("octex-compact-{i}")).build() {
                Ok(pool) => pool.install(|| t.compact()),
                Err(_) => t.compact(),
            }
            t
        });
        if let Ok(handle) = spawned {
            self.job = Some((self.generation, handle));
        }
    }

    /// Whether [`Session::compaction`] runs on a thread of its own (`false` by default:
    /// compacting inside the stroke call that makes it due, which keeps a script's session
    /// the same from run to run).
    pub fn background_compaction(&self) -> bool {
        self.background
    }

    /// Sets whether a due compaction runs on a thread of its own, on a copy-on-write copy of
    /// the tree, so that the stroke call that makes it due returns without it: then call
    /// [`Session::poll_compaction`] in idle time to put the result in place (nothing else
    /// does). Turning it off drops a compaction running (its thread ends on its own).
    pub fn set_background_compaction(&mut self, on: bool) {
        self.background = on;
        if !on {
            self.job = None;
        }
    }

    /// True while a background compaction is running or finished and not yet put in place
    /// or dropped by [`Session::poll_compaction`].
    pub fn compaction_pending(&self) -> bool {
        self.job.is_some()
    }

    /// Idle-time work for a background compaction ([`Session::set_background_compaction`]):
    /// when the compaction has finished and the tree has not changed since it began (no
    /// stroke, undo, redo or replace: the same [`Session::generation`]), puts the compacted
    /// tree in place exactly as [`Session::compact`] does (part of the last undo step, logged
    /// as everywhere) and returns true. A result overtaken by a change is dropped, and a new
    /// compaction starts if the policy still says so. Returns false, changing nothing, while
    /// the compaction runs or a stroke is open.
    pub fn poll_compaction(&mut self) -> bool {
        match &self.job {
            Some((_, h)) if h.is_finished() => self.finish_compaction(),
            _ => false,
        }
    }

    /// [`Session::poll_compaction`], but waiting for a running compaction to finish first
    /// (unless a stroke is open).
    pub fn wait_compaction(&mut self) -> bool {
        self.finish_compaction()
    }

    fn finish_compaction(&mut self) -> bool {
        if self.open.is_some() {
            return false;
        }
        let Some((g, handle)) = self.job.take() else {
            return false;
        };
        match handle.join() {
            Ok(t) if g == self.generation => {
                self.octex = t;
                self.record_compaction();
                true
            }
            // Overtaken by a change (or the thread panicked): try again if still due.
            _ => {
                if self.background && self.compaction.is_some_and(|p| p.due(&self.octex)) {
                    self.start_compaction();
                }
                false
            }
        }
    }

    /// A counter bumped by every change.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The model-space region changed since generation `g` ([`Aabb::EMPTY`] when nothing
    /// changed), or `None` when `g` is too old to know (re-upload everything then).
    pub fn changes_since(&self, g: u64) -> Option<Aabb> {
        if g >= self.generation {
            return Some(Aabb::EMPTY);
        }
        match self.changes.front() {
            Some(&(first, _)) if first <= g + 1 => {}
            _ => return None,
        }
        Some(self.changes.iter().filter(|(gen, _)| *gen > g).fold(Aabb::EMPTY, |a, (_, b)| a.union(b)))
    }

    fn bump(&mut self, dirty: Aabb) {
        self.generation += 1;
        self.changes.push_back((self.generation, dirty));
        while self.changes.len() > CHANGE_LOG_LEN {
            self.changes.pop_front();
        }
    }
}

/// The tree out of its shared copy (copied only if a save still holds it).
fn owned(t: Arc<Octex>) -> Octex {
    Arc::try_unwrap(t).unwrap_or_else(|t| (*t).clone())
}
