//! `stats.jsonl`: one JSON record per rendered frame, written and read with serde (a
//! resumed render keeps the records of the frames before it; `attend render --report`
//! plots them; the Python package hands each frame's record over as a dict).

use std::path::Path;

use serde::{Deserialize, Serialize};

/// Why the records could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StatsError {
    /// The file could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A line is not a frame record.
    #[error("{}:{line}: not a frame record", path.display())]
    Record {
        /// The file.
        path: std::path::PathBuf,
        /// The line, from 1.
        line: usize,
        /// Why.
        #[source]
        source: serde_json::Error,
    },
}

/// File name of the records in a render's output folder (and in each chunk's folder).
pub const FILE: &str = "stats.jsonl";

/// A frame's budget, as given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BudgetRecord {
    /// Samples per frame (with a carried-over share).
    pub samples: u64,
    /// Rays per frame, if limited.
    pub rays: Option<u64>,
    /// Seconds per frame, if limited.
    pub seconds: Option<f64>,
}

/// Seconds per stage of Figure 9, in its order (the framework's
/// [`attend_framework::STAGES`] between the scene update and the output).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    /// Scene update (animation, instance BVH).
    pub scene: f64,
    /// Object, depth and motion maps, task map.
    pub maps: f64,
    /// The sparse first-order pass.
    pub first_order: f64,
    /// Reuse of the previous frame.
    pub ibr: f64,
    /// Error estimate.
    pub error_map: f64,
    /// Error-conspicuity map.
    pub ec_map: f64,
    /// Ordering the refinement.
    pub ordering: f64,
    /// Refinement (shading).
    pub refinement: f64,
    /// Fill and motion blur.
    pub filtering: f64,
    /// Writing the frame and its maps.
    pub output: f64,
}

impl StageSeconds {
    /// From the scene update, the framework's per-stage seconds (in
    /// [`attend_framework::STAGES`] order) and the output time.
    pub fn new(scene: f64, stages: [f64; attend_framework::STAGES.len()], output: f64) -> Self {
        let [
            maps,
            first_order,
            ibr,
            error_map,
            ec_map,
            ordering,
            refinement,
            filtering,
        ] = stages;
        Self {
            scene,
            maps,
            first_order,
            ibr,
            error_map,
            ec_map,
            ordering,
            refinement,
            filtering,
            output,
        }
    }

    /// (name, seconds) in the order of Figure 9.
    pub fn named(&self) -> [(&'static str, f64); 10] {
        [
            ("scene", self.scene),
            ("maps", self.maps),
            ("first_order", self.first_order),
            ("ibr", self.ibr),
            ("error_map", self.error_map),
            ("ec_map", self.ec_map),
            ("ordering", self.ordering),
            ("refinement", self.refinement),
            ("filtering", self.filtering),
            ("output", self.output),
        ]
    }
}

/// One line of `stats.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// Frame number.
    pub frame: u32,
    /// Scene time, seconds.
    pub time: f32,
    /// The frame's budget.
    pub budget: BudgetRecord,
    /// Seconds per stage.
    pub seconds: StageSeconds,
    /// Wall-clock seconds of the whole frame.
    pub total_seconds: f64,
    /// Samples taken.
    pub samples: u64,
    /// Rays traced.
    pub rays: u64,
    /// Share of the pixels refined beyond the first-order pass.
    pub refined_share: f64,
    /// Share of the pixels reused from the previous frame.
    pub reused_share: f64,
    /// Largest error conspicuity left (JND; null where the mode keeps no EC map).
    pub ec_max: Option<f32>,
    /// Mean error conspicuity left.
    pub ec_mean: Option<f64>,
    /// Refinement rounds.
    pub rounds: u32,
    /// Why the frame stopped.
    pub stop: String,
}

impl FrameRecord {
    /// The record of frame `frame` at scene time `time`: its budget, the scene update's
    /// and the output's seconds, its wall-clock seconds and the framework's statistics.
    /// A non-finite EC (a mode that keeps no EC map) is recorded as null.
    pub fn new(
        frame: u32,
        time: f32,
        budget: BudgetRecord,
        (scene, output, total_seconds): (f64, f64, f64),
        s: &attend_framework::FrameStats,
    ) -> Self {
        Self {
            frame,
            time,
            budget,
            seconds: StageSeconds::new(scene, s.seconds, output),
            total_seconds,
            samples: s.samples,
            rays: s.rays,
            refined_share: s.refined_share,
            reused_share: s.reused_share,
            ec_max: Some(s.ec_max).filter(|v| v.is_finite()),
            ec_mean: Some(s.ec_mean).filter(|v| v.is_finite()),
            rounds: s.rounds,
            stop: s.stop.name().to_string(),
        }
    }

    /// The record as one JSON line (no newline).
    pub fn line(&self) -> String {
        serde_json::to_string(self).expect("a frame record serialises")
    }
}

/// The records of `path`, in file order; a line that is not a record is an error naming
/// it.
pub fn read(path: &Path) -> Result<Vec<FrameRecord>, StatsError> {
    let text = std::fs::read_to_string(path).map_err(|source| StatsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| {
            serde_json::from_str(l).map_err(|source| StatsError::Record {
                path: path.to_path_buf(),
                line: n + 1,
                source,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record survives the round trip, keeps the framework's stage names in order,
    /// and a NaN EC (a mode with no EC map) is written as JSON null, not as `NaN`.
    #[test]
    fn records_round_trip_and_stay_json() {
        let stats = attend_framework::FrameStats {
            samples: 29990,
            rays: 120000,
            refined_share: 0.5,
            ec_max: f32::NAN,
            ec_mean: 0.3,
            stop: attend_framework::Stop::Samples,
            rounds: 7,
            reused_share: 0.25,
            seconds: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
        };
        let budget = BudgetRecord {
            samples: 30000,
            rays: None,
            seconds: Some(2.0),
        };
        let r = FrameRecord::new(3, 0.125, budget, (0.1, 0.5, 36.6), &stats);
        let line = r.line();
        assert!(line.starts_with("{\"frame\":3,"), "{line}");
        assert!(line.contains("\"ec_max\":null") && line.contains("\"stop\":\"samples\""));
        assert_eq!(serde_json::from_str::<FrameRecord>(&line).unwrap(), r);
        let names: Vec<&str> = r.seconds.named().iter().map(|s| s.0).collect();
        assert_eq!(&names[1..9], &attend_framework::STAGES[..]);
        assert_eq!(r.seconds.named()[8].1, 8.0);
        assert_eq!(r.seconds.named()[9].1, 0.5);
    }
}
