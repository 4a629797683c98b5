//! One module per subcommand, plus the helpers they share.

use std::path::Path;

use anyhow::Context;

pub mod bake;
pub mod channels;
pub mod demo;
pub mod export;
pub mod files;
pub mod info;
pub mod new;
pub mod paint;
pub mod render;
pub mod sample;
pub mod studio;

/// `octex models`: the built-in models, one per line.
pub fn models() -> anyhow::Result<()> {
    for (name, about) in octex::mesh::BUILTIN_MODELS {
        println!("builtin:{name:<14} {about}");
    }
    Ok(())
}

/// Loads a MODEL argument: `builtin:NAME` or a mesh file.
pub fn load_model(spec: &str) -> anyhow::Result<octex::Mesh> {
    if !spec.starts_with("builtin:") {
        files::check_input(std::path::Path::new(spec))?;
    }
    // The core's errors already name the file and the problem.
    let mesh = octex::mesh::load_model(spec)?;
    for w in &mesh.warnings {
        eprintln!("warning: {w}");
    }
    Ok(mesh)
}

/// Parses `R,G,B` (components in 0..1, or 0..255 when any exceeds 1).
pub fn parse_color(s: &str) -> Result<[f32; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected R,G,B, got {s:?}"));
    }
    let mut c = [0.0f32; 3];
    for (i, p) in parts.iter().enumerate() {
        c[i] = p.parse::<f32>().map_err(|_| format!("{p:?} is not a number"))?;
        if !c[i].is_finite() || c[i] < 0.0 {
            return Err(format!("{p:?} must be a non-negative number"));
        }
    }
    if c.iter().any(|&x| x > 1.0) {
        if c.iter().any(|&x| x > 255.0) {
            return Err(format!("colour components must be in 0..1 or 0..255, got {s:?}"));
        }
        c = c.map(|x| x / 255.0);
    }
    Ok(c)
}

/// Parses `--channel NAME:TYPE[=DEFAULT]` values (the core's spec parser) and refuses a name
/// given twice, so that every spec problem is one line naming the spec.
pub fn parse_channels(specs: &[String]) -> anyhow::Result<Vec<octex::ChannelDesc>> {
    let mut out: Vec<octex::ChannelDesc> = Vec::with_capacity(specs.len());
    for s in specs {
        let d = octex::ChannelDesc::parse(s).map_err(|e| anyhow::anyhow!("--channel {s}: {e}"))?;
        if out.iter().any(|o| o.name == d.name) {
            anyhow::bail!("--channel {s}: duplicate channel name {:?}", d.name);
        }
        out.push(d);
    }
    Ok(out)
}

/// Saves atomically, naming the file on error. A symlink is written through to its target;
/// anything but a regular file at the path (a device, FIFO, folder) is refused.
pub fn save(t: &octex::Octex, path: &Path) -> anyhow::Result<()> {
    let target = files::resolve_output(path)?;
    octex::io::save(t, &target).with_context(|| format!("cannot save {}", path.display()))
}

/// Loads an .otx file (a regular file). Errors name the file once (the line printer drops a
/// context that the core's message already holds).
pub fn load_otx(path: &Path) -> anyhow::Result<octex::Octex> {
    files::check_input(path)?;
    octex::io::load(path).with_context(|| path.display().to_string())
}

/// Loads an .otx file made for `mesh` (see [`octex::io::load_for`]).
pub fn load_otx_for(path: &Path, mesh: &octex::Mesh, force: bool) -> anyhow::Result<octex::Octex> {
    files::check_input(path)?;
    octex::io::load_for(path, mesh, force).with_context(|| path.display().to_string())
}

#[cfg(test)]
mod tests {
    #[test]
    fn colors_parse_in_both_ranges() {
        assert_eq!(super::parse_color("1,0,0.5").unwrap(), [1.0, 0.0, 0.5]);
        assert_eq!(super::parse_color("255, 0, 51").unwrap(), [1.0, 0.0, 0.2]);
        assert!(super::parse_color("1,2").is_err());
        assert!(super::parse_color("a,b,c").is_err());
        assert!(super::parse_color("300,0,0").is_err());
    }
}
