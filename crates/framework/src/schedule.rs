//! Where samples go: the first-order pattern (SPEC §3) and the refinement order (SPEC §6).

use attend_perception::Accuracy;

/// Which pixels the first-order pass shades.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum FirstOrderDensity {
    /// ranimove's quincunx, 1 pixel in 8: rows y ≡ 0 (mod 4) take x ≡ 0 (mod 4), rows
    /// y ≡ 2 (mod 4) take x ≡ 2 (mod 4).
    #[default]
    OneInEight,
    /// The paper's 1 in 16: rows y ≡ 0 (mod 4) only, alternate rows of that set offset
    /// by 2.
    OneInSixteen,
}

impl FirstOrderDensity {
    /// Whether pixel (x, y) belongs to the first-order pattern.
    pub fn contains(self, x: usize, y: usize) -> bool {
        match self {
            Self::OneInEight => (y % 4 == 0 && x % 4 == 0) || (y % 4 == 2 && x % 4 == 2),
            Self::OneInSixteen => y % 4 == 0 && x % 4 == if (y / 4) % 2 == 0 { 0 } else { 2 },
        }
    }

    /// The pattern's spacing in pixels: the window the fill searches.
    pub fn spacing(self) -> usize {
        4
    }
}

/// Sort key of a pixel for refinement: EC descending, then relative error descending
/// (unknown first), then sample count ascending (SPEC §6). Smaller keys come first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Priority {
    /// Error conspicuity (0 in uniform mode).
    pub ec: f32,
    /// Relative error (∞ for unknown).
    pub error: f32,
    /// Samples so far.
    pub count: u32,
    /// Pixel index (ties broken by position, so the order is total and deterministic).
    pub pixel: u32,
}

impl Priority {
    /// The key of a pixel.
    pub fn new(pixel: usize, ec: f32, accuracy: Accuracy, count: u32) -> Self {
        let error = match accuracy {
            Accuracy::Unknown => f32::INFINITY,
            Accuracy::Estimated(e) => e,
            Accuracy::Exact => 0.0,
        };
        Self {
            ec,
            error,
            count,
            pixel: pixel as u32,
        }
    }

    /// Total order: EC ↓, error ↓, count ↑, pixel ↑.
    pub fn rank(&self, o: &Self) -> std::cmp::Ordering {
        o.ec.total_cmp(&self.ec)
            .then(o.error.total_cmp(&self.error))
            .then(self.count.cmp(&o.count))
            .then(self.pixel.cmp(&o.pixel))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns_have_their_densities() {
        for (d, per) in [
            (FirstOrderDensity::OneInEight, 8),
            (FirstOrderDensity::OneInSixteen, 16),
        ] {
            let n = (0..64)
                .flat_map(|y| (0..64).map(move |x| (x, y)))
                .filter(|&(x, y)| d.contains(x, y))
                .count();
            assert_eq!(n, 64 * 64 / per);
        }
    }

    #[test]
    fn priority_order() {
        let a = Priority::new(0, 2.0, Accuracy::Estimated(0.1), 3);
        let b = Priority::new(1, 1.0, Accuracy::Unknown, 0);
        let c = Priority::new(2, 1.0, Accuracy::Estimated(0.5), 0);
        let d = Priority::new(3, 1.0, Accuracy::Estimated(0.5), 2);
        let mut v = [d, c, b, a];
        v.sort_by(Priority::rank);
        assert_eq!(v.map(|p| p.pixel), [0, 1, 2, 3]);
    }
}
