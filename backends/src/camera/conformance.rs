//! The conformance suite every [`Camera`] backend must pass (public with the `testing`
//! feature, so that a camera in another crate runs the same checks).

#![cfg(any(test, feature = "testing"))]

use super::{Camera, Frame, PixelFormat};

/// Grabs `n` frames from `c`, calling `between(i)` before grab `i` (to move a simulated
/// body, advance its clock, …), and checks the contract of [`Camera`]: a name; every
/// frame non-empty, with as many bytes as its size and format say; the same size and
/// format on every frame; indices strictly increasing; stamps finite and never
/// decreasing. Returns the frames.
///
/// Panics (it is a test) with a message naming the frame that broke the contract.
pub fn camera_conformance(
    c: &mut dyn Camera,
    n: usize,
    mut between: impl FnMut(usize),
) -> Vec<Frame> {
    assert!(!c.name().is_empty(), "a camera needs a name");
    let mut frames: Vec<Frame> = Vec::with_capacity(n);
    for i in 0..n {
        between(i);
        let f = c
            .grab()
            .unwrap_or_else(|e| panic!("grab {i} of {} failed: {e}", c.name()));
        let img = &f.image;
        assert!(img.width() > 0 && img.height() > 0, "frame {i} is empty");
        assert_eq!(
            img.bytes().len(),
            img.width() as usize * img.height() as usize * img.format().channels(),
            "frame {i}: bytes do not fit its size"
        );
        assert!(
            matches!(img.format(), PixelFormat::Gray8 | PixelFormat::Bgr8),
            "frame {i}: format {:?}",
            img.format()
        );
        assert!(f.stamp_s.is_finite(), "frame {i}: stamp {}", f.stamp_s);
        if let Some(prev) = frames.last() {
            assert_eq!(
                (img.width(), img.height(), img.format()),
                (prev.image.width(), prev.image.height(), prev.image.format()),
                "frame {i} changed size or format"
            );
            assert!(f.index > prev.index, "frame {i}: index did not increase");
            assert!(f.stamp_s >= prev.stamp_s, "frame {i}: stamp went backwards");
        }
        frames.push(f);
    }
    frames
}
