//! Importance per pixel from files: a folder of maps (`frame_NNNN.exr`, one per frame) or
//! a recorded gaze trace (CSV of `time,x,y`), each turned into the map
//! [`attend_framework::PixelImportance`] hands the framework.

use std::path::{Path, PathBuf};

use attend_perception::Viewing;

/// σ of the Gaussian a gaze sample spreads its importance with, degrees of visual angle:
/// the fovea's radius, about 1° (its diameter is about 2°; Wandell 1995, *Foundations of
/// Vision*, ch. 3).
pub const GAZE_SIGMA_DEG: f64 = 1.0;

/// Why an importance source cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ImportanceSourceError {
    /// The path is neither a folder nor a `.csv` file.
    #[error("{}: expected a folder of frame_NNNN.exr importance maps or a .csv gaze trace (time,x,y)", .0.display())]
    Kind(PathBuf),
    /// A file could not be read.
    #[error("cannot read {}: {reason}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A line of a gaze trace is malformed.
    #[error("{}:{line}: {reason}", path.display())]
    Line {
        /// The file.
        path: PathBuf,
        /// Its line, from 1.
        line: usize,
        /// What was expected.
        reason: String,
    },
    /// A map has another size than the frame.
    #[error("{}: a {found_w}×{found_h} importance map for a {w}×{h} shot", path.display())]
    Size {
        /// The file.
        path: PathBuf,
        /// The map's width.
        found_w: usize,
        /// The map's height.
        found_h: usize,
        /// The shot's width.
        w: u32,
        /// The shot's height.
        h: u32,
    },
    /// A map's value is negative or not finite.
    #[error("{}: {source}", path.display())]
    Value {
        /// The file.
        path: PathBuf,
        /// The bad value and where.
        #[source]
        source: attend_framework::ImportanceError,
    },
}

/// What an importance source says of one frame: its importance map, and where the
/// viewer looked if the source knows.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameImportance {
    /// Importance per pixel, row-major.
    pub map: Vec<f32>,
    /// Where the viewer looked, pixels (see [`attend_framework::Attention::fixations`]).
    pub fixations: Option<Vec<[f32; 2]>>,
}

impl attend_framework::PixelImportance for FrameImportance {
    fn importance(&self, _maps: &attend_framework::Maps) -> Vec<f32> {
        self.map.clone()
    }
}

/// One gaze sample: where the viewer looked at a time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GazeSample {
    /// Seconds on the shot's clock.
    pub time: f64,
    /// Column, pixels from the left edge.
    pub x: f64,
    /// Row, pixels from the top edge.
    pub y: f64,
}

/// Where importance per pixel comes from.
#[derive(Clone, Debug)]
pub enum ImportanceSource {
    /// A folder with one map per frame, `frame_NNNN.exr`: a layer or channel named
    /// `importance` or `Y`, or the only channel, or the luminance of R, G, B.
    Maps(PathBuf),
    /// A gaze trace: each frame's map is the highest of Gaussians of σ =
    /// [`GAZE_SIGMA_DEG`] around the samples in its frame interval (or the last sample
    /// before it: the eye stays where it was).
    Gaze {
        /// The trace's file (for messages).
        path: PathBuf,
        /// Its samples, in time order.
        samples: Vec<GazeSample>,
    },
}

