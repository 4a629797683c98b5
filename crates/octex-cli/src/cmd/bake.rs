//! `octex bake`: a UV-textured model into an octex of matching detail.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use octex::bake::{bake_unfiltered, BakeOptions};
use octex::Texture2D;

/// Arguments of `octex bake`.
#[derive(clap::Args)]
pub struct Args {
    /// The model: a mesh file with UVs and textures, or builtin:NAME.
    pub model: String,
    /// Where to write the .otx file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The texture image, for a model whose file names none (PLY, OFF, STL, builtins).
    #[arg(long)]
    pub texture: Option<PathBuf>,
    /// Texels within this much (0..1 per component) count as equal; 0 = exactly.
    #[arg(long, default_value_t = 0.0)]
    pub epsilon: f32,
    /// Deepest level to create (at most the tree's limit, 20, which painting also stops at).
    #[arg(long, default_value_t = octex::tree::MAX_DEPTH)]
    pub max_depth: u8,
    /// The channel baked into, NAME:TYPE[=DEFAULT] (default diffuse:rgb8=1,1,1). Colour types
    /// take the texture's colour; an f32 channel takes the mean of red, green and blue (the
    /// grey of a greyscale map, such as a roughness or height map). DEFAULT is the value
    /// erasing returns to.
    #[arg(long, value_name = "NAME:TYPE[=DEFAULT]")]
    pub channel: Option<String>,
    /// Most nodes to create.
    #[arg(long, default_value_t = octex::tree::DEFAULT_MAX_NODES)]
    pub max_nodes: usize,
    /// Refine until the texels centred in each leaf spread at most STEPS/255 (per component):
    /// cells are split down to a quarter texel where they do not, and leaves take the texels
    /// centred in them (the spider: 41.9 dB at its texel centres at the default 12, 2.6
    /// leaves per texel). `off`: the paper's resolution-matched bake, leaves of about a texel
    /// holding the bilinear mean (the spider: 28.1 dB, 1.5 leaves per texel). A glTF `octex
    /// export` wrote bakes back with `off` unless this is given: its texels are samples of
    /// the exported octex's cells, which the unrefined bake recovers.
    #[arg(long, value_name = "STEPS|off", value_parser = parse_tolerance)]
    pub texel_tolerance: Option<Tolerance>,
    /// Refine until every texel centre reads its own texel back (--texel-tolerance 2: the
    /// spider at 51.5 dB, 1.3 times the nodes of the default).
    #[arg(long, conflicts_with = "texel_tolerance")]
    pub exact_texels: bool,
}

/// A `--texel-tolerance`: 1/255 steps, or none.
#[derive(Clone, Copy, Debug)]
pub struct Tolerance(Option<f32>);

fn parse_tolerance(s: &str) -> Result<Tolerance, String> {
    if s.eq_ignore_ascii_case("off") {
        return Ok(Tolerance(None));
    }
    match s.parse::<f32>() {
        Ok(v) if (0.0..=255.0).contains(&v) => Ok(Tolerance(Some(v / 255.0))),
        _ => Err(format!("{s:?}: a number of 1/255 steps from 0 to 255, or off")),
    }
}

