//! The paper's section 8: octex against the UV texture on the same model, with the same
//! renderer at 4 samples per pixel: render time, memory, file size and picture.

use std::collections::BTreeSet;
use std::time::Instant;

use octex::bake::{bake, BakeOptions};
use octex::Limits;
use octex_render::image::{display_values, eroded_mask, psnr};
use octex_render::{render, OctexTexturing, RenderMesh, RenderOptions, UvTextures};

use crate::report::{Figure, Section, Table};
use crate::section7::{png_bytes, Square};
use crate::timing::interleaved_min;
use crate::{Ctx, DemoError};

pub(crate) fn run(ctx: &Ctx<'_>, square: &Square) -> Result<Section, DemoError> {
    let spider = ctx.shared_model("spider/spider.obj");
    let (mesh, name) = match &spider {
        Some(p) => {
            (octex::mesh::load(p)?, "the spider (../shared/models/spider: 5 materials, JPEG textures)".to_string())
        }
        None => (
            square.mesh.clone(),
            format!("the {0}x{0} random-texel square (the shared spider was not found)", square.side),
        ),
    };
    // The quick run bakes coarser: fewer nodes, the same comparison.
    let limits = if ctx.quick { Limits { max_depth: 10, ..Limits::default() } } else { Limits::default() };
    let t0 = Instant::now();
    // The paper's bake, of matching resolution (as section 7).
    let tree = bake(&mesh, &BakeOptions { limits, ..BakeOptions::matched_resolution() })?;
    let bake_s = t0.elapsed().as_secs_f64();
    let stats = tree.stats();
    let packed = tree.pack();
    let file = octex::io::to_bytes(&tree)?;
    drop(tree);

    let rm = RenderMesh::from_mesh(&mesh)?;
    let (w, h) = if ctx.quick { (512, 384) } else { (1024, 768) };
    let camera = octex_render::camera::frame_bounds(&rm.bounds(), w, h);
    let uv = UvTextures::new(&mesh.materials);
    let oct = OctexTexturing::new(&packed);
    let opts = RenderOptions::default();
    let (uv_frame, _) = render(&rm, &camera, &uv, &opts)?;
    let (oct_frame, _) = render(&rm, &camera, &oct, &opts)?;
    uv_frame.save(&ctx.out.join("section8-uv.png"))?;
    oct_frame.save(&ctx.out.join("section8-octex.png"))?;
    // The first renders succeeded with these inputs, so the timed ones do too.
    let (mut uv_ok, mut oct_ok) = (true, true);
    let times = interleaved_min(
        ctx.rounds(5),
        &mut [&mut || uv_ok &= render(&rm, &camera, &uv, &opts).is_ok(), &mut || {
            oct_ok &= render(&rm, &camera, &oct, &opts).is_ok()
        }],
    );
    if !(uv_ok && oct_ok) {
        return Err(octex::Error::InvalidParameter("a timed render failed after the first succeeded".into()).into());
    }
    let mask = eroded_mask(&oct_frame, 0.999, 2);
    let db = psnr(&display_values(&oct_frame), &display_values(&uv_frame), &mask);

    // The 2D side: every distinct texture, in memory as RGB8 with MIP chains, on disk as
    // lossless PNG (the paper compares losslessly compressed files) and as the model's own files.
    let mut seen = BTreeSet::new();
    let (mut mem2d, mut png2d, mut src2d) = (0usize, 0usize, 0u64);
    for m in &mesh.materials {
        let Some(t) = &m.texture else { continue };
        if !seen.insert(std::sync::Arc::as_ptr(t) as usize) {
            continue;
        }
        mem2d += crate::section7::rgb8_with_mips(t);
        png2d += png_bytes(t)?.len();
        if let Some(p) = &m.texture_path {
            src2d += std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        }
    }

    let mut s = Section::new("section8", "Section 8: octex against the UV texture, same model, same renderer");
    s.text.push(format!(
        "The model is {name}, baked into an octex (depth {}, {} nodes, in {bake_s:.1} s) and rendered {w}x{h} at 4 \
         samples per pixel by the same software renderer, once with the octex and once with the model's own \
         mipmapped UV textures (trilinear). Times are the fastest of {} interleaved renders on all cores. The \
         paper measured 1.68x the render time and 4.0x the file size (7.4 MB against 1.85 MB, both lossless).",
        stats.max_depth,
        stats.nodes,
        ctx.rounds(5)
    ));
    let mut t =
        Table::new("Octex against the 2D texture", &["", "octex", "2D texture", "octex / 2D", "paper, octex / 2D"]);
    t.row("render, seconds", &[times[1], times[0], times[1] / times[0], 1.68]).row(
        "file, bytes (lossless: .otx against PNG)",
        &[file.len() as f64, png2d as f64, file.len() as f64 / png2d as f64, 4.0],
    );
    s.tables.push(t);
    let mut t = Table::new("Also measured", &["", "octex", "2D texture", "octex / 2D"]);
    t.row(
        "memory, bytes (packed octex; RGB8 textures with MIP chains)",
        &[packed.memory_bytes() as f64, mem2d as f64, packed.memory_bytes() as f64 / mem2d as f64],
    );
    if src2d > 0 {
        t.row(
            "file, bytes (.otx against the model's own image files)",
            &[file.len() as f64, src2d as f64, file.len() as f64 / src2d as f64],
        );
    }
    s.tables.push(t);
    let mut t = Table::new("Picture", &["", "value"]);
    t.row("PSNR of the octex render against the UV render, dB (away from silhouettes)", &[db])
        .row("pixels compared", &[mask.iter().filter(|&&m| m).count() as f64]);
    s.tables.push(t);
    s.figures.push(Figure { file: "section8-uv.png".into(), caption: "UV textures (the 2D baseline)".into() });
    s.figures.push(Figure { file: "section8-octex.png".into(), caption: "The octex baked from them".into() });
    Ok(s)
}
