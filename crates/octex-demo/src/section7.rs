//! The paper's section 7: a square textured with random texels, baked; and the same square
//! all white but for one texel.

use std::sync::Arc;
use std::time::Instant;

use image::ImageEncoder;
use octex::bake::{bake, BakeOptions};
use octex::{mesh, Material, Mesh, Octex, PackedOctex, Texture2D};

use crate::report::{Figure, Section, Table};
use crate::{plot, Ctx, DemoError, Rng};

/// The baked square, kept for the sections that compare lookups and renders on it.
pub(crate) struct Square {
    /// The square with its texture as a UV material.
    pub mesh: Mesh,
    /// The texture.
    pub texture: Texture2D,
    /// The bake, packed.
    pub packed: PackedOctex,
    /// Texels per side.
    pub side: usize,
}

/// Random RGB texels (opaque), the same on every run.
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut r = Rng::new(seed);
    (0..n * n)
        .flat_map(|_| {
            let x = r.next_u64();
            [(x >> 24) as u8, (x >> 32) as u8, (x >> 40) as u8, 255]
        })
        .collect()
}

fn textured_square(texture: &Texture2D) -> Result<Mesh, DemoError> {
    let mut m = mesh::builtin("square")?;
    m.materials =
        vec![Material { name: "texture".into(), texture: Some(Arc::new(texture.clone())), ..Material::default() }];
    m.triangle_materials = vec![0; m.triangles.len()];
    Ok(m)
}

/// The lossless PNG of a texture's RGB texels.
pub(crate) fn png_bytes(t: &Texture2D) -> Result<Vec<u8>, DemoError> {
    let (w, h) = t.level_size(0);
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for y in 0..h {
        for x in 0..w {
            let c = t.texel(0, x, y);
            rgb.extend_from_slice(&c[..3]);
        }
    }
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&rgb, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| octex::Error::InvalidParameter(format!("PNG encoding: {e}")))?;
    Ok(png)
}

/// Bytes of an RGB8 texture with its whole MIP chain (the 2D baseline's memory).
pub(crate) fn rgb8_with_mips(t: &Texture2D) -> usize {
    (0..t.levels())
        .map(|l| {
            let (w, h) = t.level_size(l);
            (w * h * 3) as usize
        })
        .sum()
}

fn leaves_per_depth(t: &Octex) -> Vec<usize> {
    let mut v = t.stats().leaves_per_depth;
    while v.len() > 1 && v.last() == Some(&0) {
        v.pop();
    }
    v
}

