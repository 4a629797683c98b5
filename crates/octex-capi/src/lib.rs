//! # The C API of octex
//!
//! Opaque handles over the core: a renderer opens an `.otx` once ([`octex_open`]) and looks
//! it up from its texture callback ([`octex_sample`]) at the shading point's reference-pose
//! position, with its shading normal and filter width. The header is `include/octex.h`,
//! generated from this file by cbindgen.
//!
//! Conventions: functions that can fail return [`OCTEX_OK`] or an `OCTEX_ERR_*` code (the
//! constructors return NULL and store the code through `err` when it is not NULL), and leave
//! a one-line message, the one the `octex` command prints, for [`octex_last_error`] on the
//! calling thread. No panic crosses the ABI: each entry point catches unwinding and reports
//! [`OCTEX_ERR_INTERNAL`]. Handles are immutable once made, so any number of threads may
//! read one at once.
//!
//! This crate allows `unsafe_code`, which the workspace denies: a C API has to read the
//! pointers C hands it. Every `unsafe` block is a raw-pointer read whose contract (non-null,
//! valid for `n` elements, a handle made by this library and not yet freed) is documented on
//! the function and checked for NULL first.

#![allow(unsafe_code)]

use std::cell::RefCell;
use std::ffi::{c_char, c_int, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::ptr;

use octex::{Footprints, PackedOctex};

/// Success.
pub const OCTEX_OK: c_int = 0;
/// An operating-system I/O error (a file could not be read).
pub const OCTEX_ERR_IO: c_int = 1;
/// A malformed `.otx` file.
pub const OCTEX_ERR_FORMAT: c_int = 2;
/// A malformed mesh file.
pub const OCTEX_ERR_MESH: c_int = 3;
/// An image that could not be read.
pub const OCTEX_ERR_IMAGE: c_int = 4;
/// An argument out of range, inconsistent, or NULL where a pointer is required.
pub const OCTEX_ERR_PARAMETER: c_int = 5;
/// A configured limit was reached, or the memory budget (an operation that would need more
/// memory than it allows).
pub const OCTEX_ERR_LIMIT: c_int = 6;
/// A feature or file variant this build does not support.
pub const OCTEX_ERR_UNSUPPORTED: c_int = 7;
/// The octex was made for another mesh (fingerprints differ).
pub const OCTEX_ERR_MESH_MISMATCH: c_int = 8;
/// A bug in octex (a caught panic); the message says where.
pub const OCTEX_ERR_INTERNAL: c_int = 9;

/// A triangle mesh in its reference pose (opaque). Free with [`octex_mesh_free`].
pub struct OctexMesh {
    mesh: octex::Mesh,
}

/// An opened octex, read-only (opaque). Close with [`octex_close`].
pub struct Octex {
    packed: PackedOctex,
    names: Vec<CString>,
    info: CString,
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(msg: &str) {
    let c = CString::new(msg.replace('\0', "\\0")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// The status code of a core error.
fn code(e: &octex::Error) -> c_int {
    use octex::Error as E;
    match e {
        E::Io { .. } => OCTEX_ERR_IO,
        E::Format { .. } => OCTEX_ERR_FORMAT,
        E::Mesh { .. } => OCTEX_ERR_MESH,
        E::Image { .. } => OCTEX_ERR_IMAGE,
        E::InvalidParameter(_) => OCTEX_ERR_PARAMETER,
        E::Limits(_) | E::OutOfMemory { .. } => OCTEX_ERR_LIMIT,
        E::Unsupported(_) => OCTEX_ERR_UNSUPPORTED,
        E::MeshMismatch { .. } => OCTEX_ERR_MESH_MISMATCH,
        // The core's enum is non-exhaustive; a variant added later still reports its message.
        _ => OCTEX_ERR_INTERNAL,
    }
}

fn param(msg: impl Into<String>) -> octex::Error {
    octex::Error::InvalidParameter(msg.into())
}

/// Runs `f`, turning an error or a panic into a status code and a message.
fn guard<T>(f: impl FnOnce() -> octex::Result<T>) -> Result<T, c_int> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => {
            set_error(&e.to_string());
            Err(code(&e))
        }
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            set_error(&format!("internal error (please report): {what}"));
            Err(OCTEX_ERR_INTERNAL)
        }
    }
}

/// A constructor's result: the pointer, or NULL with the code stored through `err`.
fn constructed<T>(r: Result<T, c_int>, err: *mut c_int) -> *mut T {
    let (p, c) = match r {
        Ok(v) => (Box::into_raw(Box::new(v)), OCTEX_OK),
        Err(c) => (ptr::null_mut(), c),
    };
    if !err.is_null() {
        // SAFETY: `err` is NULL or points to an int the caller owns (documented).
        unsafe { *err = c };
    }
    p
}

fn status(r: Result<(), c_int>) -> c_int {
    match r {
        Ok(()) => OCTEX_OK,
        Err(c) => c,
    }
}

/// A path from a C string (UTF-8 or, on Unix, any bytes).
fn path_arg(p: *const c_char, what: &str) -> octex::Result<PathBuf> {
    if p.is_null() {
        return Err(param(format!("{what}: NULL")));
    }
    // SAFETY: non-null, and the caller passes a NUL-terminated string (documented).
    let bytes = unsafe { CStr::from_ptr(p) }.to_bytes();
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        Ok(PathBuf::from(std::ffi::OsStr::from_bytes(bytes)))
    }
    #[cfg(not(unix))]
    {
        std::str::from_utf8(bytes).map(PathBuf::from).map_err(|_| param(format!("{what}: not UTF-8")))
    }
}

