//! `octex sample`: look an octex up at points from a file.

use glam::Vec3;
use rayon::prelude::*;
use serde_json::{Map, Value};
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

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
    /// How lookups filter: `box` (each cell's own sample at the footprint's two levels) or
    /// `smooth` (trilinear between neighbouring cells at those levels).
    #[arg(long, value_enum, default_value_t = super::render::FilterArg::Box)]
    pub filter: super::render::FilterArg,
    /// Use the octex even if it was made for another mesh.
    #[arg(long)]
    pub force: bool,
}

/// Most points read from one file: a larger file is an error, not hours of output.
const MAX_POINTS: usize = 100_000_000;

/// Points looked up per batch: memory per batch is bounded (about 100 bytes a point), not
/// per file.
const BATCH: usize = 1 << 16;

/// A point and its normal, if the file gives one.
pub type Point = (Vec3, Option<Vec3>);

/// Parses one line of a points file (see [`Args::points`]): `None` for a blank or comment
/// line. `lineno` counts from 1.
pub fn parse_point(line: &str, name: &str, lineno: usize) -> anyhow::Result<Option<Point>> {
    let line = line.split('#').next().unwrap_or("").trim();
    if line.is_empty() {
        return Ok(None);
    }
    let mut nums = [0.0f32; 6];
    let mut n = 0;
    for word in line.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty()) {
        let x: f32 = word.parse().map_err(|_| anyhow::anyhow!("{name}:{lineno}: expected numbers, got {line:?}"))?;
        if !x.is_finite() {
            anyhow::bail!("{name}:{lineno}: numbers must be finite");
        }
        if n < 6 {
            nums[n] = x;
        }
        n += 1;
    }
    Ok(Some(match n {
        3 => (Vec3::new(nums[0], nums[1], nums[2]), None),
        6 => (Vec3::new(nums[0], nums[1], nums[2]), Some(Vec3::new(nums[3], nums[4], nums[5]))),
        n => anyhow::bail!("{name}:{lineno}: expected 3 or 6 numbers (x y z [nx ny nz]), got {n}"),
    }))
}

/// Reads a points file a line at a time, calling `each` with every point; lines longer than
/// [`super::files::MAX_POINTS_LINE`] and files of more than [`MAX_POINTS`] points are errors.
fn for_each_point(path: &Path, mut each: impl FnMut(Point) -> anyhow::Result<()>) -> anyhow::Result<usize> {
    let name = path.display().to_string();
    let mut r = BufReader::new(super::files::open_input(path)?);
    let mut buf = Vec::new();
    let mut count = 0usize;
    for lineno in 1.. {
        buf.clear();
        let limit = super::files::MAX_POINTS_LINE as u64 + 1;
        let n = (&mut r).take(limit).read_until(b'\n', &mut buf).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        if n == 0 {
            break;
        }
        if buf.len() as u64 >= limit && buf.last() != Some(&b'\n') {
            anyhow::bail!("{name}:{lineno}: line longer than {} bytes", super::files::MAX_POINTS_LINE);
        }
        let line = std::str::from_utf8(&buf).map_err(|_| anyhow::anyhow!("{name}:{lineno}: not UTF-8 text"))?;
        if let Some(p) = parse_point(line, &name, lineno)? {
            count += 1;
            if count > MAX_POINTS {
                anyhow::bail!("{name}: more than {MAX_POINTS} points");
            }
            each(p)?;
        }
    }
    Ok(count)
}

/// Runs `octex sample`: the points file is read twice, once to check every line (so that a
/// bad line prints nothing on stdout) and once to look points up in batches of [`BATCH`],
/// writing each batch's JSON as it goes; memory does not grow with the number of points.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.footprint >= 0.0 && args.footprint.is_finite()) {
        anyhow::bail!("--footprint must be a non-negative number");
    }
    let mesh = super::load_model(&args.model)?;
    let mut t = super::load_otx_for(&args.file, &mesh, args.force)?;
    for_each_point(&args.points, |_| Ok(()))?;
    // The surface: the nearest triangle's normal for points given without one (which picks
    // the side of a thin part), and the area each normal-tagged sample stands for (a file
    // does not store it).
    let surface = octex::Surface::new(&mesh);
    if t.has_unknown_sample_areas() {
        t.update_sample_areas(&surface);
    }
    let packed = t.pack();
    let channels = t.channels();
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut first = true;
    let mut batch: Vec<Point> = Vec::with_capacity(BATCH);
    let mut flush = |batch: &mut Vec<Point>, out: &mut BufWriter<std::io::StdoutLock<'static>>| -> anyhow::Result<()> {
        // One batch per channel through the core's lookups (as the bindings do); a point with
        // no normal and no nearest triangle gets a zero normal, which lookups read as none.
        let pts: Vec<[f32; 3]> = batch.iter().map(|(p, _)| p.to_array()).collect();
        let normals: Vec<[f32; 3]> = batch
            .par_iter()
            .map(|&(p, n)| {
                n.or_else(|| surface.closest_triangle(p).map(|(k, _)| surface.normal(k)))
                    .unwrap_or(Vec3::ZERO)
                    .to_array()
            })
            .collect();
        let any_normal = normals.iter().any(|n| *n != [0.0; 3]);
        let mut values = Vec::with_capacity(channels.len());
        for (c, desc) in channels.iter().enumerate() {
            let mut v = vec![0.0; pts.len() * desc.ty.components()];
            let footprints = octex::Footprints::Uniform(args.footprint);
            let filter = args.filter.into();
            packed.par_sample_into_with(c, &pts, any_normal.then_some(&normals[..]), footprints, filter, &mut v)?;
            values.push(v);
        }
        for i in 0..batch.len() {
            let mut obj = Map::new();
            for (desc, v) in channels.iter().zip(&values) {
                let k = desc.ty.components();
                let vals: Vec<Value> = v[i * k..i * k + k].iter().map(|&x| Value::from(round6(x))).collect();
                obj.insert(desc.name.clone(), Value::Array(vals));
            }
            out.write_all(if first { b"[" } else { b"," })?;
            first = false;
            serde_json::to_writer(&mut *out, &Value::Object(obj))?;
        }
        batch.clear();
        Ok(())
    };
    for_each_point(&args.points, |p| {
        batch.push(p);
        if batch.len() == BATCH {
            flush(&mut batch, &mut out)?;
        }
        Ok(())
    })?;
    flush(&mut batch, &mut out)?;
    out.write_all(if first { b"[]\n" } else { b"]\n" })?;
    out.flush()?;
    Ok(())
}

fn round6(x: f32) -> f64 {
    (x as f64 * 1e6).round() / 1e6
}

#[cfg(test)]
mod tests {
    #[test]
    fn points_lines_parse_and_errors_name_the_line() {
        assert!(super::parse_point("# comment", "p.txt", 2).unwrap().is_none());
        let p = super::parse_point("1 2 3 0 0 1", "p.txt", 3).unwrap().unwrap();
        assert!(p.1.is_some());
        let e = super::parse_point("0 0", "p.txt", 1).unwrap_err().to_string();
        assert!(e.contains("p.txt:1"), "{e}");
        let e = super::parse_point("1 2 x", "p.txt", 4).unwrap_err().to_string();
        assert!(e.contains("p.txt:4"), "{e}");
        assert!(super::parse_point("1 2 3 4 5 6 7", "p.txt", 1).is_err());
    }
}
