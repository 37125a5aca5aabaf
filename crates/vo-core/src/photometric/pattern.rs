//! DSO's 8-pixel residual pattern: the offsets around a point at which the windowed
//! optimisation and the depth search compare host and target (the coarse tracker uses the
//! centre only).

/// Number of pixels in the residual pattern.
pub const PATTERN_SIZE: usize = 8;
/// DSO's 8-pixel pattern (`setting_pattern = 8`), offsets `(dx, dy)` in pixels.
pub const PATTERN: [[f32; 2]; PATTERN_SIZE] = [
    [0.0, -2.0],
    [-1.0, -1.0],
    [1.0, -1.0],
    [-2.0, 0.0],
    [0.0, 0.0],
    [2.0, 0.0],
    [-1.0, 1.0],
    [0.0, 2.0],
];
/// Index of the `(0, 0)` offset in [`PATTERN`].
pub const PATTERN_CENTRE: usize = 4;
