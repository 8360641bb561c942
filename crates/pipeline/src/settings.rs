//! The frame settings a shot asks for.

use attend_framework::FrameSettings;
use attend_perception::Viewing;
use attend_scene::{Shot, ViewingSpec};

/// The frame settings a shot asks for, budgets aside: viewing conditions, frame rate,
/// shutter, noticeable difference and the `[model]` section.
pub fn frame_settings(shot: &Shot, shutter: f32, jnd: f64) -> FrameSettings {
    use attend_framework::{Estimator, FirstOrderDensity, Ranking};
    use attend_perception::{CsfVariant, Eccentricity, Neighbourhood, Pursuit};
    use attend_scene::shot::{
        CsfSpec, EccentricitySpec, EstimatorSpec, FirstOrderSpec, ModelPreset, PursuitSpec,
        RankingSpec, ReuseCheckSpec, SaliencySpec,
    };
    let m = shot.model;
    let mut s = match m.preset {
        ModelPreset::Attend => FrameSettings::default(),
        ModelPreset::Paper => FrameSettings::paper(),
    };
    s.viewing = viewing(shot);
    s.ec.fps = shot.frames.fps as f64;
    s.ec.shutter = shutter as f64;
    s.ec.nd = jnd;
    if let Some(e) = m.estimator {
        s.estimator = match e {
            EstimatorSpec::Pilot => Estimator::Pilot,
            EstimatorSpec::Paper => Estimator::Paper,
        };
        if e == EstimatorSpec::Pilot {
            s.pilot_samples = s.pilot_samples.max(attend_framework::PILOT_SAMPLES);
        }
    }
    if let Some(r) = m.ranking {
        s.ranking = match r {
            RankingSpec::Gain => Ranking::Gain,
            RankingSpec::Level => Ranking::Level,
        };
    }
    s.pooling = m.pooling.unwrap_or(s.pooling);
    s.equal_share = m.equal_share.unwrap_or(s.equal_share);
    s.equal_falloff = m.equal_falloff.unwrap_or(s.equal_falloff);
    use attend_perception::eccentricity as ecc;
    s.ec.eccentricity = match m.eccentricity {
        None => s.ec.eccentricity,
        Some(EccentricitySpec::None) => Eccentricity::None,
        Some(EccentricitySpec::GeislerPerry) => Eccentricity::GeislerPerry {
            alpha: ecc::GEISLER_PERRY_ALPHA,
            e2_deg: ecc::GEISLER_PERRY_E2_DEG,
        },
        Some(EccentricitySpec::Magnification) => Eccentricity::magnification(),
    };
    s.ec.eccentricity = match s.ec.eccentricity {
        Eccentricity::GeislerPerry { alpha, e2_deg } => Eccentricity::GeislerPerry {
            alpha: m.eccentricity_alpha.unwrap_or(alpha),
            e2_deg: m.eccentricity_e2_deg.unwrap_or(e2_deg),
        },
        Eccentricity::Magnification { c, q } => Eccentricity::Magnification {
            c: m.eccentricity_c.unwrap_or(c),
            q: m.eccentricity_q.unwrap_or(q),
        },
        Eccentricity::None => Eccentricity::None,
    };
    if let Some(p) = m.pursuit {
        s.ec.tracking.pursuit = match p {
            PursuitSpec::TaskObject => Pursuit::TaskObject,
            PursuitSpec::Saliency => Pursuit::Saliency,
        };
    }
    s.ec.tracking.drift_floor = m.drift_floor.unwrap_or(s.ec.tracking.drift_floor);
    if let Some(c) = m.csf {
        s.ec.csf.variant = match c {
            CsfSpec::Paper => CsfVariant::Paper,
            CsfSpec::Ranimove => CsfVariant::Ranimove,
        };
    }
    s.ec.cell_deg = m.cell_deg.unwrap_or(s.ec.cell_deg);
    if let Some(n) = m.saliency {
        s.ec.saliency = match n {
            SaliencySpec::Disc => Neighbourhood::Disc,
            SaliencySpec::Cross => Neighbourhood::Cross,
        };
    }
    if let Some(f) = m.first_order {
        s.first_order = match f {
            FirstOrderSpec::OneInEight => FirstOrderDensity::OneInEight,
            FirstOrderSpec::OneInSixteen => FirstOrderDensity::OneInSixteen,
        };
    }
    s.pilot_samples = m.pilot_samples.unwrap_or(s.pilot_samples);
    if let Some(r) = m.reuse_check {
        s.reuse_check = match r {
            ReuseCheckSpec::Pooled => attend_framework::ibr::ReuseCheck::Pooled,
            ReuseCheckSpec::Paper => attend_framework::ibr::ReuseCheck::Paper,
        };
    }
    s.saliency_weight = m.bottom_up.unwrap_or(s.saliency_weight);
    s
}

/// Pixels per degree of the shot's viewing conditions.
pub fn viewing(shot: &Shot) -> Viewing {
    match shot.viewing {
        ViewingSpec::Screen {
            width_m,
            distance_m,
        } => Viewing::from_screen(shot.resolution[0], width_m, distance_m),
        ViewingSpec::PixelsPerDegree(p) => Viewing::from_ppd(p),
    }
}
