//! A frame's budget as a user gives it — per pixel or per frame, rays, seconds, from the
//! command line, the shot's `[budget]` or Python's keywords — checked and resolved into
//! what the framework takes, the same way for every front end.

use attend_framework::FrameSettings;
use attend_scene::Shot;

/// Most samples per pixel a frame or a still may ask for.
pub const MAX_SPP: u32 = 1 << 20;

/// Average samples per pixel of a frame when no budget is given.
pub const DEFAULT_SPP: u64 = 4;

/// A sample budget as given: per pixel or per frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SampleBudget {
    /// Average samples per pixel (fractional allowed).
    PerPixel(f64),
    /// Samples per frame.
    PerFrame(i64),
}

/// Where a budget came from, which names its settings in messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Naming {
    /// Command-line options: `--spp 4`.
    Flags,
    /// The shot file's `[budget]` keys: `[budget] samples_per_frame 4`.
    ShotKeys,
    /// Keyword arguments (Python): `spp=4`.
    Keywords,
}

impl Naming {
    /// How `value` of the setting `key` (`samples_per_frame`) is named.
    pub fn name(self, key: &str, value: impl std::fmt::Display) -> String {
        match self {
            Self::Flags => format!("--{} {value}", key.replace('_', "-")),
            Self::ShotKeys => format!("[budget] {key} {value}"),
            Self::Keywords => format!("{key}={value}"),
        }
    }
}

/// Why a budget cannot be used: the message names the setting and what was expected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BudgetError(pub String);

/// A frame's budget as given.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameBudget {
    /// Samples, per pixel or per frame.
    pub samples: Option<SampleBudget>,
    /// Rays per frame.
    pub rays: Option<i64>,
    /// Wall-clock seconds per frame.
    pub seconds: Option<f64>,
}

/// Refuses an average of samples per pixel outside (0, [`MAX_SPP`]].
pub fn check_spp(spp: f64, naming: Naming) -> Result<(), BudgetError> {
    if spp > 0.0 && spp <= MAX_SPP as f64 {
        return Ok(());
    }
    Err(BudgetError(format!(
        "{}: expected an average above 0 and at most {MAX_SPP} samples per pixel",
        naming.name("spp", spp)
    )))
}

impl FrameBudget {
    /// Whether any limit is given.
    pub fn is_given(&self) -> bool {
        self.samples.is_some() || self.rays.is_some() || self.seconds.is_some()
    }

    /// The shot's `[budget]`.
    pub fn of_shot(shot: &Shot) -> Self {
        let b = &shot.budget;
        Self {
            samples: b
                .samples_per_frame
                .map(|n| SampleBudget::PerFrame(n as i64)),
            rays: b.rays_per_frame.map(|n| n as i64),
            seconds: b.seconds_per_frame,
        }
    }

    /// This budget where one is given, named by `naming`, else the shot's (named by its
    /// keys).
    pub fn or_shot(self, shot: &Shot, naming: Naming) -> (Self, Naming) {
        if self.is_given() {
            (self, naming)
        } else {
            (Self::of_shot(shot), Naming::ShotKeys)
        }
    }

    /// Samples, rays and seconds per frame for a `size` frame rendered with `settings`,
    /// checked: each in range, and a sample or ray budget large enough for the
    /// first-order pass (below it most pixels would stay unsampled — black). Without a
    /// sample budget a frame takes [`DEFAULT_SPP`] per pixel, or as many as the other
    /// limits allow.
    pub fn resolve(
        self,
        size: [u32; 2],
        settings: &FrameSettings,
        naming: Naming,
    ) -> Result<(u64, Option<u64>, Option<f64>), BudgetError> {
        let fail = |m: String| Err(BudgetError(m));
        let pixels = size[0] as u64 * size[1] as u64;
        let cap = pixels * MAX_SPP as u64;
        let first = settings.first_order_samples(size[0] as usize, size[1] as usize);
        let first_note = |what: &str| {
            format!(
                "the first-order pass alone takes {first} {what} at {}×{} (an average of {:.3} per pixel); a budget below the first-order pass leaves most pixels unsampled",
                size[0],
                size[1],
                first as f64 / pixels as f64
            )
        };
        let rays = match self.rays {
            None => None,
            Some(r) if r < 1 => {
                return fail(format!(
                    "{}: expected a positive number of rays",
                    naming.name("rays_per_frame", r)
                ));
            }
            Some(r) if (r as u64) < first => {
                return fail(format!(
                    "{}: {}",
                    naming.name("rays_per_frame", r),
                    first_note("rays at least")
                ));
            }
            Some(r) => Some(r as u64),
        };
        let seconds = match self.seconds {
            Some(t) if !(t > 0.0 && t.is_finite()) => {
                return fail(format!(
                    "{}: expected a positive number of seconds",
                    naming.name("seconds_per_frame", t)
                ));
            }
            t => t,
        };
        let samples = match self.samples {
            None if rays.is_some() || seconds.is_some() => cap,
            None => DEFAULT_SPP * pixels,
            Some(SampleBudget::PerPixel(spp)) => {
                check_spp(spp, naming)?;
                let n = (spp * pixels as f64).ceil() as u64;
                if n < first {
                    return fail(format!(
                        "{}: {}",
                        naming.name("spp", spp),
                        first_note("samples")
                    ));
                }
                n
            }
            Some(SampleBudget::PerFrame(n)) => {
                let key = naming.name("samples_per_frame", n);
                if n < 1 || n as u64 > cap {
                    return fail(format!("{key}: expected 1 to {cap} ({MAX_SPP} per pixel)"));
                }
                if (n as u64) < first {
                    return fail(format!(
                        "{key}: {} (or give {}, per pixel)",
                        first_note("samples"),
                        match naming {
                            Naming::Keywords => "spp",
                            _ => "--spp",
                        }
                    ));
                }
                n as u64
            }
        };
        Ok((samples, rays, seconds))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budgets_resolve_and_name_their_source() {
        let settings = FrameSettings::default();
        // 40×30: the 1-in-8 first-order pattern has 150 pixels, two pilot samples each.
        let size = [40, 30];
        let spp = |s| FrameBudget {
            samples: Some(SampleBudget::PerPixel(s)),
            ..FrameBudget::default()
        };
        assert_eq!(
            spp(2.5).resolve(size, &settings, Naming::Flags),
            Ok((3000, None, None))
        );
        assert_eq!(
            FrameBudget::default().resolve(size, &settings, Naming::Flags),
            Ok((4800, None, None))
        );
        let e = spp(0.1)
            .resolve(size, &settings, Naming::Keywords)
            .unwrap_err();
        assert!(
            e.0.starts_with("spp=0.1: the first-order pass alone takes 300 samples at 40×30"),
            "{e}"
        );
        let e = FrameBudget {
            samples: Some(SampleBudget::PerFrame(4)),
            ..FrameBudget::default()
        }
        .resolve(size, &settings, Naming::ShotKeys)
        .unwrap_err();
        assert!(
            e.0.starts_with("[budget] samples_per_frame 4: the first-order pass"),
            "{e}"
        );
        let e = FrameBudget {
            rays: Some(100),
            ..FrameBudget::default()
        }
        .resolve(size, &settings, Naming::Flags)
        .unwrap_err();
        assert!(
            e.0.starts_with(
                "--rays-per-frame 100: the first-order pass alone takes 300 rays at least"
            ),
            "{e}"
        );
        assert_eq!(
            check_spp(0.0, Naming::Flags).unwrap_err().0,
            "--spp 0: expected an average above 0 and at most 1048576 samples per pixel"
        );
    }
}
