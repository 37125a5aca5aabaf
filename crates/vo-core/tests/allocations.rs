//! The odometry's hot path does not allocate (the odometry issue: "the `System` owns all
//! scratch memory; no allocation per frame in the hot path").
//!
//! A counting global allocator wraps the system allocator; a rendered room sequence is
//! tracked, and once the window is full (keyframes are being marginalised, so spare pyramids
//! exist) the frames that are tracked without becoming a keyframe must not allocate, except
//! for the amortised growth of the trajectory the system records. Keyframes allocate for the
//! map itself (each new point's residual list) and the window's dense algebra; they must not
//! allocate frame-sized buffers (a pyramid, the tracking reference's depth maps), which the
//! system keeps and refills.
//!
//! This binary holds one test only: the counter is process-wide (rayon's workers included).
#![allow(unsafe_code, clippy::unwrap_used, clippy::cast_precision_loss)]

mod common;

use std::alloc::{GlobalAlloc, Layout, System as SystemAllocator};
use std::sync::atomic::{AtomicUsize, Ordering};

use common::{moved, render, room_scene};
use srvo_synth::Renderer;
use vo_core::{CameraModel, Distortion, FrameStatus, OdometryConfig, Pinhole, System};

/// The system allocator, counting allocations and their largest size.
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call forwards to the system allocator with the caller's arguments; the
// counters are atomics and do not allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: as the caller guarantees for `GlobalAlloc::alloc`.
        unsafe { SystemAllocator.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as the caller guarantees for `GlobalAlloc::dealloc`.
        unsafe { SystemAllocator.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: as the caller guarantees for `GlobalAlloc::realloc`.
        unsafe { SystemAllocator.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Image size: a quarter of the tests' 640×480, so the debug build tracks it in seconds.
const WIDTH: usize = 320;
const HEIGHT: usize = 240;
/// Frames: the window (7 keyframes, one every 5–8 frames) is full after about 55.
const FRAMES: usize = 120;

/// What one `track` call allocated.
#[derive(Debug, Clone, Copy)]
struct FrameAllocations {
    index: usize,
    is_keyframe: bool,
    count: usize,
    largest: usize,
}

#[test]
fn tracked_frames_do_not_allocate_once_the_window_is_full() {
    let camera = Pinhole::new(250.0, 250.0, 159.5, 119.5, WIDTH, HEIGHT).unwrap();
    let renderer = Renderer::new(CameraModel::new(camera, Distortion::None).unwrap()).unwrap();
    let scene = room_scene();
    // A slow forward-sideways drift with a little rotation, about 0.5 cm per frame.
    let frames: Vec<Vec<f32>> = (0..FRAMES)
        .map(|i| {
            let t = i as f64;
            let xi = [0.004 * t, 0.001 * t, 0.002 * t, 0.0005 * t, -0.001 * t, 0.0];
            render(&renderer, &scene, &moved(xi)).intensity
        })
        .collect();
    let config = OdometryConfig::default();
    let mut system = System::new(camera, config).unwrap();
    let mut keyframes = 0;
    let mut steady = Vec::new();
    for (i, image) in frames.iter().enumerate() {
        ALLOCATIONS.store(0, Ordering::SeqCst);
        LARGEST.store(0, Ordering::SeqCst);
        let result = system.track(image, i as f64 / 30.0, None).unwrap();
        let record = FrameAllocations {
            index: i,
            is_keyframe: result.is_keyframe,
            count: ALLOCATIONS.load(Ordering::SeqCst),
            largest: LARGEST.load(Ordering::SeqCst),
        };
        if i > 10 {
            assert_eq!(result.status, FrameStatus::Tracking, "frame {i}");
        }
        // Steady state: the window has been full for a keyframe (one left it).
        if keyframes > config.max_keyframes + 1 {
            steady.push(record);
        }
        keyframes += usize::from(result.is_keyframe);
    }
    eprintln!("{keyframes} keyframes; steady-state frames: {steady:?}");
    let tracked: Vec<&FrameAllocations> = steady.iter().filter(|f| !f.is_keyframe).collect();
    let keyframe_calls: Vec<&FrameAllocations> = steady.iter().filter(|f| f.is_keyframe).collect();
    assert!(
        tracked.len() >= 30,
        "too few steady frames: {}",
        tracked.len()
    );
    assert!(keyframe_calls.len() >= 5, "too few steady keyframes");
    // The trajectory list doubles now and then (and rayon's job queues may grow once).
    let allocating: Vec<_> = tracked.iter().filter(|f| f.count > 0).collect();
    assert!(
        allocating.len() * 10 <= tracked.len() && allocating.iter().all(|f| f.count <= 2),
        "tracked frames that allocated: {allocating:?}"
    );
    // No keyframe allocates a frame-sized buffer: the level-0 interleaved pixels of a pyramid
    // (16 bytes a pixel), which a refilled spare pyramid and the pixel pool make unneeded.
    let frame_buffer = WIDTH * HEIGHT * 16;
    for f in &keyframe_calls {
        assert!(
            f.largest < frame_buffer,
            "keyframe {} allocated {} bytes at once (a pyramid level is {frame_buffer})",
            f.index,
            f.largest
        );
    }
}
