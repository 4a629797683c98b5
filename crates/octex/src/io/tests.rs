use glam::Vec3;
use std::path::Path;

use super::*;
use crate::surface::Surface;
use crate::tree::tests::{leaves_of, square, thin_plate};
use crate::tree::{ChannelDesc, ChannelType, NodeId, Octex};

fn painted() -> Octex {
    let m = thin_plate();
    let s = Surface::new(&m);
    let mut t = Octex::new(
        &s,
        vec![
            ChannelDesc::color("diffuse", [1.0; 3]),
            ChannelDesc::scalar("bump", 0.0),
            ChannelDesc { name: "spec".into(), ty: ChannelType::Rgba16f, default: [0.5, 0.5, 0.5, 1.0] },
        ],
    )
    .unwrap();
    for round in 0..4 {
        for n in leaves_of(&t) {
            let cell = t.cell_of(n);
            t.touch_children(n, &cell, &s).unwrap();
        }
        for (i, n) in leaves_of(&t).into_iter().enumerate() {
            if i % 3 == round % 3 {
                t.composite(n, Some(Vec3::Z), 0, |_| [0.1 * round as f32, 0.5, 0.9, 1.0]);
                t.composite(n, Some(-Vec3::Z), 2, |_| [0.25, 0.0, 1.0, 0.5]);
                t.set_node_value(n, 1, [i as f32 * 0.01, 0.0, 0.0, 0.0]);
            }
        }
    }
    t.prune(&|_| 0.0);
    t.update_filtered();
    t.validate_geometry(&s).unwrap();
    t
}

#[test]
fn save_load_round_trip_gives_identical_lookups() {
    let t = painted();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.otx");
    save(&t, &path).unwrap();
    let u = load(&path).unwrap();
    u.validate().unwrap();
    assert_eq!(u.node_count(), t.node_count());
    assert_eq!(u.stats().leaves, t.stats().leaves);
    assert_eq!(to_bytes(&u).unwrap(), to_bytes(&t).unwrap(), "canonical bytes survive a round trip");
    for i in 0..3000 {
        let p =
            Vec3::new((i as f32 * 0.618).fract(), (i as f32 * 0.377).fract(), if i % 2 == 0 { 0.001 } else { -0.001 });
        for nrm in [None, Some(Vec3::Z), Some(-Vec3::Z)] {
            for c in 0..3 {
                assert_eq!(t.get_value(p, nrm, c), u.get_value(p, nrm, c));
                for w in [0.0, 0.02, 0.2] {
                    let a = t.get_filtered(p, nrm, w, c);
                    let b = u.get_filtered(p, nrm, w, c);
                    for k in 0..4 {
                        assert!((a[k] - b[k]).abs() <= 1.0 / 255.0 + 1e-6, "{a:?} {b:?}");
                    }
                }
            }
        }
    }
    // No temporary file is left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn every_corrupted_byte_is_detected() {
    let t = painted();
    let bytes = to_bytes(&t).unwrap();
    let p = Path::new("x.otx");
    for i in 0..bytes.len() {
        let mut b = bytes.clone();
        b[i] ^= 0x41;
        let e = from_bytes(&b, p).expect_err(&format!("flipped byte {i} was not detected"));
        assert!(e.to_string().starts_with("x.otx"), "{e}");
    }
}

#[test]
fn every_truncation_is_detected() {
    let t = painted();
    let bytes = to_bytes(&t).unwrap();
    for len in 0..bytes.len() {
        assert!(from_bytes(&bytes[..len], Path::new("t.otx")).is_err(), "truncated to {len}");
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(from_bytes(&longer, Path::new("t.otx")).is_err(), "trailing byte");
}

/// Re-seals a section after editing its raw (uncompressed) bytes, so that the checksums
/// are right and only the reader's consistency checks stand between it and the data.
fn reseal(bytes: &[u8], which: [u8; 4], edit: impl Fn(&mut Vec<u8>)) -> Vec<u8> {
    let mut out = bytes[..24].to_vec();
    let mut pos = 24;
    while pos < bytes.len() {
        let h = &bytes[pos..pos + 32];
        let stored_len = u64::from_le_bytes(h[16..24].try_into().unwrap()) as usize;
        let stored = &bytes[pos + 32..pos + 32 + stored_len];
        let mut raw = zstd::bulk::decompress(stored, 1 << 30).unwrap();
        if h[..4] == which {
            edit(&mut raw);
        }
        let st = zstd::bulk::compress(&raw, 3).unwrap();
        let mut nh = h[..8].to_vec();
        nh.extend_from_slice(&(raw.len() as u64).to_le_bytes());
        nh.extend_from_slice(&(st.len() as u64).to_le_bytes());
        nh.extend_from_slice(&crc32fast::hash(&st).to_le_bytes());
        let c = crc32fast::hash(&nh);
        nh.extend_from_slice(&c.to_le_bytes());
        out.extend_from_slice(&nh);
        out.extend_from_slice(&st);
        pos += 32 + stored_len;
    }
    out
}

#[test]
fn hostile_counts_are_rejected_without_allocating() {
    let t = painted();
    let bytes = to_bytes(&t).unwrap();
    assert!(from_bytes(&reseal(&bytes, tag::META, |_| {}), Path::new("h.otx")).is_ok(), "reseal itself is faithful");
    // A node count of 2^60.
    let e = from_bytes(
        &reseal(&bytes, tag::META, |m| m[28..36].copy_from_slice(&(1u64 << 60).to_le_bytes())),
        Path::new("h.otx"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("nodes"), "{e}");
    // A child mask outside the potential mask.
    // (Version 2: the second byte plane holds exists XOR potential; 0xFF makes the root's
    // children the complement of its potential.)
    let e = from_bytes(
        &reseal(&bytes, tag::TREE, |m| {
            let n = m.len() / 3;
            m[n] = 0xFF
        }),
        Path::new("h.otx"),
    )
    .unwrap_err();
    assert!(e.to_string().contains("potential"), "{e}");
    // Too many tagged nodes.
    let e =
        from_bytes(&reseal(&bytes, tag::TAGS, |m| m[..4].copy_from_slice(&u32::MAX.to_le_bytes())), Path::new("h.otx"))
            .unwrap_err();
    assert!(e.to_string().contains("tagged"), "{e}");
    // An unknown channel type.
    let e = from_bytes(&reseal(&bytes, tag::CHAN, |m| m[2 + 1 + 7] = 99), Path::new("h.otx")).unwrap_err();
    assert!(e.to_string().contains("type"), "{e}");
    // A huge claimed uncompressed size.
    let mut b = bytes.clone();
    b[24 + 8..24 + 16].copy_from_slice(&(1u64 << 62).to_le_bytes());
    let c = crc32fast::hash(&b[24..24 + 28]);
    b[24 + 28..24 + 32].copy_from_slice(&c.to_le_bytes());
    assert!(from_bytes(&b, Path::new("h.otx")).is_err());
    // A newer version.
    let mut b = bytes.clone();
    b[8..12].copy_from_slice(&99u32.to_le_bytes());
    let c = crc32fast::hash(&b[..20]);
    b[20..24].copy_from_slice(&c.to_le_bytes());
    assert!(from_bytes(&b, Path::new("h.otx")).unwrap_err().to_string().contains("version"));
}

#[test]
fn mesh_fingerprint_guards_against_the_wrong_model() {
    let m = square();
    let s = Surface::new(&m);
    let t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sq.otx");
    save(&t, &path).unwrap();
    assert!(load_for(&path, &m, false).is_ok());
    let other = thin_plate();
    let e = load_for(&path, &other, false).unwrap_err();
    assert!(matches!(e, crate::Error::MeshMismatch { .. }), "{e}");
    let forced = load_for(&path, &other, true).unwrap();
    assert_eq!(forced.mesh_fingerprint(), other.fingerprint());
    let _ = NodeId(0);
}

#[test]
fn read_file_bounded_reads_regular_files_and_symlinks_to_them() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.bin");
    let data: Vec<u8> = (0..1000u32).map(|i| (i * 7) as u8).collect();
    std::fs::write(&p, &data).unwrap();
    assert_eq!(read_file_bounded(&p, 1000).unwrap(), data, "exactly the limit is allowed");
    #[cfg(unix)]
    {
        let l = dir.path().join("link.bin");
        std::os::unix::fs::symlink(&p, &l).unwrap();
        assert_eq!(read_file_bounded(&l, 4096).unwrap(), data);
    }
}

#[test]
fn read_file_bounded_refuses_files_over_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.bin");
    std::fs::write(&p, [0u8; 1001]).unwrap();
    let e = read_file_bounded(&p, 1000).unwrap_err();
    let Error::Io { path, cause: source } = &e else { panic!("{e:?}") };
    assert_eq!(path, &p);
    assert_eq!(source.kind(), std::io::ErrorKind::InvalidData);
    assert!(e.to_string().contains("larger than the limit of 1000 bytes"), "{e}");
}

