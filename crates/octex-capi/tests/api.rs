//! The C API called as C calls it: handles, status codes, messages, NULLs, threads, and the
//! values of the core's lookups.

// Calling the C API from Rust takes `unsafe`, as calling it from C does.
#![allow(unsafe_code)]

use std::ffi::{c_int, CStr, CString};
use std::ptr;

use octex_c::*;

fn last_error() -> String {
    unsafe { CStr::from_ptr(octex_last_error()) }.to_string_lossy().into_owned()
}

fn c(s: &str) -> CString {
    CString::new(s).unwrap()
}

/// A painted sphere saved to a file: (dir, path, the core's packed form for reference).
fn painted() -> (tempfile::TempDir, std::path::PathBuf, octex::PackedOctex) {
    use octex::paint::{Brush, BrushColor, Camera, Session, Settings, Stroke};
    let m = octex::mesh::builtin("sphere").unwrap();
    let surface = octex::Surface::new(&m);
    let tex = octex::Octex::new(
        &surface,
        vec![octex::ChannelDesc::color("diffuse", [1.0, 1.0, 1.0]), octex::ChannelDesc::scalar("bump", 0.5)],
    )
    .unwrap();
    let mut s = Session::with_undo_budget(tex, surface, 0);
    let cam = Camera::new(glam::Vec3::new(0.0, 0.0, 3.0), glam::Vec3::ZERO, glam::Vec3::Y, 128, 128);
    let brush = Brush { color: BrushColor::Rgb([1.0, 0.0, 0.0]), radius: 10.0, ..Brush::default() };
    s.apply_stroke(&cam, &Stroke::new(brush, &[[40.0, 60.0], [90.0, 70.0]]), &Settings::default()).unwrap();
    let t = s.into_octex();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.otx");
    octex::io::save(&t, &path).unwrap();
    (dir, path, t.pack())
}

fn grid(n: usize) -> Vec<f32> {
    (0..n)
        .flat_map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).sqrt();
            let a = i as f32 * 2.399_963;
            [r * a.cos(), r * a.sin(), z]
        })
        .collect()
}

