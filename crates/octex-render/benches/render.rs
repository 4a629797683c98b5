//! Render benchmarks: the same scene (the spider, baked from its UV textures) drawn with
//! octex lookups and with the 2D baseline, and octex render time against node count.
//!
//! `cargo bench -p octex-render --bench render` (criterion). The image is 1024 x 768 at 4
//! samples per pixel, as in the paper's comparison; `octex render --stats` at
//! 1024 x 768 gives the report's figures (see the crate README).

#![allow(missing_docs)] // criterion_group! generates an undocumented function.

use criterion::{criterion_group, criterion_main, Criterion};
use octex_render::camera::frame_bounds;
use octex_render::{render, OctexTexturing, RenderMesh, RenderOptions, UvTextures};

fn spider() -> octex::Mesh {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/models/spider/spider.obj");
    octex::mesh::load_model(path).expect("spider model")
}

fn bench(c: &mut Criterion) {
    let mesh = spider();
    let rm = RenderMesh::from_mesh(&mesh).unwrap();
    let cam = frame_bounds(&rm.bounds(), 1024, 768);
    let opts = RenderOptions::default();
    let mut g = c.benchmark_group("spider_1024x768_4spp");
    g.sample_size(10);
    let uv = UvTextures::new(&mesh.materials);
    g.bench_function("uv", |b| b.iter(|| render(&rm, &cam, &uv, &opts).unwrap()));
    for depth in [8u8, 10, 12] {
        let bake = octex::bake::BakeOptions {
            limits: octex::Limits { max_depth: depth, ..Default::default() },
            ..Default::default()
        };
        let packed = octex::bake::bake(&mesh, &bake).unwrap().pack();
        let tex = OctexTexturing::new(&packed);
        let name = format!("octex_depth{depth}_{}nodes", packed.node_count());
        g.bench_function(name, |b| b.iter(|| render(&rm, &cam, &tex, &opts).unwrap()));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
