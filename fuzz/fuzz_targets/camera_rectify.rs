//! Cameras, rectifiers and images from arbitrary sizes and parameters: every input must give
//! `Ok` or `Err`, never a panic, an abort or an allocation over the documented limit.
#![no_main]

use arbitrary::Arbitrary;
use libfuzzer_sys::fuzz_target;
use vo_core::limits::{check_image_size, MAX_IMAGE_PIXELS};
use vo_core::rectify::OutputCalibration;
use vo_core::{CameraModel, Distortion, Image, Pinhole, Rectifier};

/// Sides above this are only checked, not rectified (keeps an execution in milliseconds).
const RECTIFY_SIDE: usize = 96;

#[derive(Arbitrary, Debug)]
struct Input {
    width: usize,
    height: usize,
    k: [f64; 4],
    relative: bool,
    distortion: u8,
    params: [f64; 4],
    output: u8,
    out_size: (u16, u16),
    out_k: [f64; 4],
    buffer_len: u16,
}

fuzz_target!(|input: Input| {
    let limit = check_image_size(input.width, input.height);
    let [fx, fy, cx, cy] = input.k;
    let pinhole = if input.relative {
        Pinhole::from_relative(fx, fy, cx, cy, input.width, input.height)
    } else {
        Pinhole::new(fx, fy, cx, cy, input.width, input.height)
    };
    let Ok(pinhole) = pinhole else { return };
    // A camera exists only within the limits.
    assert!(limit.is_ok_and(|n| n <= MAX_IMAGE_PIXELS));
    let p = input.params;
    let distortion = match input.distortion % 4 {
        0 => Distortion::None,
        1 => Distortion::Fov { omega: p[0] },
        2 => Distortion::RadTan { k1: p[0], k2: p[1], p1: p[2], p2: p[3] },
        _ => Distortion::Equidistant { k: p },
    };
    let Ok(camera) = CameraModel::new(pinhole, distortion) else { return };
    let _ = Image::from_vec(input.width, input.height, vec![0u8; usize::from(input.buffer_len)]);
    if input.width > RECTIFY_SIDE || input.height > RECTIFY_SIDE {
        return;
    }
    let (ow, oh) = (usize::from(input.out_size.0 % 128), usize::from(input.out_size.1 % 128));
    let output = match input.output % 4 {
        0 => OutputCalibration::Crop,
        1 => OutputCalibration::Full,
        2 => OutputCalibration::None,
        _ => {
            let [a, b, c, d] = input.out_k;
            match Pinhole::new(a, b, c, d, ow.max(1), oh.max(1)) {
                Ok(o) => OutputCalibration::Explicit(o),
                Err(_) => return,
            }
        }
    };
    if let Ok(rectifier) = Rectifier::new(camera, output, ow, oh) {
        let raw = vec![1.0f32; input.width * input.height];
        let out = rectifier.rectify(&raw);
        assert!(out.is_ok());
        let short = rectifier.rectify(&raw[..raw.len() - 1]);
        assert!(short.is_err());
    }
});