#[cfg(unix)]
#[test]
fn read_file_bounded_refuses_dev_zero_and_symlinks_to_it() {
    let dir = tempfile::tempdir().unwrap();
    let l = dir.path().join("zero.obj");
    std::os::unix::fs::symlink("/dev/zero", &l).unwrap();
    for p in [Path::new("/dev/zero"), l.as_path()] {
        let e = read_file_bounded(p, u64::MAX).unwrap_err();
        let Error::Io { cause: source, .. } = &e else { panic!("{e:?}") };
        assert_eq!(source.kind(), std::io::ErrorKind::InvalidInput, "{e}");
        assert!(e.to_string().contains("not a regular file (a character device)"), "{e}");
    }
    let e = read_file_bounded(dir.path(), u64::MAX).unwrap_err();
    assert!(e.to_string().contains("not a regular file (a folder)"), "{e}");
}

#[cfg(unix)]
#[test]
fn read_file_bounded_refuses_a_fifo_without_waiting_for_a_writer() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("pipe");
    assert_eq!(std::process::Command::new("mkfifo").arg(&p).status().map(|s| s.success()).ok(), Some(true));
    let e = read_file_bounded(&p, 1 << 20).unwrap_err();
    assert!(e.to_string().contains("not a regular file (a named pipe)"), "{e}");
}

#[cfg(unix)]
#[test]
fn load_refuses_dev_zero() {
    let e = load(Path::new("/dev/zero")).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
}

/// A zstd frame of `total` zero bytes made of RLE blocks (4 bytes per 128 KiB), built by hand
/// from RFC 8878 so that a test can hold a multi-GiB "bomb" in a few KiB.
fn rle_frame(total: u64) -> Vec<u8> {
    const BLOCK: u64 = 128 << 10;
    let mut out = vec![0x28, 0xB5, 0x2F, 0xFD, 0x00, 7 << 3]; // magic; no content size; 128 KiB window
    let mut left = total;
    loop {
        let n = left.min(BLOCK);
        left -= n;
        let last = (left == 0) as u32;
        let h = last | (1 << 1) | ((n as u32) << 3);
        out.extend_from_slice(&h.to_le_bytes()[..3]);
        out.push(0);
        if left == 0 {
            return out;
        }
    }
}

/// Rewrites the sections of `.otx` bytes: `f(tag, codec, raw_len, stored)` may change any of
/// them; checksums are recomputed so that only what `f` did is wrong.
fn rebuild(bytes: &[u8], mut f: impl FnMut([u8; 4], &mut u8, &mut u64, &mut Vec<u8>)) -> Vec<u8> {
    let count = u32::from_le_bytes(bytes[16..20].try_into().unwrap());
    let mut out = bytes[..24].to_vec();
    let mut pos = 24;
    for _ in 0..count {
        let h = &bytes[pos..pos + 32];
        let t: [u8; 4] = h[..4].try_into().unwrap();
        let mut codec = h[4];
        let mut raw_len = u64::from_le_bytes(h[8..16].try_into().unwrap());
        let stored_len = u64::from_le_bytes(h[16..24].try_into().unwrap()) as usize;
        let mut stored = bytes[pos + 32..pos + 32 + stored_len].to_vec();
        pos += 32 + stored_len;
        f(t, &mut codec, &mut raw_len, &mut stored);
        let mut nh = Vec::new();
        nh.extend_from_slice(&t);
        nh.push(codec);
        nh.extend_from_slice(&h[5..8]);
        nh.extend_from_slice(&raw_len.to_le_bytes());
        nh.extend_from_slice(&(stored.len() as u64).to_le_bytes());
        nh.extend_from_slice(&crc32fast::hash(&stored).to_le_bytes());
        let hc = crc32fast::hash(&nh);
        nh.extend_from_slice(&hc.to_le_bytes());
        out.extend_from_slice(&nh);
        out.extend_from_slice(&stored);
    }
    out
}

/// Replaces the META section's node count (and keeps it valid zstd).
fn with_node_count(bytes: &[u8], n: u64) -> Vec<u8> {
    rebuild(bytes, |t, _, raw_len, stored| {
        if t == *b"META" {
            let mut m = zstd::decode_all(&stored[..]).unwrap();
            m[28..36].copy_from_slice(&n.to_le_bytes());
            *stored = zstd::bulk::compress(&m, 3).unwrap();
            *raw_len = m.len() as u64;
        }
    })
}