fn tex_ref<'a>(tex: *const Octex) -> octex::Result<&'a Octex> {
    // SAFETY: NULL or a handle from octex_open not yet closed (documented).
    unsafe { tex.as_ref() }.ok_or_else(|| param("tex: NULL"))
}

/// The message of the last failed call on this thread (empty if none failed yet). The text
/// is valid until the next failing call on the same thread.
#[no_mangle]
pub extern "C" fn octex_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// The library version, e.g. `"0.1.0"` (static storage).
#[no_mangle]
pub extern "C" fn octex_version() -> *const c_char {
    static VERSION: &CStr = match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
        Ok(v) => v,
        Err(_) => c"unknown",
    };
    VERSION.as_ptr()
}

/// Loads a mesh file (`.obj`, `.ply`, `.stl`, `.off`, `.gltf`, `.glb`) or a built-in model
/// given as `"builtin:NAME"`, as the `octex` command reads a MODEL argument. Returns NULL on
/// failure, with the code in `*err` (when `err` is not NULL) and the message in
/// [`octex_last_error`].
///
/// # Safety
/// `path` is a NUL-terminated string; `err` is NULL or points to an int.
#[no_mangle]
pub unsafe extern "C" fn octex_mesh_load(path: *const c_char, err: *mut c_int) -> *mut OctexMesh {
    let r = guard(|| {
        let p = path_arg(path, "path")?;
        let mesh = match p.to_str() {
            Some(spec) => octex::mesh::load_model(spec)?,
            None => octex::mesh::load(&p)?,
        };
        Ok(OctexMesh { mesh })
    });
    constructed(r, err)
}

/// A mesh from arrays: `positions` holds `3 * nverts` floats (x, y, z per vertex),
/// `triangles` `3 * ntris` vertex indices, counter-clockwise seen from outside. Checked as a
/// loaded file is. Returns NULL on failure (see [`octex_mesh_load`]).
///
/// # Safety
/// `positions` and `triangles` point to that many elements; `err` is NULL or points to an int.
#[no_mangle]
pub unsafe extern "C" fn octex_mesh_new(
    positions: *const f32,
    nverts: usize,
    triangles: *const u32,
    ntris: usize,
    err: *mut c_int,
) -> *mut OctexMesh {
    let r = guard(|| {
        if positions.is_null() || triangles.is_null() {
            return Err(param("positions and triangles must not be NULL"));
        }
        // SAFETY: non-null and valid for 3 * n elements (documented).
        let (p, t) = unsafe {
            (
                std::slice::from_raw_parts(positions as *const [f32; 3], nverts),
                std::slice::from_raw_parts(triangles as *const [u32; 3], ntris),
            )
        };
        let p = p.iter().map(|&v| v.into()).collect();
        let mesh = octex::Mesh::from_arrays(p, t.to_vec(), None, None)?;
        Ok(OctexMesh { mesh })
    });
    constructed(r, err)
}

