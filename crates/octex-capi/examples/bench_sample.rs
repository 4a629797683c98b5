//! The Rust side of `crates/octex-py/bench/bench.py`: times the batch lookup the bindings
//! wrap, in Rust, on the same file and points.
//!
//! `cargo run --release -p octex-capi --example bench_sample -- OCTEX.otx POINTS.f32 REPS`
//! prints one JSON line: the minimum seconds over REPS of `PackedOctex::par_sample_into`
//! (what Python's `Octex.sample` calls) and of the C `octex_sample` (one thread) on all points.

#![allow(unsafe_code)] // calls the C API, as a C program would

use std::ffi::CString;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    assert!(args.len() == 4, "usage: bench_sample OCTEX.otx POINTS.f32 REPS");
    let reps: usize = args[3].parse().expect("REPS");
    let bytes = std::fs::read(&args[2]).expect("points file");
    let flat: Vec<f32> = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    let pts: Vec<[f32; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let n = pts.len();

    let packed = octex::io::load(std::path::Path::new(&args[1])).expect("octex").pack();
    let ch = packed.find_channel("diffuse").expect("diffuse");
    let mut out = vec![0.0f32; n * 3];
    let mut rust = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        packed.par_sample_into(ch, &pts, None, octex::Footprints::Uniform(0.0), &mut out).unwrap();
        rust = rust.min(t.elapsed().as_secs_f64());
    }

    let path = CString::new(args[1].as_str()).unwrap();
    let tex = unsafe { octex_c::octex_open(path.as_ptr(), std::ptr::null(), std::ptr::null_mut()) };
    assert!(!tex.is_null());
    let mut c_out = vec![0.0f32; n * 3];
    let mut c_api = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        let r = unsafe {
            octex_c::octex_sample(tex, 0, n, flat.as_ptr(), std::ptr::null(), std::ptr::null(), c_out.as_mut_ptr())
        };
        assert_eq!(r, octex_c::OCTEX_OK);
        c_api = c_api.min(t.elapsed().as_secs_f64());
    }
    unsafe { octex_c::octex_close(tex) };
    assert_eq!(out, c_out, "the C API gives the same values");
    let checksum: f64 = out.iter().map(|&x| x as f64).sum();
    println!(
        "{{\"points\": {n}, \"rust_par_sample_s\": {rust}, \"c_octex_sample_1thread_s\": {c_api}, \"threads\": {}, \"checksum\": {checksum}}}",
        rayon::current_num_threads()
    );
}