#[test]
fn rle_frame_decompresses_to_the_zeros_it_claims() {
    // The oracle for the bombs below: the real zstd decoder agrees with the hand-built frame.
    for n in [1u64, 1000, 128 << 10, (128 << 10) + 1, 3 << 20] {
        let d = zstd::decode_all(&rle_frame(n)[..]).unwrap();
        assert_eq!(d.len() as u64, n);
        assert!(d.iter().all(|&b| b == 0));
    }
}

#[test]
fn rebuild_without_changes_still_loads() {
    let b = to_bytes(&painted()).unwrap();
    let r = rebuild(&b, |_, _, _, _| {});
    assert_eq!(r, b);
    from_bytes(&r, Path::new("x.otx")).unwrap();
}

#[test]
fn smpl_bomb_of_2_gib_is_refused_before_decompressing() {
    // Regression (issue 10, item 1): a 65 KB file whose SMPL claims 2 GiB took 2 GB to refuse.
    let b = to_bytes(&painted()).unwrap();
    let bomb = rebuild(&b, |t, _, raw_len, stored| {
        if t == *b"SMPL" {
            *stored = rle_frame(2 << 30);
            *raw_len = 2 << 30;
        }
    });
    assert!(bomb.len() < 100_000, "{} bytes", bomb.len());
    let e = from_bytes(&bomb, Path::new("bomb.otx")).unwrap_err().to_string();
    assert!(e.contains("SMPL claims 2147483648 bytes uncompressed, the counts imply"), "{e}");
}

#[test]
fn tree_bomb_matching_its_node_count_is_refused_by_the_budget() {
    // 4 GiB of TREE for 1.4 G nodes: consistent claims, but no tree that size fits.
    let b = with_node_count(&to_bytes(&painted()).unwrap(), (4u64 << 30) / 3);
    let bomb = rebuild(&b, |t, _, raw_len, stored| {
        if t == *b"TREE" {
            *stored = rle_frame(*raw_len);
            *raw_len = ((4u64 << 30) / 3) * 3;
        }
    });
    let e = from_bytes(&bomb, Path::new("bomb.otx")).unwrap_err();
    assert!(matches!(e, Error::OutOfMemory { budget: Some(b), .. } if b == 2 << 30), "{e}");
    assert!(e.to_string().contains("over the memory budget of 2.0 GiB"), "{e}");
}

#[test]
fn claims_beyond_zstds_largest_ratio_are_refused() {
    // 8 GiB claimed from a few bytes: even with no memory budget this is refused unread.
    let n = (8u64 << 30) / 3;
    let b = with_node_count(&to_bytes(&painted()).unwrap(), n);
    let bomb = rebuild(&b, |t, _, raw_len, _| {
        if t == *b"TREE" {
            *raw_len = n * 3;
        }
    });
    let e = from_bytes_with_budget(&bomb, Path::new("bomb.otx"), u64::MAX).unwrap_err().to_string();
    assert!(e.contains("more than zstd can expand to"), "{e}");
}

#[test]
fn every_section_size_claim_is_checked_against_the_counts() {
    let b = to_bytes(&painted()).unwrap();
    for sec in [*b"META", *b"CHAN", *b"TREE", *b"AREA", *b"SMPL", *b"TAGS"] {
        let bad = rebuild(&b, |t, _, raw_len, stored| {
            if t == sec {
                // One RLE frame far larger than the section can be.
                *raw_len = 1 << 30;
                *stored = rle_frame(1 << 30);
            }
        });
        let e = from_bytes(&bad, Path::new("x.otx")).unwrap_err().to_string();
        let name = String::from_utf8_lossy(&sec).into_owned();
        assert!(e.contains(&format!("section {name} claims 1073741824 bytes uncompressed, the counts")), "{e}");
    }
}

#[test]
fn a_stored_section_must_claim_its_own_length() {
    let b = to_bytes(&painted()).unwrap();
    let bad = rebuild(&b, |t, codec, raw_len, stored| {
        if t == *b"TAGS" {
            *stored = zstd::decode_all(&stored[..]).unwrap();
            *codec = 0;
            *raw_len = stored.len() as u64 + 1;
        }
    });
    assert!(from_bytes(&bad, Path::new("x.otx")).is_err());
    let good = rebuild(&b, |t, codec, raw_len, stored| {
        if t == *b"TAGS" {
            *stored = zstd::decode_all(&stored[..]).unwrap();
            *codec = 0;
            *raw_len = stored.len() as u64;
        }
    });
    from_bytes(&good, Path::new("x.otx")).unwrap();
}

fn one_triangle(s: f32) -> crate::mesh::Mesh {
    let mut m = crate::mesh::Mesh {
        name: "big".into(),
        positions: vec![Vec3::new(s, 0.0, 0.0), Vec3::new(0.0, s, 0.0), Vec3::new(0.0, 0.0, s)],
        triangles: vec![[0, 1, 2]],
        ..Default::default()
    };
    m.compute_normals();
    m
}

#[test]
fn a_triangle_with_coordinates_of_5e9_saves_and_loads() {
    // Regression (issue 10, item 6): `octex new` wrote a root area of +inf, which `info` refused.
    let m = one_triangle(5e9);
    let s = Surface::new(&m);
    let t = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap();
    // Oracle: an equilateral triangle of side 5e9 * sqrt(2) has area sqrt(3) / 4 * side^2.
    let expect = 3f64.sqrt() / 4.0 * 2.0 * 5e9f64 * 5e9;
    let got = t.node_area(Octex::ROOT) as f64;
    assert!((got - expect).abs() / expect < 1e-6, "{got} vs {expect}");
    assert!((s.normal(0) - Vec3::splat(1.0 / 3f32.sqrt())).length() < 1e-6, "{}", s.normal(0));
    let u = from_bytes(&to_bytes(&t).unwrap(), Path::new("big.otx")).unwrap();
    assert_eq!(u.node_area(Octex::ROOT), t.node_area(Octex::ROOT));
}

#[test]
fn a_model_too_large_for_single_precision_is_refused_at_new() {
    let m = one_triangle(3e38);
    let s = Surface::new(&m);
    let e = Octex::new(&s, vec![ChannelDesc::color("diffuse", [1.0; 3])]).unwrap_err();
    assert!(matches!(e, Error::InvalidParameter(_)), "{e}");
    assert!(e.to_string().contains("too large"), "{e}");
}

