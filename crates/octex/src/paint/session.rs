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

use super::apply::{apply_stroke_with, Scratch, Settings, StrokeReport};
use super::camera::Camera;
use super::raster::ProjectedSurface;
use super::stroke::Stroke;
use super::undo::{Journal, DEFAULT_UNDO_BUDGET_BYTES};
use crate::error::Result;
use crate::geom::Aabb;
use crate::surface::Surface;
use crate::tree::Octex;

/// How many changes [`Session::changes_since`] remembers.
const CHANGE_LOG_LEN: usize = 1024;

/// An octex being painted: the tree, its surface, the undo journal, and the caches a
/// sequence of strokes shares (the surface projected by the last camera).
///
/// Every change (stroke, undo, redo, replace) bumps [`Session::generation`] and logs the
/// model-space region it touched, so a viewer that uploaded the tree at generation `g` asks
/// [`Session::changes_since`]`(g)` for the box to refresh instead of re-uploading everything.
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
}

impl Session {
    /// A session on `octex`, painted over `surface` (the mesh it was made for).
    pub fn new(octex: Octex, surface: Surface) -> Session {
        Session::with_undo_budget(octex, surface, DEFAULT_UNDO_BUDGET_BYTES)
    }

    /// [`Session::new`] with an undo memory budget in bytes.
    pub fn with_undo_budget(octex: Octex, surface: Surface, budget_bytes: usize) -> Session {
        Session {
            octex,
            surface,
            journal: Journal::new(budget_bytes),
            projected: None,
            scratch: Scratch::default(),
            spare: None,
            generation: 0,
            changes: VecDeque::new(),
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

    /// Replaces the tree (e.g. a file reloaded); forgets undo history.
    pub fn replace_octex(&mut self, octex: Octex) {
        self.octex = octex;
        self.journal.clear();
        self.spare = None;
        self.bump(Aabb { min: glam::Vec3::splat(f32::NEG_INFINITY), max: glam::Vec3::splat(f32::INFINITY) });
    }

    /// Projects the surface for `camera` now, if it is not the camera of the last stroke or
    /// view: idle-time work (a viewer calls it when the user stops orbiting), so the next
    /// stroke from that view does not pay for it (about 30 ns a triangle).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`](crate::Error::InvalidParameter) for an invalid camera.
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
    /// records it for undo (see [`apply_stroke`](super::apply_stroke)). A stroke that paints no pixel records nothing.
    ///
    /// # Errors
    /// As [`apply_stroke`](super::apply_stroke); the tree is unchanged after an error.
    pub fn apply_stroke(&mut self, camera: &Camera, stroke: &Stroke, settings: &Settings) -> Result<StrokeReport> {
        self.prepare_view(camera)?;
        let before = match self.spare.take() {
            // Copied only if a snapshot of it is still being saved.
            Some((g, t)) if g == self.generation => Arc::try_unwrap(t).unwrap_or_else(|t| (*t).clone()),
            _ => self.octex.clone(),
        };
        let projected = self.projected.as_ref().expect("projected surface set above");
        match apply_stroke_with(&mut self.octex, &self.surface, projected, stroke, settings, &mut self.scratch) {
            Ok(report) => {
                if report.pixels_painted == 0 && self.octex == before {
                    self.spare = Some((self.generation, Arc::new(before)));
                    return Ok(report);
                }
                self.journal.record(before, report.dirty);
                self.bump(report.dirty);
                Ok(report)
            }
            Err(e) => {
                self.octex = before;
                Err(e)
            }
        }
    }

    /// Undoes the last stroke; returns the region that changed, `None` when there was none.
    pub fn undo(&mut self) -> Option<Aabb> {
        let d = self.journal.undo(&mut self.octex)?;
        self.bump(d);
        Some(d)
    }

    /// Redoes the last undone stroke; returns the region that changed, `None` when there was
    /// none.
    pub fn redo(&mut self) -> Option<Aabb> {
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
    /// (after the viewer got its update), so the next stroke does not pay for it.
    pub fn prepare(&mut self) {
        if !matches!(self.spare, Some((g, _)) if g == self.generation) {
            self.spare = Some((self.generation, Arc::new(self.octex.clone())));
        }
    }

    /// The tree as it is now, as a shared immutable copy: the one [`Session::prepare`] takes
    /// (taking it now if it is not current), so that a save can serialize it on another
    /// thread while painting goes on, without a second copy.
    pub fn snapshot(&mut self) -> Arc<Octex> {
        self.prepare();
        match &self.spare {
            Some((_, t)) => Arc::clone(t),
            None => Arc::new(self.octex.clone()),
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
