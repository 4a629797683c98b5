//! The memory budget (issue 10): loading, a stroke's per-pixel buffers and the nodes it
//! creates, and a bake's tree and work list stay within `octex::memory::max_memory()`, or
//! fail with `Error::OutOfMemory` naming what they needed, before allocating it.
//!
//! The budget is process-wide: these tests take a lock so that each sets it alone (this file
//! is its own test binary; no other test shares the setting).

use std::sync::{Arc, Mutex, MutexGuard};

use glam::{Vec2, Vec3};
use octex::bake::{bake_with_report, BakeOptions};
use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
use octex::{memory, mesh, ChannelDesc, Error, Material, Octex, Surface, Texture2D};

static BUDGET: Mutex<()> = Mutex::new(());

/// Holds the lock and sets the budget; the default comes back when dropped.
struct Budget(#[allow(dead_code)] MutexGuard<'static, ()>);

impl Budget {
    fn set(bytes: u64) -> Budget {
        let g = BUDGET.lock().unwrap_or_else(|e| e.into_inner());
        memory::set_max_memory(bytes);
        Budget(g)
    }
}

impl Drop for Budget {
    fn drop(&mut self) {
        memory::set_max_memory(memory::DEFAULT_MAX_MEMORY);
    }
}

fn sphere() -> (mesh::Mesh, Surface, Octex) {
    let m = mesh::builtin("sphere").unwrap();
    let s = Surface::new(&m);
    let t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    (m, s, t)
}

/// A soft brush over the whole view: its gradient refines every cell it reaches.
fn soft_full_view(side: u32) -> (Camera, Stroke) {
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, side, side);
    let brush =
        Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: side as f32, hardness: 0.0, ..Brush::default() };
    (cam, Stroke::new(brush, &[[side as f32 / 2.0, side as f32 / 2.0]]))
}

fn out_of_memory(e: &Error) -> (u64, u64) {
    match e {
        Error::OutOfMemory { needed, budget: Some(b), .. } => (*needed, *b),
        other => panic!("expected OutOfMemory, got {other}"),
    }
}

#[test]
fn a_stroke_whose_buffers_pass_the_budget_is_refused_before_painting() {
    let (_, s, t) = sphere();
    let (cam, stroke) = soft_full_view(512);
    let mut ses = Session::with_undo_budget(t.clone(), s, 0);
    // 512 x 512 pixels of buffers (about 19 MiB) cannot fit in 4 MiB.
    let _b = Budget::set(4 << 20);
    let e = ses.apply_stroke(&cam, &stroke, &Settings::default()).unwrap_err();
    let (needed, budget) = out_of_memory(&e);
    assert_eq!(budget, 4 << 20);
    assert!(needed >= 512 * 512 * octex::paint::PAINT_BYTES_PER_PIXEL, "{e}");
    let msg = e.to_string();
    assert!(msg.contains("per-pixel buffers of") && msg.contains("over the memory budget of 4 MiB"), "{msg}");
    assert!(*ses.octex() == t, "the tree is unchanged");
    // Within the default budget the same stroke paints.
    memory::set_max_memory(memory::DEFAULT_MAX_MEMORY);
    let r = ses.apply_stroke(&cam, &stroke, &Settings::default()).unwrap();
    assert!(r.pixels_painted > 100_000, "{r:?}");
}