#[test]
fn the_writer_refuses_a_non_finite_sample_and_writes_nothing() {
    let mut t = painted();
    let leaf = leaves_of(&t)[3];
    t.set_node_value(leaf, 1, [f32::NAN, 0.0, 0.0, 0.0]);
    let e = to_bytes(&t).unwrap_err();
    assert!(e.to_string().contains("channel bump") && e.to_string().contains("not a finite number"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("nan.otx");
    assert!(save(&t, &p).is_err());
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "nothing written");
}

#[test]
fn half_float_samples_saturate_instead_of_becoming_infinite() {
    let mut t = painted();
    let leaf = leaves_of(&t)[0];
    t.set_node_value(leaf, 2, [1e6, -1e6, 0.5, 1.0]);
    let v = t.node_value(leaf, None, 2);
    assert_eq!((v[0], v[1]), (65504.0, -65504.0), "the largest finite halves");
    from_bytes(&to_bytes(&t).unwrap(), Path::new("h.otx")).unwrap();
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 48, .. Default::default() })]

    /// Every tree built by splitting, painting and pruning round-trips: the writer never
    /// writes what the reader refuses, every sample comes back bit for bit, and reading then
    /// writing gives the same bytes.
    #[test]
    fn built_trees_round_trip(
        rounds in 0usize..4,
        picks in proptest::collection::vec((0usize..1000, 0usize..3, -2.0e5f32..2.0e5, proptest::bool::ANY), 1..40),
        scale in proptest::sample::select(vec![1e-6f32, 1.0, 1e4, 5e9]),
    ) {
        let mut m = thin_plate();
        for p in &mut m.positions {
            *p *= scale;
        }
        let s = Surface::new(&m);
        let mut t = Octex::new(
            &s,
            vec![
                ChannelDesc::color("diffuse", [1.0; 3]),
                ChannelDesc::scalar("bump", 0.0),
                ChannelDesc { name: "spec".into(), ty: ChannelType::Rgba16f, default: [0.5; 4] },
            ],
        )
        .unwrap();
        for r in 0..rounds {
            for (k, n) in leaves_of(&t).into_iter().enumerate() {
                if (k + r) % 2 == 0 {
                    let cell = t.cell_of(n);
                    t.touch_children(n, &cell, &s).unwrap();
                }
            }
        }
        let leaves = leaves_of(&t);
        for &(i, c, v, tagged) in &picks {
            let n = leaves[i % leaves.len()];
            if tagged {
                t.composite(n, Some(-Vec3::Z), c, |_| [v, 0.5, v, 1.0]);
            } else {
                t.set_node_value(n, c, [v, v * 0.5, 0.25, 1.0]);
            }
        }
        t.prune(&|_| 0.0);
        t.update_filtered();
        let bytes = to_bytes(&t).unwrap();
        // The same bytes as the walks down to each level give (the writer before chunks).
        proptest::prop_assert_eq!(to_bytes_walked(&t).unwrap(), bytes.clone());
        let u = from_bytes(&bytes, Path::new("p.otx")).unwrap();
        u.validate().unwrap();
        proptest::prop_assert_eq!(u.node_count(), t.node_count());
        // Samples, normal codes and extras bit for bit, node by node (not through the writer).
        proptest::prop_assert_eq!(stored_values(&u), stored_values(&t));
        proptest::prop_assert_eq!(to_bytes(&u).unwrap(), bytes.clone());
        // The loaded tree is saved by the chunked scan of its slots: the same bytes wherever
        // the chunks end.
        proptest::prop_assert!(saves_by_slots(&u));
        for chunk_slots in [1, 3, 61] {
            proptest::prop_assert_eq!(to_bytes_in_chunks(&u, chunk_slots).unwrap(), bytes.clone());
        }
    }
}

/// The writer's chunked scan of a loaded tree's slots names the same first non-finite sample
/// as its one-chunk scan, wherever the chunks end (the breadth-first first, not a chunk's).
#[test]
fn the_chunked_writer_names_the_first_non_finite_sample() {
    let t = painted();
    let mut u = from_bytes(&to_bytes(&t).unwrap(), Path::new("p.otx")).unwrap();
    assert!(saves_by_slots(&u));
    let leaves = leaves_of(&u);
    assert!(leaves.len() > 40, "{} leaves", leaves.len());
    let bad = [leaves[leaves.len() - 2], leaves[leaves.len() / 2], leaves[7]];
    for n in bad {
        u.set_node_value(n, 1, [f32::INFINITY, 0.0, 0.0, 0.0]);
    }
    assert!(saves_by_slots(&u), "values do not move nodes");
    // A loaded tree's slots are in breadth-first order: the first is the lowest slot.
    let first = bad.iter().map(|n| n.0).min().unwrap();
    let want = to_bytes(&u).unwrap_err().to_string();
    assert!(want.contains("channel bump") && want.contains(&format!("node {first} ")), "{want}");
    for chunk_slots in [1, 2, 5, 64] {
        assert_eq!(to_bytes_in_chunks(&u, chunk_slots).unwrap_err().to_string(), want, "chunks of {chunk_slots}");
    }
}

/// Rewrites sample `k` of channel `ch` in SMPL's raw (version 2: delta-coded, byte planes)
/// bytes.
fn set_stored_sample(smpl: &mut [u8], widths: &[usize], ch: usize, k: usize, value: &[u8]) {
    let holders = smpl.len() / (widths.iter().sum::<usize>() + 1);
    let start: usize = widths[..ch].iter().map(|w| w * holders).sum();
    let b = widths[ch];
    let mut region = from_planes(&smpl[start..start + b * holders], b);
    for i in b..region.len() {
        region[i] = region[i].wrapping_add(region[i - b]);
    }
    region[k * b..k * b + b].copy_from_slice(value);
    for i in (b..region.len()).rev() {
        region[i] = region[i].wrapping_sub(region[i - b]);
    }
    smpl[start..start + b * holders].copy_from_slice(&to_planes(&region, b));
}

#[test]
fn byte_planes_invert() {
    for width in 1..9 {
        let data: Vec<u8> = (0..width * 37).map(|i| (i * 7 + i / 5) as u8).collect();
        let p = to_planes(&data, width);
        // Plane j holds byte j of each record, in record order.
        for (k, rec) in data.chunks_exact(width).enumerate() {
            for j in 0..width {
                assert_eq!(p[j * 37 + k], rec[j]);
            }
        }
        assert_eq!(from_planes(&p, width), data);
    }
    assert!(from_planes(&[], 3).is_empty());
}

