//! Texturings that need no octex: the materials' base colours, and the 2D UV baseline
//! (the materials' textures, mipmapped, trilinear, with the same footprint logic as octex).

use glam::Vec3;
use octex::Material;

use crate::shade::{srgb3_to_linear, ShadeInputs, SurfaceSample, TextureCursor, Texturing};

/// Each triangle takes its material's base colour (sRGB decoded); no lookups.
#[derive(Debug, Clone)]
pub struct BaseColor {
    colors: Vec<Vec3>,
}

impl BaseColor {
    /// From the mesh's materials (white when there are none).
    pub fn new(materials: &[Material]) -> BaseColor {
        let mut colors: Vec<Vec3> = materials.iter().map(|m| srgb3_to_linear(m.base_color)).collect();
        if colors.is_empty() {
            colors.push(Vec3::splat(0.8));
        }
        BaseColor { colors }
    }
}

impl Texturing for BaseColor {
    fn cursor(&self) -> Box<dyn TextureCursor + '_> {
        Box::new(self)
    }
}

impl TextureCursor for &BaseColor {
    fn evaluate(&mut self, s: &SurfaceSample, out: &mut ShadeInputs) -> u32 {
        out.base_color = self.colors[(s.material as usize).min(self.colors.len() - 1)];
        0
    }
}

/// The 2D baseline: the diffuse colour from each material's texture (trilinear, MIP level
/// from the screen-space UV derivatives at the sample spacing), or its base colour where it
/// has none.
#[derive(Debug, Clone)]
pub struct UvTextures<'a> {
    materials: &'a [Material],
    fallback: BaseColor,
}

impl<'a> UvTextures<'a> {
    /// Over the mesh's materials.
    pub fn new(materials: &'a [Material]) -> UvTextures<'a> {
        UvTextures { materials, fallback: BaseColor::new(materials) }
    }

    /// True when at least one material has a texture.
    pub fn has_textures(&self) -> bool {
        self.materials.iter().any(|m| m.texture.is_some())
    }
}

impl Texturing for UvTextures<'_> {
    fn cursor(&self) -> Box<dyn TextureCursor + '_> {
        Box::new(self)
    }
}

impl TextureCursor for &UvTextures<'_> {
    fn evaluate(&mut self, s: &SurfaceSample, out: &mut ShadeInputs) -> u32 {
        let m = s.material as usize;
        match self.materials.get(m).and_then(|m| m.texture.as_deref()) {
            Some(t) => {
                let (w, h) = (t.width as f32, t.height as f32);
                let fx = (s.duv_dx.x * w).hypot(s.duv_dx.y * h);
                let fy = (s.duv_dy.x * w).hypot(s.duv_dy.y * h);
                let lod = fx.max(fy).max(1e-8).log2();
                let c = t.trilinear(s.uv, lod);
                out.base_color = srgb3_to_linear(c.to_array());
                1
            }
            None => {
                out.base_color = self.fallback.colors[m.min(self.fallback.colors.len() - 1)];
                0
            }
        }
    }
}