/// Frees a mesh (NULL is ignored). Octexes opened with it stay valid.
///
/// # Safety
/// `mesh` is NULL or a mesh from this library, not yet freed.
#[no_mangle]
pub unsafe extern "C" fn octex_mesh_free(mesh: *mut OctexMesh) {
    if !mesh.is_null() {
        // SAFETY: made by Box::into_raw in a constructor and not freed yet (documented).
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(mesh) })));
    }
}

/// Opens an `.otx` file for lookups. With a `mesh`, the octex must have been made for it
/// (else [`OCTEX_ERR_MESH_MISMATCH`]), and what a file does not store is derived from it as
/// `octex sample` does (the area each normal-tagged sample stands for, which way each cell's
/// surface faces: coarse lookups at thin parts keep the sides apart); with NULL no check is
/// made and lookups read the file alone. Returns NULL on failure, with the code in `*err`
/// (when not NULL) and the message in [`octex_last_error`].
///
/// The handle holds the compact read-only form of the tree (a few bytes per node); the file
/// and the mesh are not needed after this call.
///
/// # Safety
/// `path` is a NUL-terminated string; `mesh` is NULL or a live mesh; `err` is NULL or points
/// to an int.
#[no_mangle]
pub unsafe extern "C" fn octex_open(path: *const c_char, mesh: *const OctexMesh, err: *mut c_int) -> *mut Octex {
    let r = guard(|| {
        let p = path_arg(path, "path")?;
        // SAFETY: NULL or a live mesh (documented).
        let tree = match unsafe { mesh.as_ref() } {
            Some(m) => {
                let mut tree = octex::io::load_for(&p, &m.mesh, false)?;
                // What a file does not store, from the mesh, as the CLI does after a load:
                // the areas of normal-tagged samples and the way each cell's surface faces.
                if tree.has_unknown_sample_areas() {
                    tree.update_sample_areas(&octex::Surface::new(&m.mesh));
                }
                tree
            }
            None => octex::io::load(&p)?,
        };
        let info = CString::new(octex::info_json(&tree, Some(&p)).to_string()).unwrap_or_default();
        let names = tree.channels().into_iter().map(|c| CString::new(c.name).unwrap_or_default()).collect();
        Ok(Octex { packed: tree.pack(), names, info })
    });
    constructed(r, err)
}

/// Closes an octex (NULL is ignored). Strings it returned become invalid.
///
/// # Safety
/// `tex` is NULL or a handle from [`octex_open`], not yet closed, and no other thread is
/// using it.
#[no_mangle]
pub unsafe extern "C" fn octex_close(tex: *mut Octex) {
    if !tex.is_null() {
        // SAFETY: made by Box::into_raw in octex_open and not closed yet (documented).
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(tex) })));
    }
}

/// Number of channels, or -1 when `tex` is NULL.
///
/// # Safety
/// `tex` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn octex_channel_count(tex: *const Octex) -> c_int {
    guard(|| Ok(tex_ref(tex)?.names.len() as c_int)).unwrap_or(-1)
}

/// The index of the channel called `name`, or -1 (with a message naming the channels the
/// octex has) when there is none.
///
/// # Safety
/// `tex` is NULL or a live handle; `name` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn octex_channel_index(tex: *const Octex, name: *const c_char) -> c_int {
    guard(|| {
        let t = tex_ref(tex)?;
        if name.is_null() {
            return Err(param("name: NULL"));
        }
        // SAFETY: non-null and NUL-terminated (documented).
        let name = unsafe { CStr::from_ptr(name) }.to_string_lossy();
        Ok(t.packed.find_channel(&name)? as c_int)
    })
    .unwrap_or(-1)
}