#[test]
fn non_finite_samples_are_refused_by_the_reader() {
    // Regression (issue 10, item 7): NaN and infinite samples were accepted (the render turned black).
    let bytes = to_bytes(&painted()).unwrap();
    let widths = [3, 4, 8];
    assert!(
        from_bytes(
            &reseal(&bytes, tag::SMPL, |m| set_stored_sample(m, &widths, 1, 2, &0.5f32.to_le_bytes())),
            Path::new("s.otx")
        )
        .is_ok(),
        "the edit itself is harmless"
    );
    for (ch, v) in [
        (1, f32::NAN.to_le_bytes().to_vec()),
        (1, f32::INFINITY.to_le_bytes().to_vec()),
        (2, [0, 0x7C, 0, 0, 0, 0, 0, 0].to_vec()),
    ] {
        let bad = reseal(&bytes, tag::SMPL, |m| set_stored_sample(m, &widths, ch, 2, &v));
        let e = from_bytes(&bad, Path::new("s.otx")).unwrap_err().to_string();
        assert!(e.contains("sample 2 is not a finite number"), "{e}");
    }
    // An extra (normal-tagged) sample: the first record of TAGS, after count, index, n, code.
    let bad =
        reseal(&bytes, tag::TAGS, |m| m[4 + 4 + 1 + 1 + 3..4 + 4 + 1 + 1 + 7].copy_from_slice(&f32::NAN.to_le_bytes()));
    let e = from_bytes(&bad, Path::new("s.otx")).unwrap_err().to_string();
    assert!(e.contains("an extra sample is not a finite number"), "{e}");
}

#[test]
fn meta_fields_out_of_range_are_refused() {
    let bytes = to_bytes(&painted()).unwrap();
    type Edit = Box<dyn Fn(&mut Vec<u8>)>;
    let cases: [(&str, Edit); 6] = [
        ("frozen flag 2", Box::new(|m| m[37] = 2)),
        ("frozen flag 255", Box::new(|m| m[37] = 255)),
        ("normal threshold -5", Box::new(|m| m[24..28].copy_from_slice(&(-5f32).to_le_bytes()))),
        ("normal threshold 720", Box::new(|m| m[24..28].copy_from_slice(&720f32.to_le_bytes()))),
        ("max depth 30", Box::new(|m| m[36] = 30)),
        ("root area is negative", Box::new(|m| m[46..50].copy_from_slice(&(-1f32).to_le_bytes()))),
    ];
    for (want, edit) in cases {
        let e = from_bytes(&reseal(&bytes, tag::META, |m| edit(m)), Path::new("m.otx")).unwrap_err().to_string();
        assert!(e.contains(want), "{want}: {e}");
    }
    // The same fields at their extremes are fine.
    let ok = reseal(&bytes, tag::META, |m| {
        m[37] = 1;
        m[24..28].copy_from_slice(&180f32.to_le_bytes());
        m[36] = crate::tree::MAX_DEPTH;
    });
    from_bytes(&ok, Path::new("m.otx")).unwrap();
}

#[test]
fn non_zero_flags_and_reserved_bytes_are_refused() {
    let bytes = to_bytes(&painted()).unwrap();
    let mut b = bytes.clone();
    b[12] = 1;
    let c = crc32fast::hash(&b[..20]);
    b[20..24].copy_from_slice(&c.to_le_bytes());
    let e = from_bytes(&b, Path::new("f.otx")).unwrap_err().to_string();
    assert!(e.contains("header flags 0x1"), "{e}");
    for r in 5..8 {
        let mut b = bytes.clone();
        b[24 + r] = 7;
        let c = crc32fast::hash(&b[24..24 + 28]);
        b[24 + 28..24 + 32].copy_from_slice(&c.to_le_bytes());
        let e = from_bytes(&b, Path::new("f.otx")).unwrap_err().to_string();
        assert!(e.contains("reserved bytes are not zero"), "{e}");
    }
}

#[cfg(unix)]
#[test]
fn save_writes_through_a_symlink_and_keeps_it() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("real.otx");
    let link = dir.path().join("link.otx");
    std::fs::write(&target, b"old").unwrap();
    std::os::unix::fs::symlink("real.otx", &link).unwrap();
    let t = painted();
    save(&t, &link).unwrap();
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link is still a link");
    assert_eq!(load(&target).unwrap().node_count(), t.node_count());
    // A dangling link: its target is created.
    let dangling = dir.path().join("dangling.otx");
    std::os::unix::fs::symlink("new.otx", &dangling).unwrap();
    save(&t, &dangling).unwrap();
    assert!(std::fs::symlink_metadata(&dangling).unwrap().file_type().is_symlink());
    assert_eq!(load(&dir.path().join("new.otx")).unwrap().node_count(), t.node_count());
}

#[cfg(unix)]
#[test]
fn save_refuses_to_replace_a_fifo_or_a_folder() {
    use std::os::unix::fs::FileTypeExt;
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.otx");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let link = dir.path().join("to-pipe.otx");
    std::os::unix::fs::symlink(&fifo, &link).unwrap();
    let t = painted();
    for p in [&fifo, &link] {
        let e = save(&t, p).unwrap_err().to_string();
        assert!(e.contains("not a regular file (a named pipe); refusing to replace it"), "{e}");
        assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo(), "the FIFO is still there");
    }
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let e = save(&t, &sub).unwrap_err().to_string();
    assert!(e.contains("not a regular file (a folder)"), "{e}");
    // Nothing but the FIFO, the link and the folder: no temporary file left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 3);
}

/// The trees the version-1 fixtures under `tests/data/` were written from (by the version-1
/// writer, commit of this test): the painted thin plate (rgb8, f32, rgba16f, normal-tagged
/// extras), the same with rgba8 and rgb16f channels, and a bake of a 16x16 noise texture.
fn fixture_trees() -> Vec<(&'static str, Octex)> {
    let mut all = vec![("v1-painted.otx", painted())];
    let m = thin_plate();
    let s = Surface::new(&m);
    let mut t = Octex::new(
        &s,
        vec![
            ChannelDesc { name: "a".into(), ty: ChannelType::Rgba8, default: [0.2, 0.4, 0.6, 0.8] },
            ChannelDesc { name: "h".into(), ty: ChannelType::Rgb16f, default: [1.5, -2.0, 1e-3, 1.0] },
        ],
    )
    .unwrap();
    for round in 0..3 {
        for n in leaves_of(&t) {
            let cell = t.cell_of(n);
            t.touch_children(n, &cell, &s).unwrap();
        }
        for (i, n) in leaves_of(&t).into_iter().enumerate() {
            let x = i as f32 * 0.37 + round as f32;
            if i % 2 == round % 2 {
                t.composite(n, Some(-Vec3::Z), 0, |_| [x.sin().abs(), 0.5, 0.25, 0.75]);
            }
            t.set_node_value(n, 1, [x, -x * 0.5, 65000.0, 1.0]);
        }
    }
    t.prune(&|_| 0.0);
    t.update_filtered();
    all.push(("v1-rgba8-rgb16f.otx", t));
    let mut px = Vec::new();
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    for _ in 0..16 * 16 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        px.extend_from_slice(&[(x >> 8) as u8, (x >> 16) as u8, (x >> 24) as u8, 255]);
    }
    let tex = crate::Texture2D::from_rgba8(16, 16, px).unwrap();
    let mut m = crate::mesh::builtin("square").unwrap();
    m.materials = vec![crate::Material { texture: Some(std::sync::Arc::new(tex)), ..crate::Material::default() }];
    m.triangle_materials = vec![0; m.triangles.len()];
    all.push(("v1-baked.otx", crate::bake::bake(&m, &crate::bake::BakeOptions::matched_resolution()).unwrap()));
    all
}

