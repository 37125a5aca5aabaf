//! `srvo-synth`: a ray-cast renderer of textured box scenes for synthetic odometry sequences.
//!
//! Scenes are sets of oriented boxes (a room seen from inside, furniture seen from outside),
//! each face carrying a mip-mapped texture and a Lambertian albedo under a fixed directional
//! light, so shading does not depend on the viewpoint and brightness constancy holds exactly
//! (what direct odometry assumes). Every pixel's depth is the exact ray–box intersection, so
//! ground truth is exact by construction.
//!
//! Anti-aliasing: textures are filtered trilinearly at the level chosen from exact ray
//! differentials; geometric edges (pixels whose 4-neighbours hit a different face) are
//! re-rendered with a 4-sample rotated grid.
//!
//! Any [`vo_core::CameraModel`] can render: rays are precomputed once per camera through its
//! unprojection, so distorted (FOV, RadTan) raw images render as directly as pinhole ones.
#![deny(missing_docs)]

pub mod error;
pub mod render;
pub mod scene;
pub mod texture;

pub use error::SynthError;
pub use render::{Frame, Renderer};
pub use scene::{BoxPrimitive, FaceMaterial, Scene};
pub use texture::Texture;