impl ImportanceSource {
    /// A folder of maps or a `.csv` gaze trace, by what `path` is.
    pub fn open(path: &Path) -> Result<Self, ImportanceSourceError> {
        if path.is_dir() {
            return Ok(Self::Maps(path.to_path_buf()));
        }
        let csv = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        if !csv {
            return Err(ImportanceSourceError::Kind(path.to_path_buf()));
        }
        let text = std::fs::read_to_string(path).map_err(|e| ImportanceSourceError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Ok(Self::Gaze {
            path: path.to_path_buf(),
            samples: parse_gaze(path, &text)?,
        })
    }

    /// A fingerprint of what the source holds: the folder's path, or the trace's
    /// samples (FNV-1a over their bits), for a run's checkpoint to tell sources apart.
    pub fn fingerprint(&self) -> u64 {
        let mut hash = 0xcbf2_9ce4_8422_2325u64;
        let mut eat = |bytes: &[u8]| {
            for &b in bytes {
                hash = (hash ^ b as u64).wrapping_mul(0x0100_0000_01b3);
            }
        };
        match self {
            Self::Maps(dir) => eat(dir.as_os_str().as_encoded_bytes()),
            Self::Gaze { samples, .. } => {
                for s in samples {
                    for v in [s.time, s.x, s.y] {
                        eat(&v.to_bits().to_le_bytes());
                    }
                }
            }
        }
        hash
    }

    /// What the source says of frame `f`, shown at `time` for `interval` seconds, for a
    /// `size` frame seen under `viewing`: its [`Self::map`] and [`Self::fixations`].
    pub fn frame(
        &self,
        f: u32,
        time: f64,
        interval: f64,
        size: [u32; 2],
        viewing: Viewing,
    ) -> Result<FrameImportance, ImportanceSourceError> {
        Ok(FrameImportance {
            map: self.map(f, time, interval, size, viewing)?,
            fixations: self.fixations(time, interval),
        })
    }

    /// Where the viewer looked during the frame shown at `time` for `interval` seconds
    /// (a gaze trace's samples, pixels), `None` for maps or before the first sample.
    pub fn fixations(&self, time: f64, interval: f64) -> Option<Vec<[f32; 2]>> {
        match self {
            Self::Maps(_) => None,
            Self::Gaze { samples, .. } => {
                let points: Vec<[f32; 2]> = looked(samples, time, interval)
                    .iter()
                    .map(|s| [s.x as f32, s.y as f32])
                    .collect();
                (!points.is_empty()).then_some(points)
            }
        }
    }

    /// The importance map of frame `f`, shown at `time` for `interval` seconds, for a
    /// `size` frame seen under `viewing`.
    pub fn map(
        &self,
        f: u32,
        time: f64,
        interval: f64,
        size: [u32; 2],
        viewing: Viewing,
    ) -> Result<Vec<f32>, ImportanceSourceError> {
        match self {
            Self::Maps(dir) => read_map(&dir.join(format!("frame_{f:04}.exr")), size),
            Self::Gaze { samples, .. } => Ok(gaze_map(
                samples,
                time,
                interval,
                size,
                viewing.deg_to_px(GAZE_SIGMA_DEG),
            )),
        }
    }
}

/// The samples of a gaze trace: lines `time,x,y` (seconds, pixels from the top left); a
/// first line that is not numbers is a header; blank lines and `#` comments are skipped.
pub fn parse_gaze(path: &Path, text: &str) -> Result<Vec<GazeSample>, ImportanceSourceError> {
    let mut samples = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let numbers: Vec<Option<f64>> = fields
            .iter()
            .map(|f| f.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect();
        if samples.is_empty() && k == first_line(text) && numbers.iter().all(Option::is_none) {
            continue;
        }
        let bad = |reason: String| ImportanceSourceError::Line {
            path: path.to_path_buf(),
            line: k + 1,
            reason,
        };
        let [Some(time), Some(x), Some(y)] = numbers[..] else {
            return Err(bad(format!(
                "expected three numbers time,x,y (seconds, pixels), found \"{line}\""
            )));
        };
        if let Some(last) = samples.last().map(|s: &GazeSample| s.time)
            && time < last
        {
            return Err(bad(format!(
                "time {time} comes before the previous sample's {last}: expected samples in time order"
            )));
        }
        samples.push(GazeSample { time, x, y });
    }
    if samples.is_empty() {
        return Err(ImportanceSourceError::Line {
            path: path.to_path_buf(),
            line: text.lines().count().max(1),
            reason: "no gaze samples (expected lines time,x,y)".into(),
        });
    }
    Ok(samples)
}

/// Index of the first line that is neither blank nor a comment.
fn first_line(text: &str) -> usize {
    text.lines()
        .position(|l| {
            let l = l.trim();
            !l.is_empty() && !l.starts_with('#')
        })
        .unwrap_or(0)
}

/// The samples of a frame shown at `time` for `interval` seconds: those in [time, time +
/// interval), or, where none is, the last one before (the eye stays where it was); none
/// before the first sample.
pub fn looked(samples: &[GazeSample], time: f64, interval: f64) -> &[GazeSample] {
    let end = time + interval.max(0.0);
    let start = samples.partition_point(|s| s.time < time);
    let stop = samples.partition_point(|s| s.time < end);
    if stop > start {
        &samples[start..stop]
    } else if start > 0 {
        &samples[start - 1..start]
    } else {
        &[]
    }
}

/// The importance map of the samples [`looked`] at in a frame — without any, 1
/// everywhere — each a Gaussian of `sigma_px` around where it looked, the highest where
/// they overlap.
pub fn gaze_map(
    samples: &[GazeSample],
    time: f64,
    interval: f64,
    [w, h]: [u32; 2],
    sigma_px: f64,
) -> Vec<f32> {
    let looked = looked(samples, time, interval);
    let n = w as usize * h as usize;
    if looked.is_empty() {
        return vec![1.0; n];
    }
    let inverse = 1.0 / (2.0 * sigma_px.max(1e-6).powi(2));
    (0..n)
        .map(|i| {
            let (x, y) = ((i % w as usize) as f64 + 0.5, (i / w as usize) as f64 + 0.5);
            looked
                .iter()
                .map(|s| (-((x - s.x).powi(2) + (y - s.y).powi(2)) * inverse).exp())
                .fold(0.0, f64::max) as f32
        })
        .collect()
}

/// Reads an importance map from an OpenEXR file and checks it against the frame's size.
pub fn read_map(path: &Path, [w, h]: [u32; 2]) -> Result<Vec<f32>, ImportanceSourceError> {
    use exr::prelude::*;
    let read_error = |reason: String| ImportanceSourceError::Read {
        path: path.to_path_buf(),
        reason,
    };
    let image = read_all_flat_layers_from_file(path).map_err(|e| read_error(e.to_string()))?;
    let layer = image
        .layer_data
        .first()
        .ok_or_else(|| read_error("the file has no layers".into()))?;
    let size = layer.size;
    if (size.width(), size.height()) != (w as usize, h as usize) {
        return Err(ImportanceSourceError::Size {
            path: path.to_path_buf(),
            found_w: size.width(),
            found_h: size.height(),
            w,
            h,
        });
    }
    let named = |layer: &Layer<AnyChannels<FlatSamples>>, name: &str| {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name.to_string() == name)
            .map(|c| c.sample_data.values_as_f32().collect::<Vec<f32>>())
    };
    let by_layer = image.layer_data.iter().find_map(|l| {
        (l.attributes
            .layer_name
            .as_ref()
            .map(|n| n.to_string())
            .as_deref()
            == Some("importance"))
        .then(|| l.channel_data.list.first())
        .flatten()
        .map(|c| c.sample_data.values_as_f32().collect::<Vec<f32>>())
    });
    let channels = &layer.channel_data.list;
    let values = by_layer
        .or_else(|| named(layer, "importance"))
        .or_else(|| named(layer, "Y"))
        .or_else(|| {
            (channels.len() == 1).then(|| channels[0].sample_data.values_as_f32().collect())
        })
        .or_else(|| {
            let [r, g, b] = ["R", "G", "B"].map(|c| named(layer, c));
            let (r, g, b) = (r?, g?, b?);
            Some(
                (0..r.len())
                    .map(|i| {
                        attend_perception::ec::luminance([r[i], g[i], b[i]]) as f32
                    })
                    .collect(),
            )
        })
        .ok_or_else(|| {
            let names: Vec<String> = channels.iter().map(|c| c.name.to_string()).collect();
            read_error(format!(
                "expected a layer or channel \"importance\" or \"Y\", one channel, or R, G, B (it has {})",
                names.join(", ")
            ))
        })?;
    attend_framework::attention::check(&values, w as usize, h as usize).map_err(|source| {
        ImportanceSourceError::Value {
            path: path.to_path_buf(),
            source,
        }
    })?;
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_gaze_trace_parses_with_a_header_and_names_bad_lines() {
        let p = Path::new("gaze.csv");
        let s = parse_gaze(p, "time,x,y\n# a comment\n0.0, 10, 20\n\n0.04,11,21\n").unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(
            s[1],
            GazeSample {
                time: 0.04,
                x: 11.0,
                y: 21.0
            }
        );
        let e = parse_gaze(p, "0,1,2\n0.1,1\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "gaze.csv:2: expected three numbers time,x,y (seconds, pixels), found \"0.1,1\""
        );
        let e = parse_gaze(p, "0.2,1,2\n0.1,1,2\n").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("gaze.csv:2: time 0.1 comes before"),
            "{e}"
        );
        let e = parse_gaze(p, "time,x,y\n").unwrap_err();
        assert!(e.to_string().contains("no gaze samples"), "{e}");
        let e = parse_gaze(p, "0,1,2\nx,y,z\n").unwrap_err();
        assert!(e.to_string().starts_with("gaze.csv:2:"), "{e}");
    }

    #[test]
    fn a_gaze_map_peaks_where_the_eye_looked_and_falls_off_by_its_sigma() {
        let s = [
            GazeSample {
                time: 0.0,
                x: 5.5,
                y: 3.5,
            },
            GazeSample {
                time: 1.0,
                x: 15.5,
                y: 3.5,
            },
        ];
        let (w, h) = (20u32, 8u32);
        // Frame [0, 0.5): the first sample only.
        let m = gaze_map(&s, 0.0, 0.5, [w, h], 2.0);
        assert_eq!(m[3 * 20 + 5], 1.0);
        // One σ away: e^{-1/2}.
        assert!((m[3 * 20 + 7] - (-0.5f32).exp()).abs() < 1e-6);
        assert!(m[3 * 20 + 15] < 1e-5);
        // Frame [0.5, 1): no sample in it, the eye stays where it was.
        assert_eq!(gaze_map(&s, 0.5, 0.5, [w, h], 2.0), m);
        // Frame [0, 2): both, the highest where they overlap.
        let both = gaze_map(&s, 0.0, 2.0, [w, h], 2.0);
        assert_eq!((both[3 * 20 + 5], both[3 * 20 + 15]), (1.0, 1.0));
        // Before the first sample: no gaze, no preference.
        assert!(
            gaze_map(&s[1..], 0.0, 0.5, [w, h], 2.0)
                .iter()
                .all(|&v| v == 1.0)
        );
    }

    #[test]
    fn a_gaze_trace_says_where_the_viewer_looked_in_each_frame() {
        let source = ImportanceSource::Gaze {
            path: "gaze.csv".into(),
            samples: vec![
                GazeSample {
                    time: 0.0,
                    x: 5.0,
                    y: 3.0,
                },
                GazeSample {
                    time: 0.01,
                    x: 6.0,
                    y: 3.0,
                },
                GazeSample {
                    time: 1.0,
                    x: 15.0,
                    y: 4.0,
                },
            ],
        };
        assert_eq!(
            source.fixations(0.0, 0.5),
            Some(vec![[5.0, 3.0], [6.0, 3.0]])
        );
        // No sample in the frame: the last one before.
        assert_eq!(source.fixations(0.5, 0.25), Some(vec![[6.0, 3.0]]));
        assert_eq!(source.fixations(-1.0, 0.5), None);
        assert_eq!(
            ImportanceSource::Maps("maps".into()).fixations(0.0, 1.0),
            None
        );
    }

    #[test]
    fn an_importance_source_is_a_folder_or_a_csv() {
        let e = ImportanceSource::open(Path::new("nowhere.exr")).unwrap_err();
        assert!(e.to_string().contains("expected a folder"), "{e}");
        let e = ImportanceSource::open(Path::new("missing.csv")).unwrap_err();
        assert!(e.to_string().starts_with("cannot read missing.csv"), "{e}");
    }
}