fn fixture_path(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

/// Writes the version-1 fixtures (run once, with the version-1 writer:
/// `cargo test -p octex --lib write_v1_fixtures -- --ignored`).
/// Writes the version-2 fixtures (`v2-*.otx`, from the same trees; run once, with the
/// version-2 writer of commit adc4ea1: `cargo test -p octex --lib write_v2_fixtures --
/// --ignored`).
#[test]
#[ignore]
fn write_v2_fixtures() {
    for (name, t) in fixture_trees() {
        let bytes = to_bytes(&t).unwrap();
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 2, "the writer writes version 2");
        std::fs::write(fixture_path(&name.replace("v1-", "v2-")), bytes).unwrap();
    }
}

#[test]
#[ignore]
fn write_v1_fixtures() {
    for (name, t) in fixture_trees() {
        let bytes = to_bytes(&t).unwrap();
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 1, "the writer writes version 1");
        std::fs::create_dir_all(fixture_path("")).unwrap();
        std::fs::write(fixture_path(name), bytes).unwrap();
    }
}

/// Files written by the version-1 writer still read, and give the very trees they were
/// written from: the same canonical bytes from today's writer, node for node the same
/// samples, normals and extras.
#[test]
fn version_1_files_still_read() {
    for (name, t) in fixture_trees() {
        let bytes = std::fs::read(fixture_path(name)).unwrap();
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 1, "{name} is a version-1 file");
        let u = from_bytes(&bytes, Path::new(name)).unwrap();
        u.validate().unwrap();
        assert_eq!(to_bytes(&u).unwrap(), to_bytes(&t).unwrap(), "{name}");
        assert_eq!(u.node_count(), t.node_count(), "{name}");
        assert!(u.stats().extra_samples == t.stats().extra_samples, "{name}");
    }
}

/// Writes the version-3 seeds of the `otx` fuzz target (`fuzz/seeds/otx/*-v3.otx`): the painted
/// thin plate, and a tree on one triangle, whose single-child share groups are stored in 8
/// bits (`cargo test -p octex --lib write_v3_fuzz_seeds -- --ignored`).
#[test]
#[ignore]
fn write_v3_fuzz_seeds() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/otx");
    let triangle = eight_bit_tree_on(&one_triangle(1.0), 4, |i| [(i % 7) as f32 / 7.0, 0.5, 0.25, 1.0]);
    for (name, t) in [("painted-v3.otx", painted()), ("triangle-v3.otx", triangle)] {
        let bytes = to_bytes(&t).unwrap();
        assert!(coarse_groups(&bytes).0 > 0 || name.starts_with("painted"));
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}

/// Files written by the version-2 writer still read, node for node the trees they were
/// written from (samples, normals, extras bit for bit; filtered samples within a step), and
/// today's writer gives the same bytes for them as for those trees.
#[test]
fn version_2_files_still_read() {
    for (name, t) in fixture_trees() {
        let name = name.replace("v1-", "v2-");
        let bytes = std::fs::read(fixture_path(&name)).unwrap();
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 2, "{name} is a version-2 file");
        let u = from_bytes(&bytes, Path::new(&name)).unwrap();
        u.validate().unwrap();
        assert_eq!(stored_values(&u), stored_values(&t), "{name}");
        assert!(filtered_steps(&t, &u) <= 1.0 + 1e-3, "{name}");
        assert_eq!(to_bytes(&u).unwrap(), to_bytes(&t).unwrap(), "{name}");
    }
}

/// The largest difference between the filtered samples of two trees of one shape, over every
/// node (breadth-first), channel and component, in steps of 1/255.
fn filtered_steps(a: &Octex, b: &Octex) -> f32 {
    let (mut qa, mut qb) = (vec![Octex::ROOT], vec![Octex::ROOT]);
    let (mut i, mut worst) = (0, 0.0f32);
    while i < qa.len() {
        for c in 0..a.channel_count() {
            let (va, vb) = (a.filtered_value(qa[i], c), b.filtered_value(qb[i], c));
            for k in 0..4 {
                worst = worst.max((va[k] - vb[k]).abs() * 255.0);
            }
        }
        qa.extend(a.children(qa[i]).map(|(_, c)| c));
        qb.extend(b.children(qb[i]).map(|(_, c)| c));
        i += 1;
    }
    worst
}

/// The mode bits of a version-3 AREA payload: how many share groups are coarse (8-bit), of
/// how many.
fn coarse_groups(bytes: &[u8]) -> (usize, usize) {
    let u = from_bytes(bytes, Path::new("x.otx")).unwrap();
    let mut order = vec![Octex::ROOT];
    let mut i = 0;
    while i < order.len() {
        order.extend(u.children(order[i]).map(|(_, c)| c));
        i += 1;
    }
    let groups = order.iter().filter(|&&n| u.is_split(n) && u.potential_mask(n) != 0).count();
    let area = section_raw(bytes, tag::AREA);
    let coarse = (0..groups).filter(|g| area[g / 8] >> (g % 8) & 1 != 0).count();
    (coarse, groups)
}

/// The decompressed payload of section `which`.
fn section_raw(bytes: &[u8], which: [u8; 4]) -> Vec<u8> {
    let mut pos = 24;
    while pos < bytes.len() {
        let h = &bytes[pos..pos + 32];
        let stored_len = u64::from_le_bytes(h[16..24].try_into().unwrap()) as usize;
        if h[..4] == which {
            return zstd::bulk::decompress(&bytes[pos + 32..pos + 32 + stored_len], 1 << 30).unwrap();
        }
        pos += 32 + stored_len;
    }
    panic!("no section {which:?}")
}

/// A tree of 8-bit channels only (rgb8, rgba8) whose leaves hold `value(i)`, split `rounds`
/// times (every other leaf after the first round) on the thin plate.
fn eight_bit_tree(rounds: usize, value: impl Fn(usize) -> [f32; 4]) -> Octex {
    eight_bit_tree_on(&thin_plate(), rounds, value)
}

