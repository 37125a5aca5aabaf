//! Scene description: textured oriented boxes under a directional light.
//!
//! World frame: z up (gravity along −z); lengths in metres. A box is `[-h, h]³` in its own frame,
//! placed by `world_from_box`. Faces are numbered `+x, −x, +y, −y, +z, −z` in the box frame.
//! Texture coordinates of a face run along its two other box axes (the vertical one pointing
//! down the texture for side faces), scaled by `texels_per_metre` and shifted by `offset`.

use nalgebra::{Isometry3, Vector3};

use crate::error::{Result, SynthError};
use crate::texture::Texture;

/// Number of faces of a box.
pub const FACES: usize = 6;

/// How one box face looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceMaterial {
    /// Index into [`Scene::textures`].
    pub texture: usize,
    /// Texture scale: level-0 texels per metre on the surface.
    pub texels_per_metre: f32,
    /// Texture offset, texels.
    pub offset: [f32; 2],
    /// Diffuse albedo multiplied into the texture.
    pub albedo: f32,
}

/// An oriented, textured box.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxPrimitive {
    /// Pose of the box frame in the world.
    pub world_from_box: Isometry3<f64>,
    /// Half extents along the box axes, metres.
    pub half_extents: Vector3<f64>,
    /// `true` for an enclosing box seen from inside (a room, a corridor, a sky box).
    pub inside: bool,
    /// Materials of the faces `+x, −x, +y, −y, +z, −z`.
    pub faces: [FaceMaterial; FACES],
}

/// A scene: boxes, their textures, and the light.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The textures faces refer to.
    pub textures: Vec<Texture>,
    /// The boxes.
    pub boxes: Vec<BoxPrimitive>,
    /// Unit direction *towards* the light, world frame.
    pub light_towards: Vector3<f64>,
    /// Ambient term of the shading (the diffuse term has weight `1 − ambient`).
    pub ambient: f32,
}

impl Scene {
    /// A validated scene.
    ///
    /// # Errors
    /// [`SynthError::InvalidBox`] for non-positive extents, non-finite poses or a texture index
    /// out of range; [`SynthError::InvalidTexture`] for an empty texture list.
    pub fn new(
        textures: Vec<Texture>,
        boxes: Vec<BoxPrimitive>,
        light_towards: Vector3<f64>,
        ambient: f32,
    ) -> Result<Self> {
        if textures.is_empty() {
            return Err(SynthError::InvalidTexture {
                index: 0,
                reason: "no textures".into(),
            });
        }
        for (index, b) in boxes.iter().enumerate() {
            let bad = |reason: String| SynthError::InvalidBox { index, reason };
            if !b.half_extents.iter().all(|&h| h.is_finite() && h > 0.0) {
                return Err(bad(format!(
                    "half extents must be positive, got {:?}",
                    b.half_extents
                )));
            }
            let m = b.world_from_box.to_homogeneous();
            if !m.iter().all(|v| v.is_finite()) {
                return Err(bad("non-finite pose".into()));
            }
            for f in &b.faces {
                if f.texture >= textures.len() {
                    return Err(bad(format!(
                        "face texture {} but the scene has {} textures",
                        f.texture,
                        textures.len()
                    )));
                }
                let valid = f.texels_per_metre.is_finite()
                    && f.texels_per_metre > 0.0
                    && f.albedo.is_finite()
                    && f.offset.iter().all(|v| v.is_finite());
                if !valid {
                    return Err(bad(format!("invalid face material {f:?}")));
                }
            }
        }
        let norm = light_towards.norm();
        let light_ok = norm.is_finite() && norm > 0.0 && (0.0..=1.0).contains(&ambient);
        if !light_ok {
            return Err(SynthError::InvalidBox {
                index: usize::MAX,
                reason: format!("invalid light {light_towards:?} / ambient {ambient}"),
            });
        }
        Ok(Self {
            textures,
            boxes,
            light_towards: light_towards / norm,
            ambient,
        })
    }
}
