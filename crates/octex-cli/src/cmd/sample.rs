//! `octex sample`: look an octex up at points from a file.

use std::path::PathBuf;

use anyhow::Context;
use glam::Vec3;
use serde_json::{Map, Value};

/// Arguments of `octex sample`.
#[derive(clap::Args)]
pub struct Args {
    /// The .otx file.
    pub file: PathBuf,
    /// The model it was made for (mesh file or builtin:NAME).
    pub model: String,
    /// A text file with one point per line, `x y z` or `x y z nx ny nz`, in model space.
    /// Without a normal the point takes that of the model's nearest triangle, which picks
    /// the side of a thin part (paper section 5) the point lies on.
    #[arg(long)]
    pub points: PathBuf,
    /// Footprint width in model units for filtered lookups (0 = the finest detail).
    #[arg(long, default_value_t = 0.0)]
    pub footprint: f32,
    /// Use the octex even if it was made for another mesh.
    #[arg(long)]
    pub force: bool,
}

/// Most points read from one file: a larger file is an error, not an out-of-memory.
const MAX_POINTS: usize = 10_000_000;

/// Parses a points file (see [`Args::points`]).
pub fn parse_points(text: &str, name: &str) -> anyhow::Result<Vec<(Vec3, Option<Vec3>)>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let nums: Result<Vec<f32>, _> = line
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(str::parse::<f32>)
            .collect();
        let nums = nums.map_err(|_| anyhow::anyhow!("{name}:{}: expected numbers, got {line:?}", i + 1))?;
        if nums.iter().any(|x| !x.is_finite()) {
            anyhow::bail!("{name}:{}: numbers must be finite", i + 1);
        }
        let p = match nums.len() {
            3 => (Vec3::new(nums[0], nums[1], nums[2]), None),
            6 => (Vec3::new(nums[0], nums[1], nums[2]), Some(Vec3::new(nums[3], nums[4], nums[5]))),
            n => anyhow::bail!("{name}:{}: expected 3 or 6 numbers (x y z [nx ny nz]), got {n}", i + 1),
        };
        if out.len() >= MAX_POINTS {
            anyhow::bail!("{name}: more than {MAX_POINTS} points");
        }
        out.push(p);
    }
    Ok(out)
}

/// Runs `octex sample`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.footprint >= 0.0 && args.footprint.is_finite()) {
        anyhow::bail!("--footprint must be a non-negative number");
    }
    let mesh = super::load_model(&args.model)?;
    let t = octex::io::load_for(&args.file, &mesh, args.force).with_context(|| format!("{}", args.file.display()))?;
    let text =
        std::fs::read_to_string(&args.points).with_context(|| format!("cannot read {}", args.points.display()))?;
    let points = parse_points(&text, &args.points.display().to_string())?;
    // The surface: the nearest triangle's normal for points given without one (which picks
    // the side of a thin part), and the area each normal-tagged sample stands for (a file
    // does not store it).
    let surface = octex::Surface::new(&mesh);
    let mut t = t;
    if t.has_unknown_sample_areas() {
        t.update_sample_areas(&surface);
    }
    // One batch per channel through the core's lookups (as the bindings do); a point with no
    // normal and no nearest triangle gets a zero normal, which lookups read as none.
    let pts: Vec<[f32; 3]> = points.iter().map(|(p, _)| p.to_array()).collect();
    let normals: Vec<[f32; 3]> = points
        .iter()
        .map(|&(p, n)| {
            n.or_else(|| surface.closest_triangle(p).map(|(k, _)| surface.normal(k))).unwrap_or(Vec3::ZERO).to_array()
        })
        .collect();
    let any_normal = normals.iter().any(|n| *n != [0.0; 3]);
    let packed = t.pack();
    let channels = t.channels();
    let mut values = Vec::with_capacity(channels.len());
    for (c, desc) in channels.iter().enumerate() {
        let mut v = vec![0.0; pts.len() * desc.ty.components()];
        let footprints = octex::Footprints::Uniform(args.footprint);
        packed.par_sample_into(c, &pts, any_normal.then_some(&normals[..]), footprints, &mut v)?;
        values.push(v);
    }
    let mut out = Vec::with_capacity(points.len());
    for i in 0..points.len() {
        let mut obj = Map::new();
        for (desc, v) in channels.iter().zip(&values) {
            let k = desc.ty.components();
            let vals: Vec<Value> = v[i * k..i * k + k].iter().map(|&x| Value::from(round6(x))).collect();
            obj.insert(desc.name.clone(), Value::Array(vals));
        }
        out.push(Value::Object(obj));
    }
    println!("{}", Value::Array(out));
    Ok(())
}

fn round6(x: f32) -> f64 {
    (x as f64 * 1e6).round() / 1e6
}

#[cfg(test)]
mod tests {
    #[test]
    fn points_files_parse_and_errors_name_the_line() {
        let p = super::parse_points("0 0 1\n# comment\n1 2 3 0 0 1\n", "p.txt").unwrap();
        assert_eq!(p.len(), 2);
        assert!(p[1].1.is_some());
        let e = super::parse_points("0 0\n", "p.txt").unwrap_err().to_string();
        assert!(e.contains("p.txt:1"), "{e}");
        let e = super::parse_points("1 2 x\n", "p.txt").unwrap_err().to_string();
        assert!(e.contains("p.txt:1"), "{e}");
    }
}