/// As [`eight_bit_tree`], on mesh `m`.
fn eight_bit_tree_on(m: &crate::mesh::Mesh, rounds: usize, value: impl Fn(usize) -> [f32; 4]) -> Octex {
    let s = Surface::new(m);
    let mut t = Octex::new(
        &s,
        vec![
            ChannelDesc::color("diffuse", [1.0; 3]),
            ChannelDesc { name: "mask".into(), ty: ChannelType::Rgba8, default: [0.0, 0.0, 0.0, 1.0] },
        ],
    )
    .unwrap();
    for r in 0..rounds {
        for (k, n) in leaves_of(&t).into_iter().enumerate() {
            if r == 0 || k % 2 == 0 {
                let cell = t.cell_of(n);
                t.touch_children(n, &cell, &s).unwrap();
            }
        }
    }
    for (i, n) in leaves_of(&t).into_iter().enumerate() {
        t.set_node_value(n, 0, value(i));
        t.set_node_value(n, 1, value(i + 7));
    }
    t.update_filtered();
    t
}

/// Version 3 stores a split node's area shares in 8 bits exactly where that loses nothing (a
/// single potential child, or shares that are multiples of 257), in 16 bits elsewhere: the
/// loaded tree's samples are the saved tree's bit for bit, its filtered samples within a step
/// (1/255) of the saved tree's, and writing it again gives the same bytes. The count of coarse
/// groups is checked against the tree itself (single-child groups, and a share edited to be
/// exact).
#[test]
fn coarse_area_shares_lose_nothing() {
    let noise = |i: usize| {
        let y = (i as u32 ^ 0x5bd1_e995).wrapping_mul(0x9e37_79b9).rotate_left(13).wrapping_mul(0x85eb_ca6b);
        let v = (y >> 16) as f32 / 65535.0;
        [v, 1.0 - v, (v * 7.0).fract(), 1.0]
    };
    let (noisy, triangle) = (eight_bit_tree(4, noise), eight_bit_tree_on(&one_triangle(1.0), 6, noise));
    let mut coarse_seen = 0;
    for (name, t) in [("noisy", noisy), ("painted", painted()), ("triangle", triangle)] {
        let bytes = to_bytes(&t).unwrap();
        let u = from_bytes(&bytes, Path::new(name)).unwrap();
        u.validate().unwrap();
        assert_eq!(stored_values(&u), stored_values(&t), "{name}");
        let steps = filtered_steps(&t, &u);
        assert!(steps <= 1.0 + 1e-3, "{name}: filtered samples {steps} steps apart");
        assert_eq!(to_bytes(&u).unwrap(), bytes, "{name}: canonical bytes");
        let mut order = vec![Octex::ROOT];
        let mut i = 0;
        while i < order.len() {
            order.extend(u.children(order[i]).map(|(_, c)| c));
            i += 1;
        }
        let single = order.iter().filter(|&&n| u.is_split(n) && u.potential_mask(n).count_ones() == 1).count();
        let (coarse, groups) = coarse_groups(&bytes);
        assert!(coarse >= single && coarse < groups, "{name}: {coarse} coarse of {groups}, {single} single");
        coarse_seen += coarse;
    }
    assert!(coarse_seen > 0, "some groups are coarse");
}

/// Version 3 AREA payloads that lie are refused with a format error naming AREA: 8-bit shares
/// adding up to more than 255, mode bits past the last group, a size that disagrees with the
/// mode bits, too few bytes for the mode bits.
#[test]
fn corrupt_version_3_area_is_refused() {
    let t = painted();
    let bytes = to_bytes(&t).unwrap();
    // The share groups' sizes (potential children of split nodes, breadth-first).
    let mut order = vec![Octex::ROOT];
    let mut i = 0;
    while i < order.len() {
        order.extend(t.children(order[i]).map(|(_, c)| c));
        i += 1;
    }
    let ks: Vec<usize> = order
        .iter()
        .filter(|&&n| t.is_split(n) && t.potential_mask(n) != 0)
        .map(|&n| t.potential_mask(n).count_ones() as usize)
        .collect();
    let groups = ks.len();
    assert!(groups % 8 != 0 && ks.iter().any(|&k| k >= 3), "{ks:?}");
    let modes = groups.div_ceil(8);
    // Every group coarse, every share 255: the right size, but groups of 3 or more shares go
    // over the whole.
    let mut all_coarse = vec![0xffu8; modes];
    all_coarse[modes - 1] = (1u8 << (groups % 8)) - 1;
    all_coarse.extend(ks.iter().flat_map(|&k| vec![255u8; k - 1]));
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("add up to", reseal(&bytes, tag::AREA, |r| *r = all_coarse.clone())),
        ("past the last share group", reseal(&bytes, tag::AREA, |r| r[modes - 1] |= 0x80)),
        (
            "the mode bits imply",
            reseal(&bytes, tag::AREA, |r| {
                r.pop();
            }),
        ),
        ("too few", reseal(&bytes, tag::AREA, |r| r.truncate(modes - 1))),
    ];
    for (want, b) in cases {
        match from_bytes(&b, Path::new("c.otx")) {
            Err(crate::Error::Format { reason, .. }) => {
                assert!(reason.contains("AREA") && reason.contains(want), "{want}: {reason}")
            }
            other => panic!("{want}: {other:?}"),
        }
    }
}

/// Every stored sample of `t`, node by node in breadth-first order: masks, primary samples of
/// every channel (raw bytes), normal codes, extras.
fn stored_values(t: &Octex) -> Vec<Vec<u8>> {
    let mut order = vec![Octex::ROOT];
    let mut i = 0;
    while i < order.len() {
        let n = order[i];
        order.extend(t.children(n).map(|(_, c)| c));
        i += 1;
    }
    order
        .iter()
        .map(|&n| {
            let mut v = vec![t.potential_mask(n), t.child_mask(n), t.holds_sample(n) as u8];
            if t.holds_sample(n) {
                for (c, ch) in t.channels().iter().enumerate() {
                    let mut out = vec![0u8; ch.ty.bytes()];
                    t.raw_primary(n, c, &mut out);
                    v.extend_from_slice(&out);
                }
                v.push(t.primary_normal_code(n));
            }
            for (code, rec) in t.raw_extras(n) {
                v.push(code);
                v.extend_from_slice(rec);
            }
            v
        })
        .collect()
}

/// Version 3 is lossless for samples: every sample of every channel type (rgb8, rgba8, rgb16f,
/// rgba16f, f32), normal codes and extras come back bit for bit, on painted and baked trees,
/// compared node by node (not through the writer).
#[test]
fn version_3_round_trips_every_sample_bit_for_bit() {
    for (name, t) in fixture_trees() {
        let bytes = to_bytes(&t).unwrap();
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), VERSION);
        assert_eq!(VERSION, 3);
        let u = from_bytes(&bytes, Path::new(name)).unwrap();
        let (a, b) = (stored_values(&t), stored_values(&u));
        assert_eq!(a.len(), b.len(), "{name}");
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "{name}: node {k}");
        }
    }
    let types: Vec<ChannelType> =
        fixture_trees().iter().flat_map(|(_, t)| t.channels().into_iter().map(|c| c.ty)).collect();
    for ty in ChannelType::ALL {
        assert!(types.contains(&ty), "{ty:?} is covered");
    }
}

