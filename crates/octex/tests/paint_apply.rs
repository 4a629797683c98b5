//! Applying strokes: the paper's red dot, thin surfaces, visibility, erase, limits.

mod paint_common;

use glam::Vec3;
use octex::paint::{Camera, DepthBuffer, ProjectedSurface, ScreenRect, Settings};
use paint_common::*;

fn front_camera() -> Camera {
    Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 512, 512)
}

#[test]
fn red_dot_creates_nodes_only_under_the_dot_down_to_about_a_pixel() {
    let (_m, s, mut tex) = white("sphere");
    let cam = front_camera();
    let (cx, cy, r) = (256.0f32, 256.0f32, 12.0f32);
    let rep = paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], r), &[[cx, cy]]);
    assert!(rep.nodes_added > 0 && tex.node_count() > 1);
    assert!(!rep.limit_hit);
    let m = cam.screen_from_model();
    let mut boundary_leaves = 0;
    for (n, cell) in nodes(&tex) {
        if n == octex::Octex::ROOT {
            continue;
        }
        // Each node's cell must reach the dot on screen: its centre projects within the dot's
        // radius plus the cell's own projected size.
        let c = Camera::project_with(&m, cell.center()).unwrap();
        let size_px = cell.extent().x * cam.focal_px() / cam.view_depth(cell.center());
        let d = ((c.x - cx).powi(2) + (c.y - cy).powi(2)).sqrt();
        assert!(d <= r + size_px + 1.0, "node {n:?} at {d} px from the dot (cell {size_px} px)");
        if tex.is_leaf(n) && (d - r).abs() < 1.0 {
            boundary_leaves += 1;
            assert!((0.25..=1.5).contains(&size_px), "leaf on the dot's edge is {size_px} px");
        }
    }
    assert!(boundary_leaves > 20, "{boundary_leaves}");
    // The colour: red well inside the dot, white well outside, looked up where the camera
    // sees the surface.
    let proj = ProjectedSurface::new(&s, &cam);
    let depth = DepthBuffer::rasterize(&proj, ScreenRect::full(&cam));
    let (mut inside, mut outside) = (0, 0);
    for y in (200..312).step_by(3) {
        for x in (200..312).step_by(3) {
            let Some(p) = depth.unproject(&proj, x, y) else {
                continue;
            };
            let n = p.normalize();
            let d = ((x as f32 + 0.5 - cx).powi(2) + (y as f32 + 0.5 - cy).powi(2)).sqrt();
            let v = tex.get_value(p, Some(n), 0);
            if d < r - 1.5 {
                assert!(close(v, RED, 0.01), "{v:?} inside at {x},{y}");
                inside += 1;
            } else if d > r + 1.5 {
                assert!(close(v, WHITE, 0.01), "{v:?} outside at {x},{y}");
                outside += 1;
            }
        }
    }
    assert!(inside > 30 && outside > 300);
}

#[test]
fn thin_wing_keeps_top_red_and_bottom_blue() {
    let (m, s, mut tex) = white("wing");
    let top = Camera::new(Vec3::new(0.0, 8.0, 0.0), Vec3::ZERO, Vec3::Z, 512, 512);
    let bottom = Camera::new(Vec3::new(0.0, -8.0, 0.0), Vec3::ZERO, Vec3::Z, 512, 512);
    paint(&mut tex, &s, &top, hard([1.0, 0.0, 0.0], 400.0), &[[256.0, 256.0]]);
    paint(&mut tex, &s, &bottom, hard([0.0, 0.0, 1.0], 400.0), &[[256.0, 256.0]]);
    let (mut red, mut blue, mut total_top, mut total_bottom) = (0, 0, 0, 0);
    for (p, n) in centroids(&m) {
        let v = tex.get_value(p, Some(n), 0);
        if n.y > 0.3 {
            total_top += 1;
            assert!(!close(v, BLUE, 0.3), "blue on top at {p} {v:?}");
            red += close(v, RED, 0.01) as usize;
        } else if n.y < -0.3 {
            total_bottom += 1;
            assert!(!close(v, RED, 0.3), "red below at {p} {v:?}");
            blue += close(v, BLUE, 0.01) as usize;
        }
    }
    assert!(red as f32 > 0.95 * total_top as f32, "{red} of {total_top} top samples red");
    assert!(blue as f32 > 0.95 * total_bottom as f32, "{blue} of {total_bottom} bottom samples blue");
}