#[test]
fn a_stroke_creating_more_nodes_than_the_budget_holds_fails_and_the_tree_is_restored() {
    let (_, s, t) = sphere();
    let (cam, stroke) = soft_full_view(256);
    // The oracle: what the stroke creates with no budget to speak of.
    let mut free = Session::with_undo_budget(t.clone(), s.clone(), 0);
    let _b = Budget::set(u64::MAX);
    let grown = free.apply_stroke(&cam, &stroke, &Settings::default()).unwrap().nodes_added;
    assert!(grown > 20_000, "a soft stroke refines: {grown} nodes");
    // Room for the tree and the buffers, and 256 KiB more: a few thousand nodes (each is
    // counted for at least 2 x 23 bytes), fewer than the stroke creates.
    let buffers = 256 * 256 * octex::paint::PAINT_BYTES_PER_PIXEL;
    let tree = t.memory().total() as u64;
    assert!(grown as u64 * 46 > 256 << 10);
    let mut ses = Session::with_undo_budget(t.clone(), s, 0);
    memory::set_max_memory(tree + buffers + (256 << 10));
    let e = ses.apply_stroke(&cam, &stroke, &Settings::default()).unwrap_err();
    let (needed, budget) = out_of_memory(&e);
    assert!(needed > budget, "{e}");
    assert!(e.to_string().contains("new nodes"), "{e}");
    assert!(*ses.octex() == t, "the tree is put back as it was");
    assert_eq!(ses.octex().limits(), t.limits(), "the node limit is put back too");
    ses.octex().validate().unwrap();
}

#[test]
fn loading_a_tree_over_the_budget_is_refused() {
    let _b = Budget::set(memory::DEFAULT_MAX_MEMORY);
    let (_, s, t) = sphere();
    let (cam, stroke) = soft_full_view(128);
    let mut ses = Session::with_undo_budget(t, s, 0);
    ses.apply_stroke(&cam, &stroke, &Settings::default()).unwrap();
    let t = ses.octex().clone();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.otx");
    octex::io::save(&t, &p).unwrap();
    memory::set_max_memory(64 << 10);
    let e = octex::io::load(&p).unwrap_err();
    let (needed, budget) = out_of_memory(&e);
    assert_eq!(budget, 64 << 10);
    assert!(needed > budget, "{e}");
    assert!(e.to_string().contains("a.otx: the tree ("), "{e}");
    memory::set_max_memory(u64::MAX);
    let back = octex::io::load(&p).unwrap();
    assert_eq!(octex::io::to_bytes(&back).unwrap(), octex::io::to_bytes(&t).unwrap());
}

#[test]
fn a_bake_stops_refining_at_the_memory_budget() {
    // A varied texture wrapped 1e5 times over one triangle: refines to the node limit
    // (40 M nodes and a work list of gigabytes) unless the budget stops it.
    let mut px = Vec::new();
    for i in 0..16u8 {
        px.extend_from_slice(&[i.wrapping_mul(37), i.wrapping_mul(91), i.wrapping_mul(13), 255]);
    }
    let tex = Texture2D::from_rgba8(4, 4, px).unwrap();
    let mut m = octex::Mesh {
        name: "wrapped".into(),
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
        uvs: Some(vec![Vec2::ZERO, Vec2::new(1e5, 0.0), Vec2::new(0.0, 1e5)]),
        triangles: vec![[0, 1, 2]],
        materials: vec![Material { texture: Some(Arc::new(tex)), ..Material::default() }],
        triangle_materials: vec![0],
        ..Default::default()
    };
    m.compute_normals();
    let budget = 8u64 << 20;
    let _b = Budget::set(budget);
    let (t, report) = bake_with_report(&m, &BakeOptions::default()).unwrap();
    assert!(report.memory_limited && report.limit_hit, "{report:?}");
    assert!((t.memory().total() as u64) < budget, "{} bytes of tree", t.memory().total());
    assert!(t.node_count() > 10_000, "it refined up to the budget: {} nodes", t.node_count());
    t.validate().unwrap();
    // With a budget four times larger, it goes further (and still stops).
    memory::set_max_memory(4 * budget);
    let (t4, report4) = bake_with_report(&m, &BakeOptions::default()).unwrap();
    assert!(report4.memory_limited, "{report4:?}");
    assert!(t4.node_count() > 2 * t.node_count(), "{} vs {}", t4.node_count(), t.node_count());
    assert!((t4.memory().total() as u64) < 4 * budget);
}
