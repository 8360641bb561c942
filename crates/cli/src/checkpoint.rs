//! The state `attend render` needs to continue a run: the last finished frame's maps,
//! sample sums and error estimates (what image-based reuse reads), plus the parameters
//! of the run, so a resumed run gives the same frames as an uninterrupted one.
//!
//! Format (little-endian): magic `ATTENDCK`, version u32, the run key (length-prefixed
//! UTF-8; version 3: one `name=value` line per thing the frames depend on, see
//! [`RunKey`]), frame u32, (version 2:) the budget carried to the next frame — samples u64,
//! rays u64, seconds f64 —, width u32, height u32, then per pixel: object u32, depth f32,
//! sum 3×f32, sum of squares 3×f32, count u32, accuracy (tag u8, value f32), and
//! (version 4) the estimate reused from the frame before — prior colour 3×f32, weight
//! f32 —, which the next frame's reuse reads as part of the pixel's mean. Earlier
//! versions lost it, so a run resumed from one would not give an uninterrupted run's
//! frames: they are refused, naming --restart.

use std::path::Path;

use anyhow::{Context, Result, bail};
use attend_framework::{Previous, Samples};
use attend_perception::Accuracy;

const MAGIC: &[u8; 8] = b"ATTENDCK";
const VERSION: u32 = 4;

/// What a run's frames depend on, thing by thing: a checkpoint continues only the run it
/// was written for, and a refusal names what changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunKey(Vec<(String, String)>);

/// Prefix of a value recorded by its fingerprint only.
const DIGEST: &str = "digest ";

impl RunKey {
    /// Adds a value shown as it is (a setting from the command line).
    pub fn value(mut self, name: &str, value: impl std::fmt::Display) -> Self {
        self.0.push((name.to_owned(), value.to_string()));
        self
    }

    /// Adds a value recorded by its fingerprint (a scene, a task).
    pub fn digest(mut self, name: &str, fingerprint: u64) -> Self {
        self.0
            .push((name.to_owned(), format!("{DIGEST}{fingerprint:016x}")));
        self
    }

    fn encode(&self) -> String {
        self.0.iter().map(|(k, v)| format!("{k}={v}\n")).collect()
    }

    /// What differs between the run this key describes and the one a checkpoint was
    /// written for (`stored`, its encoded key), one phrase each; `None` for a key this
    /// attend cannot read (an older version's).
    fn differences(&self, stored: &str) -> Option<Vec<String>> {
        let old: Vec<(&str, &str)> = stored
            .lines()
            .map(|l| l.split_once('='))
            .collect::<Option<_>>()?;
        let find = |name: &str| old.iter().find(|(k, _)| *k == name).map(|kv| kv.1);
        let mut out = Vec::new();
        for (name, new) in &self.0 {
            match find(name) {
                Some(v) if v == new => {}
                Some(v) if v.starts_with(DIGEST) || new.starts_with(DIGEST) => {
                    out.push(format!("the {name} changed"))
                }
                Some(v) => out.push(format!("{name} {v} then, {new} now")),
                None => out.push(format!("{name} not recorded then")),
            }
        }
        for (name, _) in &old {
            if !self.0.iter().any(|(k, _)| k == name) {
                out.push(format!("{name} recorded then, not now"));
            }
        }
        Some(out)
    }
}

/// Budget a frame left unspent, carried to the next one (`carry_over`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Carry {
    /// Samples.
    pub samples: u64,
    /// Rays.
    pub rays: u64,
    /// Seconds.
    pub seconds: f64,
}
/// File name of the checkpoint inside the output folder.
pub const FILE: &str = "checkpoint.bin";