#[test]
fn a_stroke_on_the_front_of_a_sphere_leaves_its_back_white() {
    let (m, s, mut tex) = white("sphere");
    let cam = front_camera();
    // A huge hard dab: the whole visible hemisphere gets paint.
    paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], 2000.0), &[[256.0, 256.0]]);
    let mut front_red = 0;
    let mut front = 0;
    for (p, n) in centroids(&m) {
        let v = tex.get_value(p, Some(n), 0);
        // The camera at z = 3 sees the cap z > 1/3; the back is z < 1/3 minus a margin.
        if p.z < 0.25 {
            assert!(close(v, WHITE, 0.01), "paint reached the back at {p}: {v:?}");
        } else if p.z > 0.45 {
            front += 1;
            front_red += close(v, RED, 0.01) as usize;
        }
    }
    assert!(front_red == front, "{front_red} of {front} front samples red");
}

#[test]
fn erasing_the_same_stroke_shrinks_the_tree_back() {
    let (_m, s, mut tex) = white("sphere");
    let cam = front_camera();
    let start = tex.node_count();
    let pts = [[200.0, 200.0], [300.0, 260.0], [320.0, 330.0]];
    let r = paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], 10.0), &pts);
    assert!(tex.node_count() > start + 50, "{r:?}");
    let mut eraser = hard([0.0, 0.0, 0.0], 10.0);
    eraser.mode = octex::paint::BrushMode::Erase;
    paint(&mut tex, &s, &cam, eraser, &pts);
    assert!(tex.node_count() <= start + 8, "{} nodes left of {start}", tex.node_count());
}

#[test]
fn frozen_octex_gains_no_nodes_but_recolours() {
    let (_m, s, mut tex) = white("sphere");
    let cam = front_camera();
    paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], 30.0), &[[256.0, 256.0]]);
    let before = tex.node_count();
    let frozen = Settings { frozen: Some(true), ..Settings::default() };
    let r = paint_with(&mut tex, &s, &cam, hard([0.0, 0.0, 1.0], 8.0), &[[256.0, 256.0]], &frozen);
    assert_eq!(r.nodes_added, 0);
    assert!(tex.node_count() <= before);
    assert!(r.frozen_blocked);
    // The centre's leaf is recoloured towards blue, as far as the dab covers it.
    let v = tex.get_value(Vec3::new(0.0, 0.0, 1.0), Some(Vec3::Z), 0);
    assert!(v[2] > 0.2 && v[0] < 0.9, "{v:?}");
}

#[test]
fn node_limit_is_honoured_and_reported() {
    let (_m, s, mut tex) = white("sphere");
    let cam = front_camera();
    let lim = Settings { max_nodes: Some(60), ..Settings::default() };
    let r = paint_with(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], 20.0), &[[100.0, 100.0], [400.0, 400.0]], &lim);
    assert!(r.limit_hit);
    assert!(tex.node_count() <= 60);
    let depth = Settings { max_depth: Some(4), ..Settings::default() };
    let r = paint_with(&mut tex, &s, &cam, hard([0.0, 1.0, 0.0], 20.0), &[[100.0, 400.0]], &depth);
    assert!(r.depth_limited || r.limit_hit);
    assert!(super_max_depth(&tex) <= 4 || tex.node_count() <= 60);
}

fn super_max_depth(tex: &octex::Octex) -> u8 {
    nodes(tex).iter().map(|(n, _)| tex.depth(*n)).max().unwrap_or(0)
}

#[test]
fn painting_one_channel_leaves_the_others_untouched() {
    let m = octex::mesh::builtin("sphere").unwrap();
    let s = octex::Surface::new(&m);
    let mut tex = octex::Octex::new(
        &s,
        vec![octex::ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]), octex::ChannelDesc::scalar("bump", 0.25)],
    )
    .unwrap();
    let cam = front_camera();
    let mut b = hard([0.0, 0.0, 0.0], 2000.0);
    b.channel = "bump".into();
    b.color = octex::paint::BrushColor::Scalar(0.75);
    paint(&mut tex, &s, &cam, b, &[[256.0, 256.0]]);
    let p = Vec3::new(0.0, 0.0, 1.0);
    assert!((tex.get_value(p, Some(Vec3::Z), 1)[0] - 0.75).abs() < 1e-6);
    assert!(close(tex.get_value(p, Some(Vec3::Z), 0), WHITE, 0.0));
}