/// Runs `octex bake`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.epsilon >= 0.0 && args.epsilon <= 1.0) {
        anyhow::bail!("--epsilon must be between 0 and 1, got {}", args.epsilon);
    }
    let channel = match &args.channel {
        Some(spec) => super::parse_channels(std::slice::from_ref(spec))?.remove(0),
        None => octex::ChannelDesc::color("diffuse", [1.0; 3]),
    };
    if args.max_depth > octex::tree::MAX_DEPTH {
        anyhow::bail!(
            "--max-depth {}: must be at most {} (the deepest level paint reaches)",
            args.max_depth,
            octex::tree::MAX_DEPTH
        );
    }
    let mut mesh = super::load_model(&args.model)?;
    // A texture the model names but that did not load would bake as its plain material
    // colour: an error, not a warning and a wrong result.
    if args.texture.is_none() {
        if let Some(m) = mesh.materials.iter().find(|m| m.texture.is_none() && m.texture_path.is_some()) {
            let path = m.texture_path.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
            anyhow::bail!("{}: texture {path} could not be loaded (see the warning above)", args.model);
        }
    }
    if let Some(path) = &args.texture {
        super::files::check_input(path)?;
        let tex = Texture2D::load(path)?;
        mesh.set_texture(Arc::new(tex), Some(path.clone()))?;
    } else if !mesh.materials.iter().any(|m| m.texture.is_some()) {
        eprintln!("note: {} has no texture; baking its material colours (use --texture IMAGE)", args.model);
    }
    // The bake and its fidelity read level 0 of each texture only.
    drop_mips(&mut mesh);
    let start = Instant::now();
    // A glTF `octex export` wrote holds texels sampled at their centres: read them so,
    // and the bake gives the exported octex back. An explicit --texture is another image.
    let texel_centres = args.texture.is_none() && written_by_octex_export(&args.model);
    let opts = BakeOptions {
        channel,
        epsilon: args.epsilon,
        limits: octex::Limits { max_depth: args.max_depth, max_nodes: args.max_nodes, frozen: false },
        texel_centres,
        texel_tolerance: match (args.exact_texels, args.texel_tolerance) {
            (true, _) => Some(octex::bake::EXACT_TEXEL_TOLERANCE),
            (false, Some(t)) => t.0,
            (false, None) if texel_centres => None,
            (false, None) => Some(octex::bake::DEFAULT_TEXEL_TOLERANCE),
        },
        ..BakeOptions::default()
    };
    let (unfiltered, report) = bake_unfiltered(&mesh, &opts).with_context(|| format!("cannot bake {}", args.model))?;
    let refined = start.elapsed();
    // The fidelity is measured before the filtered samples are computed and the file saved,
    // so that the model and its textures are freed before those take their memory (the
    // peak of a 4096^2 atlas's bake was there).
    let fidelity = mesh.materials.iter().any(|m| m.texture.is_some()).then(|| unfiltered.texel_fidelity(&mesh, 0));
    drop(mesh);
    // What the bake freed lies between the tree's pages: given back first.
    octex::memory::release_free_memory();
    let start = Instant::now();
    let t = unfiltered.finish();
    let baked = refined + start.elapsed();
    let start = Instant::now();
    super::save(&t, &args.output)?;
    let seconds = (baked + start.elapsed()).as_secs_f64();
    let s = t.stats();
    println!(
        "baked {} into {} (channel {}): {} nodes ({} leaves, {} parents, depth {}, {:.2} children per parent) in {:.2}s{}",
        args.model,
        args.output.display(),
        t.channel(0),
        s.nodes,
        s.leaves,
        s.parents,
        s.max_depth,
        s.avg_children_per_parent,
        seconds,
        if report.memory_limited {
            format!(
                " (the memory budget of {} stopped refinement; see --max-memory)",
                octex::memory::human_bytes(octex::memory::max_memory())
            )
        } else if report.limit_hit {
            " (a depth or node limit stopped refinement)".to_string()
        } else {
            String::new()
        }
    );
    if let Some(f) = fidelity {
        println!(
            "reproduces its textures at {} texel centres: {:.2} dB PSNR, {:.2}% within 1/255, worst {:.0}/255; {:.2} leaves per texel",
            f.texels,
            f.psnr_db,
            100.0 * f.exact_share,
            f.max_error,
            s.leaves as f64 / f.texels.max(1) as f64
        );
    }
    Ok(())
}

/// Frees the MIP chains of `mesh`'s textures (a texture shared by several materials once).
fn drop_mips(mesh: &mut octex::Mesh) {
    let mut textures: Vec<Option<Arc<Texture2D>>> = mesh.materials.iter_mut().map(|m| m.texture.take()).collect();
    for i in 0..textures.len() {
        let Some(tex) = textures[i].take() else { continue };
        // Every other holder of the same texture lets go of it, so that it is this one's alone.
        let shared: Vec<usize> =
            (i + 1..textures.len()).filter(|&j| textures[j].as_ref().is_some_and(|o| Arc::ptr_eq(o, &tex))).collect();
        for &j in &shared {
            textures[j] = None;
        }
        let mut tex = tex;
        if let Some(t) = Arc::get_mut(&mut tex) {
            t.drop_mips();
        }
        for &j in &shared {
            mesh.materials[j].texture = Some(Arc::clone(&tex));
        }
        mesh.materials[i].texture = Some(tex);
    }
}

/// True when `model` is a glTF (`.gltf` or `.glb`) whose materials carry the `extras.octex`
/// record `octex export` writes. Anything unreadable is simply not one.
fn written_by_octex_export(model: &str) -> bool {
    let path = std::path::Path::new(model);
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    let json: Option<serde_json::Value> = match ext.as_deref() {
        Some("gltf") => {
            std::fs::read(path).ok().filter(|b| b.len() < 64 << 20).and_then(|b| serde_json::from_slice(&b).ok())
        }
        Some("glb") => (|| {
            use std::io::Read;
            // Header (magic, version, length), then the JSON chunk (length, type, bytes).
            let mut f = std::fs::File::open(path).ok()?;
            let mut head = [0u8; 20];
            f.read_exact(&mut head).ok()?;
            let len = u32::from_le_bytes(head[12..16].try_into().ok()?) as usize;
            if &head[..4] != b"glTF" || &head[16..20] != b"JSON" || len > 64 << 20 {
                return None;
            }
            let mut chunk = vec![0u8; len];
            f.read_exact(&mut chunk).ok()?;
            serde_json::from_slice(&chunk).ok()
        })(),
        _ => None,
    };
    json.and_then(|j| j.get("materials").and_then(|m| m.as_array()).cloned())
        .is_some_and(|m| m.iter().any(|m| m.pointer("/extras/octex").is_some()))
}
