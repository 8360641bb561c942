//! Viewing geometry: how many image pixels fall in one degree of visual angle, and
//! conversions between pixels, degrees and velocities.

/// Physical width of the paper's display, metres (17-inch 4:3 monitor, 34.5 cm wide;
/// paper §3 and SPEC §1).
pub const PAPER_SCREEN_WIDTH_M: f64 = 0.345;
/// The paper's viewing distance (chin rest), metres (paper §3, SPEC §1).
pub const PAPER_VIEWING_DISTANCE_M: f64 = 0.45;

/// Viewing conditions reduced to pixels per degree for an image of a given width.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewing {
    /// Image pixels per degree of visual angle (horizontally, at the screen centre).
    pub ppd: f64,
}

impl Viewing {
    /// `ppd = pixels_across / (2·atan(width / (2·distance)) in degrees)` (SPEC §1).
    pub fn from_screen(pixels_across: u32, screen_width_m: f64, distance_m: f64) -> Self {
        let fov_deg = 2.0 * (screen_width_m / (2.0 * distance_m)).atan().to_degrees();
        Self {
            ppd: pixels_across as f64 / fov_deg,
        }
    }

    /// The paper's monitor and distance for an image `pixels_across` wide.
    pub fn paper(pixels_across: u32) -> Self {
        Self::from_screen(
            pixels_across,
            PAPER_SCREEN_WIDTH_M,
            PAPER_VIEWING_DISTANCE_M,
        )
    }

    /// Given pixels per degree directly.
    pub fn from_ppd(ppd: f64) -> Self {
        Self { ppd }
    }

    /// Pixels → degrees.
    pub fn px_to_deg(&self, px: f64) -> f64 {
        px / self.ppd
    }

    /// Degrees → pixels.
    pub fn deg_to_px(&self, deg: f64) -> f64 {
        deg * self.ppd
    }

    /// Image velocity in deg/s of a displacement of `px_per_frame` pixels per frame at
    /// `fps` frames per second.
    pub fn velocity_deg_s(&self, px_per_frame: f64, fps: f64) -> f64 {
        px_per_frame.abs() * fps / self.ppd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_setup() {
        // 34.5 cm at 45 cm subtends 2·atan(0.345 / 0.9) = 41.9470°; 640 px → 15.2574 ppd.
        let v = Viewing::paper(640);
        assert!((v.ppd - 15.2574).abs() < 1e-4, "{}", v.ppd);
        assert!((v.deg_to_px(v.px_to_deg(123.0)) - 123.0).abs() < 1e-9);
        // 4 px/frame at 24 fps = 96 px/s = 6.29 deg/s.
        assert!((v.velocity_deg_s(4.0, 24.0) - 96.0 / v.ppd).abs() < 1e-9);
    }
}