/// The surface a stroke covers is painted, not only the points under pixel centres: a view
/// that samples the surface between them (a GPU rasterizing with other rounding, a zoom, a
/// turn of the model) must not find pinholes of the old colour inside the stroke.
#[test]
fn a_stroke_leaves_no_pinholes_between_pixel_centres() {
    let m = octex::mesh::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/models/fandisk.off"
    )))
    .unwrap();
    let s = octex::Surface::new(&m);
    let mut tex = octex::Octex::new(&s, vec![octex::ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let b = m.bounds();
    let cam = Camera::framing(b.center(), b.extent().length() * 0.5, Vec3::new(0.3, 0.4, 1.0).normalize(), 770, 674);
    let (a, e, r) = ([300.0f32, 330.0f32], [460.0f32, 340.0f32], 16.0f32);
    paint(&mut tex, &s, &cam, octex::paint::Brush { hardness: 0.8, ..hard([1.0, 0.0, 0.0], r) }, &[a, e]);
    let proj = ProjectedSurface::new(&s, &cam);
    let depth = DepthBuffer::rasterize(&proj, ScreenRect::full(&cam));
    let (mut probes, mut holes) = (0, 0);
    for y in 300..370u32 {
        for x in 280..480u32 {
            let Some((_, t)) = depth.at(x, y) else { continue };
            if !proj.front_facing(t) {
                continue;
            }
            let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
            let k = (((px - a[0]) * (e[0] - a[0]) + (py - a[1]) * (e[1] - a[1]))
                / ((e[0] - a[0]).powi(2) + (e[1] - a[1]).powi(2)))
            .clamp(0.0, 1.0);
            if ((px - a[0] - k * (e[0] - a[0])).powi(2) + (py - a[1] - k * (e[1] - a[1])).powi(2)).sqrt() > 0.7 * r {
                continue;
            }
            // Points of the same triangle a third of a pixel off the centre.
            let (tri, n) = (*s.triangle(t), s.normal(t));
            for (dx, dy) in [(0.33f32, 0.0f32), (-0.33, 0.0), (0.0, 0.33), (0.0, -0.33)] {
                let (o, dir) = cam.ray(glam::Vec2::new(px + dx, py + dy));
                let q = o + dir * (n.dot(tri[0] - o) / n.dot(dir));
                let w = octex::geom::barycentric(&tri, q);
                if w.min_element() < 0.0 {
                    continue;
                }
                probes += 1;
                if !close(tex.get_value(q, Some(n), 0), RED, 0.05) {
                    holes += 1;
                }
            }
        }
    }
    assert!(probes > 10_000, "{probes}");
    // Before cells' sub-pixel leftovers were painted with them, 2% of these points were white.
    assert!(holes * 500 <= probes, "{holes} of {probes} points between pixel centres are not red");
}

/// Issue #9 item 3: after one full-view red stroke on the sphere, a lookup without a normal
/// at (0, 0, 1) read white (the untagged sample of a cell holding a thin part, standing for
/// directions nobody painted), with a normal red. Without a normal the painted side wins, in
/// the editable and the packed form alike.
#[test]
fn a_lookup_without_a_normal_takes_the_painted_side() {
    let (m, s, mut tex) = white("sphere");
    let cam = Camera::new(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Y, 320, 240);
    paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], 1000.0), &[[160.0, 120.0]]);
    let p = Vec3::new(0.0, 0.0, 1.0);
    let packed = tex.pack();
    assert!(close(tex.get_value(p, Some(Vec3::Z), 0), RED, 0.01));
    assert!(close(tex.get_value(p, None, 0), RED, 0.01), "{:?}", tex.get_value(p, None, 0));
    assert!(close(packed.lookup(p, None, 0), RED, 0.01), "{:?}", packed.lookup(p, None, 0));
    // Every point the camera saw reads red without a normal too; the far side stays white.
    let (mut front, mut red) = (0, 0);
    for (q, n) in centroids(&m) {
        for normal in [None, Some(n)] {
            assert_eq!(tex.get_value(q, normal, 0), packed.lookup(q, normal, 0), "{q} {normal:?}");
        }
        if q.z > 0.45 {
            front += 1;
            red += usize::from(close(tex.get_value(q, None, 0), RED, 0.01));
        } else if q.z < 0.25 {
            assert!(close(tex.get_value(q, Some(n), 0), WHITE, 0.01), "{q}");
        }
    }
    assert_eq!(red, front, "{red} of {front} front points read red without a normal");
}