pub(crate) fn run(ctx: &Ctx<'_>) -> Result<(Section, Square), DemoError> {
    let n = if ctx.quick { 512 } else { 1024 };
    let texture = Texture2D::from_rgba8(n as u32, n as u32, noise(n, 0x2545_f491_4f6c_dd1d))?;
    let square = textured_square(&texture)?;
    let t0 = Instant::now();
    // The paper's bake: leaves of about a texel, no refinement for fidelity.
    let tree = bake(&square, &BakeOptions::matched_resolution())?;
    let bake_s = t0.elapsed().as_secs_f64();
    let st = tree.stats();
    let packed = tree.pack();
    let file = octex::io::to_bytes(&tree)?;
    let png = png_bytes(&texture)?;
    let mem2d = rgb8_with_mips(&texture);

    let mut s = Section::new("section7", "Section 7: the random-texel square and the single texel");
    s.text.push(format!(
        "A {n}x{n} texture of random texels on a square, baked (`octex bake`) until every cell is at most 1.5 \
         texels across or its texels agree. The paper reasons about a 1024x1024 texture: a million leaves, about a \
         third as many parents (each has 4 potential children on a flat square) and no colour in the parents; \
         its simple pointer tree adds 5.3 MB of pointers to the 3 MB of colour. Paper figures below are scaled \
         to {n}x{n} texels where they count texels.",
    ));
    let texels = (n * n) as f64;
    let mut t = Table::new("The random-texel square", &["", "octex", "paper"]);
    t.row("leaves", &[st.leaves as f64, texels])
        .row("parents", &[st.parents as f64, (texels - 1.0) / 3.0])
        .row("parents per leaf", &[st.parents as f64 / st.leaves as f64, 1.0 / 3.0])
        .row("children per parent", &[st.avg_children_per_parent, 4.0])
        .row("bytes per leaf, packed", &[packed.memory_bytes() as f64 / st.leaves as f64, 8.3]);
    s.tables.push(t);
    let mut t = Table::new("Memory and files of the random-texel square", &["", "bytes", "per texel", "octex / 2D"]);
    t.row("2D RGB8 texture with its MIP chain", &[mem2d as f64, mem2d as f64 / texels, 1.0])
        .row(
            "octex, packed (rendering form)",
            &[
                packed.memory_bytes() as f64,
                packed.memory_bytes() as f64 / texels,
                packed.memory_bytes() as f64 / mem2d as f64,
            ],
        )
        .row(
            "octex, editable (painting form)",
            &[st.memory.total() as f64, st.memory.total() as f64 / texels, st.memory.total() as f64 / mem2d as f64],
        )
        .row("file: PNG of the texture", &[png.len() as f64, png.len() as f64 / texels, 1.0])
        .row("file: .otx", &[file.len() as f64, file.len() as f64 / texels, file.len() as f64 / png.len() as f64]);
    s.tables.push(t);
    let mut t = Table::new("Baking the random-texel square", &["", "value"]);
    t.row("seconds", &[bake_s]).row("nanoseconds per texel", &[bake_s * 1e9 / texels]);
    s.tables.push(t);

    // One texel of another colour in a white texture.
    let mut one = vec![255u8; n * n * 4];
    let (x, y) = (n * 517 / 1024, n * 301 / 1024);
    one[(y * n + x) * 4..(y * n + x) * 4 + 3].copy_from_slice(&[0, 0, 0]);
    let one_tex = Texture2D::from_rgba8(n as u32, n as u32, one)?;
    let one_tree = bake(&textured_square(&one_tex)?, &BakeOptions::matched_resolution())?;
    let os = one_tree.stats();
    let one_packed = one_tree.pack();
    let depth = (n as f64).log2();
    let mut t = Table::new("All white but one texel", &["", "octex", "paper"]);
    t.row("leaves", &[os.leaves as f64, 1.0])
        .row("parents", &[os.parents as f64, depth])
        .row("deepest level", &[os.max_depth as f64, depth])
        .row("bytes, packed", &[one_packed.memory_bytes() as f64, 50.0])
        .row("bytes, .otx file", &[octex::io::to_bytes(&one_tree)?.len() as f64, 50.0]);
    s.tables.push(t);
    s.text.push(format!(
        "The single texel: the paper counts one leaf and {depth:.0} parents, the chain down to the texel, with the \
         rest of each level standing in its parent. An octex leaf is a cube, not a texel: the root cube holds the \
         square with a margin, so cells are not aligned with texels and the texel straddles up to four cells of \
         the finest level; every cell that overlaps it and every parent on the way keeps a child for it, and each \
         parent keeps its potential children that hold only white in itself. That is why this octex has {} \
         leaves and {} parents, still {} bytes against the 2D texture's {} (RGB8 with MIP chain).",
        os.leaves,
        os.parents,
        one_packed.memory_bytes(),
        rgb8_with_mips(&one_tex)
    ));

    let lpd = leaves_per_depth(&tree);
    plot::bars(
        &ctx.out.join("section7-leaves-per-depth.svg"),
        "Random-texel square: leaves per depth",
        "depth",
        "leaves",
        &lpd,
    )?;
    let lpd1 = leaves_per_depth(&one_tree);
    plot::bars(&ctx.out.join("section7-single-texel.svg"), "One texel: leaves per depth", "depth", "leaves", &lpd1)?;
    s.figures.push(Figure {
        file: "section7-leaves-per-depth.svg".into(),
        caption: "Leaves per depth of the random-texel square (log scale)".into(),
    });
    s.figures.push(Figure {
        file: "section7-single-texel.svg".into(),
        caption: "Leaves per depth of the single-texel square (log scale)".into(),
    });
    let sq = Square { mesh: square, texture, packed, side: n };
    Ok((s, sq))
}
