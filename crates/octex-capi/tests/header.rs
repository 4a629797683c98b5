//! include/octex.h is what cbindgen makes of this crate now (regenerate with
//! `OCTEX_BLESS=1 cargo test -p octex-capi --test header`).

use std::path::Path;

#[test]
fn the_committed_header_is_current() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen reads the crate")
        .write(&mut out);
    let generated = String::from_utf8(out).unwrap();
    let header = dir.join("../../include/octex.h");
    if std::env::var_os("OCTEX_BLESS").is_some() {
        std::fs::write(&header, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&header).unwrap_or_default();
    assert!(
        committed == generated,
        "include/octex.h is stale: run OCTEX_BLESS=1 cargo test -p octex-capi --test header"
    );
    for f in [
        "octex_mesh_load",
        "octex_open",
        "octex_close",
        "octex_channel_index",
        "octex_sample",
        "octex_info_json",
        "octex_last_error",
    ] {
        assert!(generated.contains(&format!("{f}(")), "{f} in the header");
    }
}