/// Issue #9 item 3: a leaf holding both sides of a thin part weighs each side's sample by
/// the surface it stands for (it took the plain mean of its samples): its filtered value is
/// the mean over its surface of what lookups there return. The oracle clips the wing's
/// triangles to each such leaf and looks each piece up with its normal.
#[test]
fn filtered_samples_of_thin_parts_weigh_each_side_by_its_area() {
    let (_m, s, mut tex) = white("wing");
    // From afar: the wing (0.02 thick) is thinner than a pixel (0.045), so leaves of about a
    // pixel hold both of its sides.
    let top = Camera::new(Vec3::new(0.0, 8.0, 0.0), Vec3::ZERO, Vec3::Z, 128, 128);
    paint(&mut tex, &s, &top, hard([1.0, 0.0, 0.0], 100.0), &[[64.0, 64.0]]);
    let (mut checked, mut uneven) = (0, 0);
    let mut tris = Vec::new();
    for (n, cell) in nodes(&tex) {
        if !tex.is_leaf(n) || tex.sample_count(n) < 2 {
            continue;
        }
        let (mut sum, mut area, mut up) = ([0.0f64; 3], 0.0f64, 0.0f64);
        tris.clear();
        s.query_box(&cell, &mut tris);
        let c = cell.center();
        let local = octex::Aabb::new(cell.min - c, cell.max - c);
        for &t in &tris {
            let [a, b, d] = *s.triangle(t);
            let Some(piece) = octex::geom::clip_triangle(&[a - c, b - c, d - c], &local) else { continue };
            let v = tex.get_value(piece.centroid + c, Some(s.normal(t)), 0);
            for k in 0..3 {
                sum[k] += f64::from(piece.area) * f64::from(v[k]);
            }
            area += f64::from(piece.area);
            up += if s.normal(t).y > 0.0 { f64::from(piece.area) } else { 0.0 };
        }
        let want = [(sum[0] / area) as f32, (sum[1] / area) as f32, (sum[2] / area) as f32, 1.0];
        let got = tex.filtered_value(n, 0);
        assert!(close(got, want, 1.0 / 255.0), "leaf {n:?}: filtered {got:?}, surface mean {want:?}");
        checked += 1;
        // Where the sides hold uneven shares the plain mean of the samples is off.
        uneven += usize::from((up / area - 0.5).abs() > 0.1);
    }
    assert!(checked >= 50 && uneven >= 10, "{checked} leaves holding both sides, {uneven} unevenly");
    // A tree read back from a file knows no areas until it meets its surface again (the
    // file stores the tree's areas as 16-bit shares: filtered samples may differ by a step).
    let bytes = octex::io::to_bytes(&tex).unwrap();
    let mut back = octex::io::from_bytes(&bytes, std::path::Path::new("wing.otx")).unwrap();
    let unaware = back.pack();
    back.update_sample_areas(&s);
    let (a, b) = (tex.pack(), back.pack());
    let (mut off_before, mut points) = (0, 0);
    for i in 0..4000 {
        let p = Vec3::new((i as f32 * 0.618).fract() * 2.0 - 1.0, 0.0, (i as f32 * 0.377).fract() * 4.0 - 2.0);
        // Without a normal: a lookup facing one side reads that side's record at coarse
        // levels (issue 16), which the split of area between the sides does not change.
        for w in [0.01, 0.05, 0.2] {
            let want = a.filtered(p, None, w, 0);
            assert!(close(want, b.filtered(p, None, w, 0), 1.01 / 255.0), "{p} {w}");
            off_before += usize::from(!close(want, unaware.filtered(p, None, w, 0), 1.01 / 255.0));
            points += 1;
        }
    }
    assert!(off_before * 20 > points, "areas unknown: {off_before} of {points} filtered lookups differ");
}