/// Every input the comparison below reads: the fixtures of every version, the fuzz seeds,
/// and trees written by today's writer.
fn comparison_inputs() -> Vec<(String, Vec<u8>)> {
    let mut all = Vec::new();
    for dir in [fixture_path(""), Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/otx")] {
        let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
        files.sort();
        for p in files.into_iter().filter(|p| p.extension().is_some_and(|e| e == "otx")) {
            all.push((p.display().to_string(), std::fs::read(&p).unwrap()));
        }
    }
    for (name, t) in fixture_trees() {
        all.push((format!("{name} as written today"), to_bytes(&t).unwrap()));
    }
    let triangle = eight_bit_tree_on(&one_triangle(1.0), 4, |i| [(i % 7) as f32 / 7.0, 0.5, 0.25, 1.0]);
    all.push(("8-bit triangle".into(), to_bytes(&triangle).unwrap()));
    all
}

/// The reader and the reader it replaced (`read_reference.rs`) on the same bytes: the same
/// tree (`==`, every array and map of it) or the same error.
fn assert_same_as_reference(name: &str, bytes: &[u8]) {
    let budget = crate::memory::max_memory();
    let new = from_bytes_with_budget(bytes, Path::new("c.otx"), budget);
    let old = super::read_reference::from_bytes_reference(bytes, Path::new("c.otx"), budget);
    match (new, old) {
        (Ok(a), Ok(b)) => assert!(a == b, "{name}: the trees differ"),
        (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{name}"),
        (a, b) => panic!("{name}: new {:?}, reference {:?}", a.map(|_| "a tree"), b.map(|_| "a tree")),
    }
}

/// The loader rebuilt for speed (issue 13: slots built page by page in parallel, filtered
/// samples computed only where a node has children or extras) gives exactly what the former
/// loader gives, on every fixture and seed and on edits of each section's uncompressed
/// bytes (re-sealed, so that the checksums pass and the consistency checks, the tree walk
/// and the filter pass see them): byte flips at spread positions and truncations.
#[test]
fn the_loader_gives_what_the_former_loader_gives() {
    let mut cases = 0;
    for (name, bytes) in comparison_inputs() {
        assert_same_as_reference(&name, &bytes);
        cases += 1;
        if bytes.len() > 64 << 10 {
            continue;
        }
        for tag in [tag::META, tag::CHAN, tag::TREE, tag::AREA, tag::SMPL, tag::TAGS] {
            let raw = section_raw(&bytes, tag);
            let step = (raw.len() / 48).max(1);
            for at in (0..raw.len()).step_by(step) {
                for flip in [0x01u8, 0x80, 0xff] {
                    let edited = reseal(&bytes, tag, |r| r[at] ^= flip);
                    assert_same_as_reference(&format!("{name}: {} byte {at} ^ {flip:#x}", tag_name(&tag)), &edited);
                    cases += 1;
                }
            }
            for cut in [1, 2, 3, raw.len() / 2] {
                if cut <= raw.len() {
                    let edited = reseal(&bytes, tag, |r| r.truncate(r.len() - cut));
                    assert_same_as_reference(&format!("{name}: {} less {cut} bytes", tag_name(&tag)), &edited);
                    cases += 1;
                }
            }
        }
    }
    assert!(cases > 1000, "{cases} cases");
}

fn tag_name(t: &[u8; 4]) -> String {
    String::from_utf8_lossy(t).into_owned()
}

/// The same on a large file (the baked spider's, say):
/// `OCTEX_OTX_COMPARE=spider.otx cargo test -p octex --lib --release large_file_loads_as_before -- --ignored`.
#[test]
#[ignore]
fn large_file_loads_as_before() {
    let path = std::env::var("OCTEX_OTX_COMPARE").expect("OCTEX_OTX_COMPARE: the .otx file to compare");
    assert_same_as_reference(&path, &std::fs::read(&path).unwrap());
}

/// What the loader relies on to give a leaf its primary sample's bytes as its filtered
/// sample: the filtered value of a lone sample is its decoded value, encoded again, and that
/// gives back the stored bytes for every finite sample of every type (exhaustively for the
/// 8-bit and half-float components; f32 is stored as its bits).
#[test]
fn a_lone_samples_filtered_value_is_its_own_bytes() {
    let back = |ty: ChannelType, b: &[u8]| {
        let mut out = vec![0u8; b.len()];
        ty.encode(ty.decode(b), &mut out);
        out
    };
    for v in 0..=255u8 {
        assert_eq!(back(ChannelType::Rgb8, &[v, 255 - v, v / 2]), [v, 255 - v, v / 2]);
        assert_eq!(back(ChannelType::Rgba8, &[v, 255 - v, v / 2, v ^ 0x55]), [v, 255 - v, v / 2, v ^ 0x55]);
    }
    let mut finite = 0;
    for bits in 0..=u16::MAX {
        let h = bits.to_le_bytes();
        let s: Vec<u8> = [h, (!bits).to_le_bytes(), h, h].concat();
        if !ChannelType::Rgba16f.stored_is_finite(&s) {
            continue;
        }
        finite += 1;
        assert_eq!(back(ChannelType::Rgba16f, &s), s, "{bits:#06x}");
        assert_eq!(back(ChannelType::Rgb16f, &s[..6]), &s[..6], "{bits:#06x}");
    }
    assert!(finite > 60000, "{finite}");
    let mut x = 0x2545_f491_4f6c_dd1du64;
    for i in 0..100_000u32 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let v = if i < 4 {
            [0.0f32, -0.0, f32::MIN_POSITIVE / 4.0, f32::MAX][i as usize]
        } else {
            f32::from_bits(x as u32)
        };
        if v.is_finite() {
            assert_eq!(back(ChannelType::F32, &v.to_le_bytes()), v.to_le_bytes());
        }
    }
}

/// A loaded painted tree's derived side data (each node's direction, the side records of
/// thin parts), computed by the loader a level at a time on every core, is what the filter
/// pass computes from scratch, node by node, on the same tree.
#[test]
fn loaded_directions_and_sides_are_the_filter_passes() {
    let t = painted();
    let u = from_bytes(&to_bytes(&t).unwrap(), Path::new("p.otx")).unwrap();
    let sides = u.dir_filtered.iter().count();
    assert!(sides > 10, "{sides} nodes with side records");
    assert!(u.dirs.iter().filter(|&&d| d != crate::tree::normal::UNTAGGED).count() > 10);
    let mut again = u.clone();
    again.rebuild_filtered();
    assert!(again.dirs == u.dirs, "directions");
    assert!(again.dir_filtered == u.dir_filtered, "side records");
}