/// Encodes the state after `frame`.
pub fn encode(key: &RunKey, frame: u32, carry: Carry, f: &Previous) -> Vec<u8> {
    let key = key.encode();
    let n = f.width * f.height;
    let mut b = Vec::with_capacity(32 + key.len() + n * 61);
    b.extend(MAGIC);
    b.extend(VERSION.to_le_bytes());
    b.extend((key.len() as u32).to_le_bytes());
    b.extend(key.as_bytes());
    b.extend(frame.to_le_bytes());
    b.extend(carry.samples.to_le_bytes());
    b.extend(carry.rays.to_le_bytes());
    b.extend(carry.seconds.to_le_bytes());
    b.extend((f.width as u32).to_le_bytes());
    b.extend((f.height as u32).to_le_bytes());
    for i in 0..n {
        b.extend(f.object[i].to_le_bytes());
        b.extend(f.depth[i].to_le_bytes());
        for v in f.samples.sum[i].iter().chain(&f.samples.sum_sq[i]) {
            b.extend(v.to_le_bytes());
        }
        b.extend(f.samples.count[i].to_le_bytes());
        let (tag, v) = match f.accuracy[i] {
            Accuracy::Unknown => (0u8, 0.0f32),
            Accuracy::Estimated(e) => (1, e),
            Accuracy::Exact => (2, 0.0),
        };
        b.push(tag);
        b.extend(v.to_le_bytes());
        let prior = f.samples.prior[i];
        for v in prior.color.iter().chain([&prior.weight]) {
            b.extend(v.to_le_bytes());
        }
    }
    b
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8]> {
        let s = self
            .b
            .get(self.at..self.at + n)
            .context("the checkpoint is truncated")?;
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(
            self.take(8)?.try_into().expect("8 bytes"),
        ))
    }
    fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(
            self.take(4)?.try_into().expect("4 bytes"),
        ))
    }
}

/// Reads a checkpoint; `None` when the folder has none. Errors name the file and say
/// what is wrong (another run's state — naming what changed —, a damaged file).
pub fn load(dir: &Path, key: &RunKey) -> Result<Option<(u32, Carry, Previous)>> {
    let path = dir.join(FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let ctx = |m: &str| format!("{}: {m}", path.display());
    let mut r = Reader { b: &bytes, at: 0 };
    if r.take(8).with_context(|| ctx("not a checkpoint"))? != MAGIC {
        bail!(ctx("not an attend checkpoint"));
    }
    let version = r.u32().with_context(|| ctx("truncated"))?;
    if !(1..=VERSION).contains(&version) {
        bail!(ctx(&format!(
            "checkpoint version {version}, this attend reads {VERSION}"
        )));
    }
    let klen = r.u32().with_context(|| ctx("truncated"))? as usize;
    let stored =
        String::from_utf8_lossy(r.take(klen).with_context(|| ctx("truncated"))?).into_owned();
    let advice = "Use --restart to render the frames again, or another --out folder";
    match key.differences(&stored).filter(|_| version >= 4) {
        Some(d) if d.is_empty() => {}
        Some(d) => bail!(
            "{} was written for a different render: {}. {advice}.",
            path.display(),
            d.join("; ")
        ),
        None => bail!(
            "{} was written by an earlier attend, which recorded less of what its frames depend on and of the pixels it reused. {advice}.",
            path.display()
        ),
    }
    let frame = r.u32().with_context(|| ctx("truncated"))?;
    let carry = if version >= 2 {
        Carry {
            samples: r.u64()?,
            rays: r.u64()?,
            seconds: f64::from_bits(r.u64()?),
        }
    } else {
        Carry::default()
    };
    let (w, h) = (r.u32()? as usize, r.u32()? as usize);
    let n = w
        .checked_mul(h)
        .filter(|&n| n <= 1 << 28)
        .with_context(|| ctx("absurd size"))?;
    let (mut object, mut depth) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut samples = Samples::new(n);
    let mut accuracy = Vec::with_capacity(n);
    for i in 0..n {
        object.push(r.u32().with_context(|| ctx("truncated"))?);
        depth.push(r.f32()?);
        for k in 0..3 {
            samples.sum[i][k] = r.f32()?;
        }
        for k in 0..3 {
            samples.sum_sq[i][k] = r.f32()?;
        }
        samples.count[i] = r.u32()?;
        let tag = r.take(1)?[0];
        let v = r.f32()?;
        accuracy.push(match tag {
            0 => Accuracy::Unknown,
            1 => Accuracy::Estimated(v),
            2 => Accuracy::Exact,
            t => bail!(ctx(&format!("bad accuracy tag {t}"))),
        });
        let color = [r.f32()?, r.f32()?, r.f32()?];
        samples.prior[i] = attend_framework::Prior {
            color,
            weight: r.f32()?,
        };
    }
    if r.at != bytes.len() {
        bail!(ctx("trailing bytes"));
    }
    Ok(Some((
        frame,
        carry,
        Previous {
            width: w,
            height: h,
            object,
            depth,
            samples,
            accuracy,
        },
    )))
}