/// Issue #9 item 4: pruning is lossless by default. A painted `f32` value of 1e-4 on a zero
/// channel was pruned away by the old absolute epsilon (1/512); it survives, and asking for
/// an epsilon still prunes, in each channel's own unit.
#[test]
fn pruning_is_lossless_by_default_and_prunes_when_asked() {
    let m = octex::mesh::builtin("sphere").unwrap();
    let s = octex::Surface::new(&m);
    let start = octex::Octex::new(
        &s,
        vec![octex::ChannelDesc::scalar("bump", 0.0), octex::ChannelDesc::color("diffuse", [0.0; 3])],
    )
    .unwrap();
    let cam = front_camera();
    let p = Vec3::new(0.0, 0.0, 1.0);
    let bump = |v: f32| octex::paint::Brush {
        channel: "bump".into(),
        color: octex::paint::BrushColor::Scalar(v),
        ..hard([0.0; 3], 30.0)
    };
    let mut lossless = start.clone();
    paint(&mut lossless, &s, &cam, bump(1e-4), &[[256.0, 256.0]]);
    assert_eq!(lossless.get_value(p, Some(Vec3::Z), 0)[0], 1e-4);
    assert!(lossless.node_count() > 100);
    // Asked for, a relative epsilon merges the small value into the zero around it.
    let mut loose = start.clone();
    let merge = Settings { prune_epsilon: Some(1.0), ..Settings::default() };
    paint_with(&mut loose, &s, &cam, bump(1e-4), &[[256.0, 256.0]], &merge);
    assert_eq!(loose.get_value(p, Some(Vec3::Z), 0)[0], 0.0);
    assert_eq!(loose.node_count(), 1, "the dab pruned back to the root");
    // 8-bit: one step survives by default and merges at an epsilon of one step.
    let step = 1.0 / 255.0;
    let dim = octex::paint::Brush { channel: "diffuse".into(), ..hard([step, step, step], 30.0) };
    let mut kept = start.clone();
    paint(&mut kept, &s, &cam, dim.clone(), &[[256.0, 256.0]]);
    assert!((kept.get_value(p, Some(Vec3::Z), 1)[0] - step).abs() < 1e-6);
    let mut merged = start.clone();
    let one_step = Settings { prune_epsilon: Some(step), ..Settings::default() };
    paint_with(&mut merged, &s, &cam, dim, &[[256.0, 256.0]], &one_step);
    assert_eq!(merged.node_count(), 1);
}

/// A dab larger than the image paints what the image shows and nothing past its edge: where
/// the model runs off the image, the surface that projects more than 2.5 px beyond the
/// border (a leaf of about a pixel reaches up to sqrt(3) px) stays white. Cells the border
/// crosses hold pixels on one side only, all painted: taken whole, each spilled the paint up
/// to a cell's width past the border.
#[test]
fn a_dab_over_the_whole_image_paints_nothing_past_its_border() {
    let (m, s, mut tex) = white("sphere");
    // Looking past the sphere's centre from close by: its left part lies off the image.
    let cam = Camera::new(Vec3::new(0.0, 0.0, 2.2), Vec3::new(0.9, 0.0, 0.0), Vec3::Y, 200, 160);
    paint(&mut tex, &s, &cam, hard([1.0, 0.0, 0.0], 400.0), &[[100.0, 80.0]]);
    let sm = cam.screen_from_model();
    let (mut outside, mut painted_outside, mut inside_red) = (0, Vec::new(), 0);
    for (i, tri) in m.triangles.iter().enumerate() {
        let v = [m.positions[tri[0] as usize], m.positions[tri[1] as usize], m.positions[tri[2] as usize]];
        let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
        for (a, b) in [(0.2f32, 0.2f32), (0.6, 0.2), (0.2, 0.6), (1.0 / 3.0, 1.0 / 3.0)] {
            let p = v[0] + (v[1] - v[0]) * a + (v[2] - v[0]) * b;
            if n.dot(cam.eye - p) <= 0.0 {
                continue; // facing away
            }
            let Some(q) = Camera::project_with(&sm, p) else { continue };
            let value = tex.get_value(p, Some(n), 0);
            let beyond = (-q.x).max(q.x - 200.0).max(-q.y).max(q.y - 160.0);
            if beyond > 2.5 {
                outside += 1;
                if !close(value, WHITE, 0.01) {
                    painted_outside.push((i, q.x, q.y, value));
                }
            } else if beyond < -3.0 && close(value, RED, 0.01) {
                inside_red += 1;
            }
        }
    }
    assert!(
        outside > 100 && inside_red > 100,
        "the view must cut the sphere: {outside} outside, {inside_red} red inside"
    );
    assert!(
        painted_outside.is_empty(),
        "{} of {outside} surface points beyond the image's border took paint, e.g. {:?}",
        painted_outside.len(),
        &painted_outside[..painted_outside.len().min(4)]
    );
}