#[test]
fn open_sample_close() {
    let (_d, path, packed) = painted();
    let mut err: c_int = -7;
    let mesh = unsafe { octex_mesh_load(c("builtin:sphere").as_ptr(), &mut err) };
    assert!(!mesh.is_null() && err == OCTEX_OK);
    let tex = unsafe { octex_open(c(path.to_str().unwrap()).as_ptr(), mesh, &mut err) };
    assert!(!tex.is_null() && err == OCTEX_OK, "{}", last_error());
    unsafe { octex_mesh_free(mesh) };
    unsafe {
        assert_eq!(octex_channel_count(tex), 2);
        assert_eq!(octex_channel_index(tex, c("bump").as_ptr()), 1);
        assert_eq!(octex_channel_components(tex, 0), 3);
        assert_eq!(octex_channel_components(tex, 1), 1);
        assert_eq!(CStr::from_ptr(octex_channel_name(tex, 1)).to_str().unwrap(), "bump");
        assert_eq!(octex_channel_index(tex, c("specular").as_ptr()), -1);
    }
    assert!(last_error().contains("no channel \"specular\" (the octex has diffuse, bump)"), "{}", last_error());
    let pts = grid(5000);
    let widths: Vec<f32> = (0..5000).map(|i| (i % 5) as f32 * 0.02).collect();
    let mut out = vec![0.0f32; 5000 * 3];
    let r = unsafe { octex_sample(tex, 0, 5000, pts.as_ptr(), pts.as_ptr(), widths.as_ptr(), out.as_mut_ptr()) };
    assert_eq!(r, OCTEX_OK, "{}", last_error());
    for i in 0..5000 {
        let p = glam::Vec3::new(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
        let v = packed.filtered(p, Some(p), widths[i], 0);
        assert_eq!(&out[3 * i..3 * i + 3], &v[..3], "point {i}");
    }
    assert!(out.chunks(3).any(|v| v[0] > 0.9 && v[1] < 0.1), "the paint is found");
    let mut one = vec![0.0f32; 5000];
    assert_eq!(unsafe { octex_sample(tex, 1, 5000, pts.as_ptr(), ptr::null(), ptr::null(), one.as_mut_ptr()) }, 0);
    assert!(one.iter().all(|&v| v == 0.5));
    let info: serde_json::Value =
        serde_json::from_str(unsafe { CStr::from_ptr(octex_info_json(tex)) }.to_str().unwrap()).unwrap();
    assert_eq!(info["nodes"], packed.node_count());
    unsafe { octex_close(tex) };
}

#[test]
fn every_error_is_a_code_and_a_message() {
    let (dir, path, _) = painted();
    let mut err: c_int = 0;
    let missing = dir.path().join("missing.otx");
    let t = unsafe { octex_open(c(missing.to_str().unwrap()).as_ptr(), ptr::null(), &mut err) };
    assert!(t.is_null());
    assert_eq!(err, OCTEX_ERR_IO);
    assert!(last_error().starts_with(missing.to_str().unwrap()), "{}", last_error());
    let cut = dir.path().join("cut.otx");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(unsafe { octex_open(c(cut.to_str().unwrap()).as_ptr(), ptr::null(), &mut err) }.is_null());
    assert_eq!(err, OCTEX_ERR_FORMAT);
    let cyl = unsafe { octex_mesh_load(c("builtin:cylinder").as_ptr(), ptr::null_mut()) };
    assert!(unsafe { octex_open(c(path.to_str().unwrap()).as_ptr(), cyl, &mut err) }.is_null());
    assert_eq!(err, OCTEX_ERR_MESH_MISMATCH);
    assert!(last_error().contains("made for another mesh"));
    unsafe { octex_mesh_free(cyl) };
    let m = unsafe {
        octex_mesh_load(
            c(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/invalid/malformed.obj")).as_ptr(),
            &mut err,
        )
    };
    assert!(m.is_null() && err == OCTEX_ERR_MESH, "{}", last_error());
    assert!(unsafe { octex_mesh_load(c("builtin:nope").as_ptr(), &mut err) }.is_null());
    assert_eq!(err, OCTEX_ERR_PARAMETER);
    assert!(unsafe { octex_mesh_load(ptr::null(), &mut err) }.is_null());
    assert_eq!(err, OCTEX_ERR_PARAMETER);
    let bad_tri = [0u32, 1, 5];
    let pos = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    assert!(unsafe { octex_mesh_new(pos.as_ptr(), 3, bad_tri.as_ptr(), 1, &mut err) }.is_null());
    assert_eq!(err, OCTEX_ERR_MESH);
    let good = unsafe { octex_mesh_new(pos.as_ptr(), 3, [0u32, 1, 2].as_ptr(), 1, &mut err) };
    assert!(!good.is_null());
    unsafe { octex_mesh_free(good) };

    let tex = unsafe { octex_open(c(path.to_str().unwrap()).as_ptr(), ptr::null(), ptr::null_mut()) };
    let nan = [f32::NAN, 0.0, 0.0];
    let mut out = [7.0f32; 3];
    assert_eq!(
        unsafe { octex_sample(tex, 0, 1, nan.as_ptr(), ptr::null(), ptr::null(), out.as_mut_ptr()) },
        OCTEX_ERR_PARAMETER
    );
    assert!(last_error().contains("points[0]: not finite"));
    assert_eq!(out, [7.0; 3], "nothing written");
    let neg = [-1.0f32];
    let p = [0.0f32, 0.0, 1.0];
    assert_eq!(
        unsafe { octex_sample(tex, 0, 1, p.as_ptr(), ptr::null(), neg.as_ptr(), out.as_mut_ptr()) },
        OCTEX_ERR_PARAMETER
    );
    assert_eq!(
        unsafe { octex_sample(tex, 9, 1, p.as_ptr(), ptr::null(), ptr::null(), out.as_mut_ptr()) },
        OCTEX_ERR_PARAMETER
    );
    assert_eq!(
        unsafe { octex_sample(tex, 0, 1, ptr::null(), ptr::null(), ptr::null(), out.as_mut_ptr()) },
        OCTEX_ERR_PARAMETER
    );
    assert_eq!(
        unsafe { octex_sample(ptr::null(), 0, 1, p.as_ptr(), ptr::null(), ptr::null(), out.as_mut_ptr()) },
        OCTEX_ERR_PARAMETER
    );
    assert_eq!(unsafe { octex_sample(tex, 0, 0, ptr::null(), ptr::null(), ptr::null(), ptr::null_mut()) }, OCTEX_OK);
    assert_eq!(unsafe { octex_channel_count(ptr::null()) }, -1);
    assert!(unsafe { octex_info_json(ptr::null()) }.is_null());
    unsafe { octex_close(tex) };
    unsafe { octex_close(ptr::null_mut()) };
    unsafe { octex_mesh_free(ptr::null_mut()) };
}

#[test]
fn messages_are_per_thread_and_reads_are_shared() {
    let (_d, path, packed) = painted();
    let tex = unsafe { octex_open(c(path.to_str().unwrap()).as_ptr(), ptr::null(), ptr::null_mut()) };
    assert!(!tex.is_null());
    struct Handle(*const Octex);
    // SAFETY (test): the handle is immutable and closed only after the threads join.
    unsafe impl Sync for Handle {}
    unsafe impl Send for Handle {}
    let h = Handle(tex);
    let pts = grid(20_000);
    let mut expected = vec![0.0f32; 20_000 * 3];
    let pts3: Vec<[f32; 3]> = pts.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    packed.sample_into(0, &pts3, None, octex::Footprints::Uniform(0.01), &mut expected).unwrap();
    std::thread::scope(|s| {
        for k in 0..6 {
            let (h, pts, expected) = (&h, &pts, &expected);
            s.spawn(move || {
                let widths = vec![0.01f32; 20_000];
                let mut out = vec![0.0f32; 20_000 * 3];
                for _ in 0..3 {
                    let r = unsafe {
                        octex_sample(h.0, 0, 20_000, pts.as_ptr(), ptr::null(), widths.as_ptr(), out.as_mut_ptr())
                    };
                    assert_eq!(r, OCTEX_OK);
                    assert_eq!(&out, expected);
                }
                // A failure on this thread leaves its own message only.
                let name = c(&format!("nope{k}"));
                assert_eq!(unsafe { octex_channel_index(h.0, name.as_ptr()) }, -1);
                assert!(last_error().contains(&format!("\"nope{k}\"")), "{}", last_error());
            });
        }
    });
    unsafe { octex_close(tex) };
}
