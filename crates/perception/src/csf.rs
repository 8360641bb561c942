//! Daly's spatiotemporal contrast sensitivity function (SPEC §5), as extended to moving
//! stimuli by Kelly and used by Myszkowski et al. and Yee et al.; the paper's eq. (2).

/// Which formula to evaluate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CsfVariant {
    /// The paper's (and Daly's) formula: `log10` in k and the `v_R` factor present.
    #[default]
    Paper,
    /// Radiance `ranimove`'s code: natural log in k and no `v_R` factor (SPEC §9: a slip
    /// in the authors' own implementation, kept so the two can be compared).
    Ranimove,
}

/// Constant c0 of the CSF (SPEC §5; Daly 1998 fitted for a CRT at 100 cd/m²).
pub const C0: f64 = 1.14;
/// Constant c1 of the CSF (SPEC §5).
pub const C1: f64 = 0.67;
/// Constant c2 of the CSF (SPEC §5).
pub const C2: f64 = 1.7;
/// Numerator of ρ_max = 45.9 / (c2·v_R + 2), cycles/degree (SPEC §5).
pub const RHO_MAX_NUMERATOR: f64 = 45.9;
/// Additive term of ρ_max's denominator (SPEC §5).
pub const RHO_MAX_OFFSET: f64 = 2.0;
/// Base of k = 6.1 + 7.3·|log10(c2·v_R/3)|³ (SPEC §5).
pub const K_BASE: f64 = 6.1;
/// Gain of k (SPEC §5).
pub const K_GAIN: f64 = 7.3;
/// Velocity normaliser inside k's logarithm, deg/s (SPEC §5).
pub const K_VELOCITY_NORM: f64 = 3.0;

/// The CSF with its constants and variant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Csf {
    /// c0 (default [`C0`]).
    pub c0: f64,
    /// c1 (default [`C1`]).
    pub c1: f64,
    /// c2 (default [`C2`]).
    pub c2: f64,
    /// Formula variant.
    pub variant: CsfVariant,
}

impl Default for Csf {
    fn default() -> Self {
        Self {
            c0: C0,
            c1: C1,
            c2: C2,
            variant: CsfVariant::Paper,
        }
    }
}

impl Csf {
    /// The CSF with the given variant and default constants.
    pub fn with_variant(variant: CsfVariant) -> Self {
        Self {
            variant,
            ..Self::default()
        }
    }

    /// ρ_max(v_R) = 45.9 / (c2·v_R + 2): the spatial frequency (cycles/degree) the peak
    /// sensitivity scales with.
    pub fn rho_max(&self, v_r: f64) -> f64 {
        RHO_MAX_NUMERATOR / (self.c2 * v_r + RHO_MAX_OFFSET)
    }

    /// k(v_R) = 6.1 + 7.3·|log(c2·v_R/3)|³ (log10 for [`CsfVariant::Paper`], ln for
    /// [`CsfVariant::Ranimove`]).
    pub fn k(&self, v_r: f64) -> f64 {
        let x = self.c2 * v_r / K_VELOCITY_NORM;
        let l = match self.variant {
            CsfVariant::Paper => x.log10(),
            CsfVariant::Ranimove => x.ln(),
        };
        K_BASE + K_GAIN * l.abs().powi(3)
    }

    /// Contrast sensitivity at spatial frequency `rho` (cycles/degree) and retinal
    /// velocity `v_r` (deg/s, > 0):
    /// `k·c0·c2·v_R·(2π c1 ρ)²·exp(−4π c1 ρ / ρ_max)` (the ranimove variant drops `v_R`).
    pub fn sensitivity(&self, rho: f64, v_r: f64) -> f64 {
        let two_pi_c1_rho = 2.0 * std::f64::consts::PI * self.c1 * rho;
        let v_factor = match self.variant {
            CsfVariant::Paper => v_r,
            CsfVariant::Ranimove => 1.0,
        };
        self.k(v_r)
            * self.c0
            * self.c2
            * v_factor
            * two_pi_c1_rho
            * two_pi_c1_rho
            * (-2.0 * two_pi_c1_rho / self.rho_max(v_r)).exp()
    }

    /// Spatial frequency of peak sensitivity at velocity `v_r`: d/dρ of ρ²·exp(−aρ) is
    /// zero at ρ = 2/a with a = 4π c1 / ρ_max, i.e. ρ_peak = ρ_max / (2π c1).
    pub fn peak_rho(&self, v_r: f64) -> f64 {
        self.rho_max(v_r) / (2.0 * std::f64::consts::PI * self.c1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference values from ../shared/SPEC.md §5 ("Reference values (paper formula)"),
    /// computed there from the paper's eq. (2) with c0 = 1.14, c1 = 0.67, c2 = 1.7.
    #[test]
    fn paper_formula_matches_spec_reference_values() {
        let csf = Csf::default();
        for (rho, v, expected) in [
            (1.0, 0.15, 51.29),
            (4.0, 0.15, 237.28),
            (2.0, 1.0, 219.52),
            (1.0, 3.0, 173.39),
            (0.5, 10.0, 138.60),
        ] {
            let got = csf.sensitivity(rho, v);
            assert!(
                (got - expected).abs() < 0.01,
                "CSF({rho}, {v}) = {got}, SPEC says {expected}"
            );
        }
        // SPEC §5: peak for v_R = 0.15 is 245.44 at ρ = 4.835.
        let peak = csf.peak_rho(0.15);
        assert!((peak - 4.835).abs() < 1e-3, "{peak}");
        assert!((csf.sensitivity(peak, 0.15) - 245.44).abs() < 0.01);
    }

    /// The ranimove variant, checked against the formula evaluated by hand:
    /// at ρ = 1, v = 0.15: x = 1.7·0.15/3 = 0.085, ln x = −2.46510, |ln x|³ = 14.9799,
    /// k = 6.1 + 7.3·14.9799 = 115.453; ρ_max = 45.9/2.255 = 20.3548;
    /// (2π·0.67)² = 17.7215; exp(−4π·0.67/20.3548) = exp(−0.413637) = 0.661259;
    /// CSF = 115.453·1.14·1.7·17.7215·0.661259 = 2622.0 (no v_R factor).
    #[test]
    fn ranimove_variant_by_hand() {
        let csf = Csf::with_variant(CsfVariant::Ranimove);
        let got = csf.sensitivity(1.0, 0.15);
        assert!((got - 2622.0).abs() < 1.0, "{got}");
        // At c2·v/3 = 1 both logs vanish: k = 6.1 in both variants.
        let v = 3.0 / C2;
        assert!((csf.k(v) - 6.1).abs() < 1e-12);
        assert!((Csf::default().k(v) - 6.1).abs() < 1e-12);
        // Without the v_R factor the ranimove value is the paper's divided by v_R.
        let p = Csf::default().sensitivity(2.0, v);
        assert!((csf.sensitivity(2.0, v) - p / v).abs() < 1e-9);
    }
}