/// The name of channel `channel` (valid until [`octex_close`]), or NULL when out of range.
///
/// # Safety
/// `tex` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn octex_channel_name(tex: *const Octex, channel: c_int) -> *const c_char {
    guard(|| {
        let t = tex_ref(tex)?;
        usize::try_from(channel)
            .ok()
            .and_then(|c| t.names.get(c))
            .map(|n| n.as_ptr())
            .ok_or_else(|| param(format!("channel {channel}: the octex has {} channels", t.names.len())))
    })
    .unwrap_or(ptr::null())
}

/// The floats one lookup of channel `channel` writes: 3 for RGB channels, 4 for RGBA, 1 for
/// scalars; -1 when out of range.
///
/// # Safety
/// `tex` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn octex_channel_components(tex: *const Octex, channel: c_int) -> c_int {
    guard(|| {
        let t = tex_ref(tex)?;
        let channels = t.packed.channels();
        usize::try_from(channel)
            .ok()
            .and_then(|c| channels.get(c))
            .map(|d| d.ty.components() as c_int)
            .ok_or_else(|| param(format!("channel {channel}: the octex has {} channels", channels.len())))
    })
    .unwrap_or(-1)
}

/// Looks up `n` points in channel `channel`, on the calling thread, writing
/// `n * octex_channel_components(tex, channel)` floats to `out` (colour channels in 0..1).
///
/// - `points`: `3 * n` floats, x y z per point, in the model's reference pose (the
///   undeformed model-space position: the texture coordinate of an octex).
/// - `normals`: NULL, or `3 * n` floats: the reference-pose shading normal per point, which
///   picks the right side of thin parts (a zero normal means none).
/// - `footprints`: NULL (the finest detail), or `n` filter widths in model units (the
///   pixel's footprint on the surface), for filtered, MIP-mapped lookups.
///
/// The same numbers as `octex sample` and the Python `Octex.sample`. Consecutive points that
/// are close (a scan line, a bucket of shading points) are faster than scattered ones.
/// Returns [`OCTEX_OK`], or [`OCTEX_ERR_PARAMETER`] for a NULL pointer, an unknown channel,
/// a non-finite point or a negative footprint (then nothing is written).
///
/// # Safety
/// `tex` is NULL or a live handle; the arrays are NULL (where allowed) or valid for the
/// sizes above.
#[no_mangle]
pub unsafe extern "C" fn octex_sample(
    tex: *const Octex,
    channel: c_int,
    n: usize,
    points: *const f32,
    normals: *const f32,
    footprints: *const f32,
    out: *mut f32,
) -> c_int {
    status(guard(|| {
        let t = tex_ref(tex)?;
        let channels = t.packed.channels();
        let ch = usize::try_from(channel)
            .ok()
            .filter(|&c| c < channels.len())
            .ok_or_else(|| param(format!("channel {channel}: the octex has {} channels", channels.len())))?;
        if n == 0 {
            return Ok(());
        }
        if points.is_null() || out.is_null() {
            return Err(param("points and out must not be NULL"));
        }
        let k = channels[ch].ty.components();
        // SAFETY: non-null and valid for the documented sizes; `out` does not alias the
        // inputs (it is written, they are read, as the contract says).
        let (p, nr, fp, o) = unsafe {
            (
                std::slice::from_raw_parts(points as *const [f32; 3], n),
                (!normals.is_null()).then(|| std::slice::from_raw_parts(normals as *const [f32; 3], n)),
                if footprints.is_null() {
                    Footprints::Uniform(0.0)
                } else {
                    Footprints::PerPoint(std::slice::from_raw_parts(footprints, n))
                },
                std::slice::from_raw_parts_mut(out, n * k),
            )
        };
        t.packed.sample_into(ch, p, nr, fp, o)
    }))
}

/// The JSON object `octex info --json` prints for the file (node counts, depth, memory,
/// channels, root cube, mesh fingerprint), valid until [`octex_close`]; NULL when `tex` is
/// NULL.
///
/// # Safety
/// `tex` is NULL or a live handle.
#[no_mangle]
pub unsafe extern "C" fn octex_info_json(tex: *const Octex) -> *const c_char {
    guard(|| Ok(tex_ref(tex)?.info.as_ptr())).unwrap_or(ptr::null())
}
