//! The display and viewer the perceptual metrics assume.

use colorvideovdp::{DisplayModel, Geometry, Photometry};

use crate::error::{EvalError, Result};

/// Peak luminance of the display, cd/m²: an office LCD (the convention of
/// `tools/fovvdp.py`, against which the FovVideoVDP figures in BENCHMARKS.md were taken).
pub const PEAK_LUMINANCE_CD_M2: f64 = 100.0;
/// Peak-to-black contrast of that display.
pub const CONTRAST: f64 = 1000.0;
/// Ambient illuminance, lux (office lighting; ColorVideoVDP's `standard_fhd` uses 250).
pub const AMBIENT_LUX: f64 = 250.0;
/// Diffuse reflectivity of the screen (ColorVideoVDP's default `k_refl`).
pub const REFLECTIVITY: f64 = 0.005;

/// A display seen by a viewer: its angular resolution and photometry. Images are shown
/// as `attend` writes its PNGs: linear values clipped to [0, 1] and sRGB-encoded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Display {
    /// Pixels per degree of visual angle at the viewer's distance.
    pub ppd: f64,
    /// Peak luminance, cd/m².
    pub peak_luminance: f64,
    /// Peak-to-black contrast.
    pub contrast: f64,
    /// Ambient illuminance, lux.
    pub ambient_lux: f64,
}

impl Display {
    /// The office display at `ppd` pixels per degree (the shot's viewing conditions).
    pub fn office(ppd: f64) -> Self {
        Self {
            ppd,
            peak_luminance: PEAK_LUMINANCE_CD_M2,
            contrast: CONTRAST,
            ambient_lux: AMBIENT_LUX,
        }
    }

    /// The ColorVideoVDP model of this display for `width × height` images.
    pub fn cvvdp_model(&self, width: usize, height: usize) -> Result<DisplayModel> {
        let err = |e: colorvideovdp::Error| EvalError::Viewing(e.to_string());
        let photometry = Photometry::new(
            self.peak_luminance,
            self.contrast,
            self.ambient_lux,
            REFLECTIVITY,
            1.0,
        )
        .map_err(err)?;
        let geometry = Geometry::from_ppd([width, height], self.ppd).map_err(err)?;
        DisplayModel::new("attend office display", photometry, geometry, "sRGB").map_err(err)
    }

    /// Checks that the angular resolution is usable.
    pub fn check(&self) -> Result<()> {
        if self.ppd.is_finite() && self.ppd > 0.0 {
            Ok(())
        } else {
            Err(EvalError::Viewing(format!(
                "{} pixels per degree: expected a positive number",
                self.ppd
            )))
        }
    }
}
