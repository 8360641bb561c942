//! `attend eval sweep`: quality against cost. One frame of a shot is rendered in each
//! mode at each budget with several seeds, every render is judged against a converged
//! reference on each region (whole frame, task objects dilated by 1°, the rest), and the
//! results go to one folder: `results.csv` (one row per render and region), the curves
//! (`curves/METRIC.svg` and `.png`, mean ± sd over the seeds, one line per mode, one panel
//! per region), `savings.csv` (the budget plain equal-spp rendering needs to match each
//! other mode's quality, per region and metric, interpolated on the uniform curve), the
//! first seed's images and maps, and `report.html` to look at all of it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use attend_eval::{Comparison, Display, Image, Region, Regions};
use attend_framework::{FrameSettings, Mode, render_frame};
use attend_scene::Shot;
use attend_trace::MeshBvhs;
use glam::Vec3;
use serde::Serialize;

use crate::bench::{Reference, reference_image};
use crate::output;
use crate::render::{traced_frame, viewing};

/// What a sweep's budgets count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BudgetUnit {
    /// Samples per pixel, averaged over the frame (deterministic).
    Spp,
    /// Seconds per frame (what a user waits; not repeatable to the sample).
    Seconds,
}

impl BudgetUnit {
    /// Short form: in `results.csv`, file names and tables.
    pub fn short(self) -> &'static str {
        match self {
            BudgetUnit::Spp => "spp",
            BudgetUnit::Seconds => "s",
        }
    }

    /// Axis label.
    pub fn axis(self) -> &'static str {
        match self {
            BudgetUnit::Spp => "samples per pixel (frame average)",
            BudgetUnit::Seconds => "seconds per frame",
        }
    }
}

/// Options of a sweep.
pub struct SweepJob<'a> {
    /// The shot (its task defines the task objects, its viewing the display).
    pub shot: &'a Shot,
    /// Frame to render.
    pub frame: u32,
    /// Modes to render.
    pub modes: Vec<Mode>,
    /// Budgets of every mode, in `unit`s.
    pub budgets: Vec<f64>,
    /// What the budgets count.
    pub unit: BudgetUnit,
    /// Further budgets of the uniform mode alone, so that its curve reaches the quality
    /// the other modes reach at their largest budgets.
    pub uniform_budgets: Vec<f64>,
    /// Seeds per render.
    pub seeds: u32,
    /// The converged reference.
    pub reference: Reference,
    /// Where to save a reference rendered here.
    pub save_reference: Option<PathBuf>,
    /// The shot's frame settings (budget and mode are set per render).
    pub settings: FrameSettings,
    /// Output folder.
    pub out: PathBuf,
    /// The command line, for the report.
    pub command: String,
}

/// A mode's name as the command line spells it.
pub fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Task => "task",
        Mode::Adaptive => "adaptive",
        Mode::Uniform => "uniform",
    }
}

/// One render judged on one region: a row of `results.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct Record {
    /// Mode.
    pub mode: &'static str,
    /// Budget, in the sweep's [`BudgetUnit`].
    pub budget: f64,
    /// Seed of the render.
    pub seed: u64,
    /// Region.
    pub region: &'static str,
    /// Pixels in the region.
    pub pixels: usize,
    /// Mean samples per pixel the render spent in the region.
    pub region_spp: f64,
    /// relMSE.
    pub relmse: f64,
    /// Mean LDR-FLIP.
    pub flip_ldr: f64,
    /// Mean HDR-FLIP.
    pub flip_hdr: f64,
    /// ColorVideoVDP JOD of the test inside the region (reference elsewhere).
    pub jod: Option<f32>,
    /// Foveated LDR-FLIP of the whole frame (the same on each of a render's rows).
    pub foveated_flip_ldr: Option<f64>,
    /// Seconds the render took.
    pub render_s: f64,
    /// Seconds the judging took (all regions).
    pub judge_s: f64,
}

/// A judged quantity, as the curves and savings use it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// relMSE: lower is better, log axis.
    RelMse,
    /// LDR-FLIP: lower is better, log axis.
    FlipLdr,
    /// HDR-FLIP: lower is better, log axis.
    FlipHdr,
    /// ColorVideoVDP JOD: higher is better (10 = no visible difference), linear axis.
    Jod,
}

impl Metric {
    /// Every metric, in the report's order.
    pub const ALL: [Metric; 4] = [
        Metric::RelMse,
        Metric::FlipLdr,
        Metric::FlipHdr,
        Metric::Jod,
    ];

    /// Column name in `results.csv` (and file name of its curves).
    pub fn key(self) -> &'static str {
        match self {
            Metric::RelMse => "relmse",
            Metric::FlipLdr => "flip_ldr",
            Metric::FlipHdr => "flip_hdr",
            Metric::Jod => "jod",
        }
    }

    /// Label for people.
    pub fn label(self) -> &'static str {
        match self {
            Metric::RelMse => "relMSE",
            Metric::FlipLdr => "LDR-FLIP",
            Metric::FlipHdr => "HDR-FLIP",
            Metric::Jod => "ColorVideoVDP (JOD)",
        }
    }

    /// Whether larger values are better.
    pub fn higher_is_better(self) -> bool {
        self == Metric::Jod
    }

    /// The value of a record, if it has one.
    pub fn of(self, r: &Record) -> Option<f64> {
        match self {
            Metric::RelMse => Some(r.relmse),
            Metric::FlipLdr => Some(r.flip_ldr),
            Metric::FlipHdr => Some(r.flip_hdr),
            Metric::Jod => r.jod.map(f64::from),
        }
    }
}

/// Mean ± sd of a metric over the seeds at one budget.
#[derive(Clone, Copy, Debug)]
pub struct Point {
    /// Budget, spp.
    pub budget: f64,
    /// Mean over seeds.
    pub mean: f64,
    /// Sample standard deviation over seeds (0 for one seed).
    pub sd: f64,
}

/// A mode's curve of one metric on one region.
pub fn curve(records: &[Record], mode: &str, region: &str, metric: Metric) -> Vec<Point> {
    curve_by(records, mode, region, |r| metric.of(r))
}

/// Mean ± sd over the seeds of any per-record quantity, budget by budget (ascending).
pub fn curve_by(
    records: &[Record],
    mode: &str,
    region: &str,
    value: impl Fn(&Record) -> Option<f64>,
) -> Vec<Point> {
    let mut budgets: Vec<f64> = records
        .iter()
        .filter(|r| r.mode == mode && r.region == region)
        .map(|r| r.budget)
        .collect();
    budgets.sort_by(f64::total_cmp);
    budgets.dedup();
    budgets
        .into_iter()
        .filter_map(|b| {
            let xs: Vec<f64> = records
                .iter()
                .filter(|r| r.mode == mode && r.region == region && r.budget == b)
                .filter_map(&value)
                .collect();
            (!xs.is_empty()).then(|| {
                let (mean, sd) = crate::bench::mean_sd(&xs);
                Point {
                    budget: b,
                    mean,
                    sd,
                }
            })
        })
        .collect()
}

/// The budget at which `curve` (ascending budgets) reaches `target`: the first crossing,
/// interpolated linearly in log budget and in the metric (its log where the axis is
/// logarithmic). `Err(true)` if the curve is already better at its smallest budget (the
/// match lies below it), `Err(false)` if it never gets there.
pub fn matching_budget(curve: &[Point], target: f64, metric: Metric) -> Result<f64, bool> {
    let better = |q: f64| {
        if metric.higher_is_better() {
            q >= target
        } else {
            q <= target
        }
    };
    let scale = |q: f64| {
        if metric.higher_is_better() {
            q
        } else {
            q.max(f64::MIN_POSITIVE).ln()
        }
    };
    let first = curve.iter().position(|p| better(p.mean)).ok_or(false)?;
    if first == 0 {
        return if curve[0].mean == target {
            Ok(curve[0].budget)
        } else {
            Err(true)
        };
    }
    let (a, b) = (curve[first - 1], curve[first]);
    let (qa, qb, qt) = (scale(a.mean), scale(b.mean), scale(target));
    let u = if qb == qa {
        1.0
    } else {
        ((qt - qa) / (qb - qa)).clamp(0.0, 1.0)
    };
    Ok((a.budget.ln() + u * (b.budget.ln() - a.budget.ln())).exp())
}

/// One row of `savings.csv`: what plain equal-spp rendering needs to match `mode` at
/// `budget` on `region` by `metric`.
#[derive(Clone, Debug)]
pub struct Saving {
    /// The mode matched.
    pub mode: &'static str,
    /// Its budget, spp.
    pub budget: f64,
    /// Region.
    pub region: &'static str,
    /// Metric.
    pub metric: Metric,
    /// The mode's mean quality there.
    pub quality: f64,
    /// The uniform budget that matches it, or the bound it lies beyond.
    pub uniform: Result<f64, bool>,
    /// The uniform curve's smallest and largest budgets (the bounds of a match).
    pub range: (f64, f64),
}

impl Saving {
    /// The saving as text: "9.31×", "< 0.25×" or "> 4×".
    pub fn ratio_text(&self) -> String {
        match self.uniform {
            Ok(u) => format!("{:.2}×", u / self.budget),
            Err(true) => format!("< {:.3}×", self.range.0 / self.budget),
            Err(false) => format!("> {:.3}×", self.range.1 / self.budget),
        }
    }
}

/// The savings of every mode but uniform, at each of its budgets, region and metric.
pub fn savings(records: &[Record], modes: &[&'static str]) -> Vec<Saving> {
    let mut out = Vec::new();
    for &region in &Region::ALL.map(Region::name) {
        for metric in Metric::ALL {
            let uniform = curve(records, "uniform", region, metric);
            let (Some(lo), Some(hi)) = (uniform.first(), uniform.last()) else {
                continue;
            };
            for &mode in modes.iter().filter(|&&m| m != "uniform") {
                for p in curve(records, mode, region, metric) {
                    out.push(Saving {
                        mode,
                        budget: p.budget,
                        region,
                        metric,
                        quality: p.mean,
                        uniform: matching_budget(&uniform, p.mean, metric),
                        range: (lo.budget, hi.budget),
                    });
                }
            }
        }
    }
    out
}

/// `budget` as it appears in file names: 4 spp → "4", 0.5 spp → "0p5", 2 seconds → "2s".
pub fn budget_tag(budget: f64, unit: BudgetUnit) -> String {
    let b = format!("{budget}").replace('.', "p");
    match unit {
        BudgetUnit::Spp => b,
        BudgetUnit::Seconds => b + "s",
    }
}

fn write_csv(path: &Path, records: &[Record], unit: BudgetUnit) -> Result<()> {
    let mut s = String::from(
        "mode,budget,unit,seed,region,pixels,region_spp,relmse,flip_ldr,flip_hdr,jod,foveated_flip_ldr,render_s,judge_s\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    for r in records {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.mode,
            r.budget,
            unit.short(),
            r.seed,
            r.region,
            r.pixels,
            r.region_spp,
            r.relmse,
            r.flip_ldr,
            r.flip_hdr,
            opt(r.jod.map(f64::from)),
            opt(r.foveated_flip_ldr),
            r.render_s,
            r.judge_s
        );
    }
    output::write_atomic(path, s.as_bytes())
}

fn write_savings_csv(path: &Path, savings: &[Saving]) -> Result<()> {
    let mut s = String::from("mode,budget,region,metric,quality,uniform_budget,saving,bound\n");
    for v in savings {
        let (u, ratio, bound) = match v.uniform {
            Ok(u) => (format!("{u}"), format!("{}", u / v.budget), ""),
            Err(true) => (String::new(), String::new(), "below"),
            Err(false) => (String::new(), String::new(), "beyond"),
        };
        let _ = writeln!(
            s,
            "{},{},{},{},{},{u},{ratio},{bound}",
            v.mode,
            v.budget,
            v.region,
            v.metric.key(),
            v.quality
        );
    }
    output::write_atomic(path, s.as_bytes())
}

/// What a sweep leaves besides its records: for the report.
pub struct SweepSummary {
    /// Every render judged, region by region.
    pub records: Vec<Record>,
    /// The savings.
    pub savings: Vec<Saving>,
    /// Seconds spent rendering and judging.
    pub seconds: (f64, f64),
    /// What the budgets count.
    pub unit: BudgetUnit,
}

/// Writes `pixels` (linear) as an sRGB PNG.
fn write_png(path: &Path, pixels: &[[f32; 3]], size: [u32; 2]) -> Result<()> {
    let px: Vec<Vec3> = pixels.iter().map(|&c| Vec3::from(c)).collect();
    output::write_png(path, &px, size, 0.0)
}

/// Most samples per pixel a frame under a time budget may take (the cap that makes its
/// sample budget unbounded in practice, as `attend render --seconds-per-frame` has).
pub const MAX_SWEEP_SPP: u64 = 1 << 20;

/// Runs the sweep, printing progress to `log`; returns the summary printed at the end.
pub fn sweep(job: &SweepJob, log: &mut dyn std::io::Write) -> Result<String> {
    let shot = job.shot;
    let importance = crate::bench::task_importance(shot, job.frame)?;
    if job.modes.is_empty() || job.budgets.is_empty() || job.seeds == 0 {
        bail!("--modes, --spp (or --seconds) and --seeds need at least one value each");
    }
    let images = job.out.join("images");
    let curves = job.out.join("curves");
    for d in [&job.out, &images, &curves] {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let meshes = MeshBvhs::build(&shot.scene);
    let size = shot.resolution;
    let (w, h) = (size[0] as usize, size[1] as usize);
    let reference = reference_image(
        shot,
        &meshes,
        job.frame,
        &job.reference,
        job.save_reference.as_deref(),
        log,
    )?;
    let reference = Image::new(w, h, reference).context("the reference has the wrong size")?;
    reference.check_finite("the reference")?;
    let ppd = viewing(shot).ppd;
    let maps =
        attend_framework::Maps::build(&traced_frame(shot, &meshes, job.frame, 0)?, &importance);
    let regions = Regions::from_importance(&maps.task, w, h, ppd)?;
    let display = Display::office(ppd);
    write_png(&images.join("reference.png"), &reference.pixels, size)?;
    crate::report::write_mask_png(&images.join("task.png"), &regions.mask(Region::Task), size)?;
    let masks: Vec<(Region, Vec<bool>)> =
        Region::ALL.iter().map(|&r| (r, regions.mask(r))).collect();

    let mut runs: Vec<(Mode, f64)> = Vec::new();
    for &mode in &job.modes {
        for &b in &job.budgets {
            runs.push((mode, b));
        }
    }
    if job.modes.contains(&Mode::Uniform) {
        for &b in &job.uniform_budgets {
            if !job.budgets.contains(&b) {
                runs.push((Mode::Uniform, b));
            }
        }
    }
    let tracers: Vec<_> = (0..job.seeds as u64)
        .map(|s| traced_frame(shot, &meshes, job.frame, s))
        .collect::<attend_scene::Result<_>>()?;
    let mut records = Vec::new();
    let (mut render_total, mut judge_total) = (0.0, 0.0);
    for (k, &(mode, budget)) in runs.iter().enumerate() {
        let settings = match job.unit {
            BudgetUnit::Spp => FrameSettings {
                samples: (budget * (w * h) as f64).round().max(1.0) as u64,
                mode,
                ..job.settings
            },
            BudgetUnit::Seconds => FrameSettings {
                samples: (w * h) as u64 * MAX_SWEEP_SPP,
                seconds: Some(budget),
                mode,
                ..job.settings
            },
        };
        for (seed, tracer) in tracers.iter().enumerate() {
            let t = Instant::now();
            let f = render_frame(tracer, &importance, &settings, None);
            let render_s = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let test = Image::new(w, h, f.pixels).context("a render has the wrong size")?;
            let c: Comparison = attend_eval::compare(&test, &reference, Some(&regions), &display)?;
            let judge_s = t.elapsed().as_secs_f64();
            render_total += render_s;
            judge_total += judge_s;
            let worth: Vec<f32> = (0..w * h).map(|i| f.samples.worth(i)).collect();
            for s in &c.regions {
                let mask = &masks
                    .iter()
                    .find(|(r, _)| *r == s.region)
                    .expect("listed")
                    .1;
                let (sum, n) = worth
                    .iter()
                    .zip(mask)
                    .filter(|(_, m)| **m)
                    .fold((0.0f64, 0usize), |(a, n), (v, _)| (a + *v as f64, n + 1));
                records.push(Record {
                    mode: mode_name(mode),
                    budget,
                    seed: seed as u64,
                    region: s.region.name(),
                    pixels: s.pixels,
                    region_spp: sum / n.max(1) as f64,
                    relmse: s.relmse,
                    flip_ldr: s.flip_ldr,
                    flip_hdr: s.flip_hdr,
                    jod: s.jod,
                    foveated_flip_ldr: c.foveated_flip_ldr,
                    render_s,
                    judge_s,
                });
            }
            if seed == 0 {
                let stem = format!("{}_{}", mode_name(mode), budget_tag(budget, job.unit));
                write_png(&images.join(format!("{stem}.png")), &test.pixels, size)?;
                let flip = crate::output::false_colour_png(&c.flip_ldr_map, size, Some(1.0))?;
                output::write_atomic(&images.join(format!("{stem}_flip.png")), &flip)?;
                let spp = crate::output::false_colour_png(&worth, size, None)?;
                output::write_atomic(&images.join(format!("{stem}_spp.png")), &spp)?;
            }
        }
        let whole: Vec<&Record> = records
            .iter()
            .filter(|r| r.mode == mode_name(mode) && r.budget == budget && r.region == "whole")
            .collect();
        let mean =
            |f: fn(&Record) -> f64| whole.iter().map(|r| f(r)).sum::<f64>() / whole.len() as f64;
        let _ = writeln!(
            log,
            "[{}/{}] {} at {budget} {}: whole relMSE {:.5}, LDR-FLIP {:.4} ({} seeds, {:.1} s rendering)",
            k + 1,
            runs.len(),
            mode_name(mode),
            job.unit.short(),
            mean(|r| r.relmse),
            mean(|r| r.flip_ldr),
            job.seeds,
            whole.iter().map(|r| r.render_s).sum::<f64>()
        );
    }
    let modes: Vec<&'static str> = job.modes.iter().map(|&m| mode_name(m)).collect();
    let savings = savings(&records, &modes);
    write_csv(&job.out.join("results.csv"), &records, job.unit)?;
    write_savings_csv(&job.out.join("savings.csv"), &savings)?;
    let summary = SweepSummary {
        records,
        savings,
        seconds: (render_total, judge_total),
        unit: job.unit,
    };
    for metric in Metric::ALL {
        crate::report::write_curves(&curves, metric, &summary.records, &modes, job.unit)?;
    }
    let header = crate::report::Header {
        title: format!("attend eval sweep: {}", shot.path.display()),
        lines: vec![
            format!(
                "frame {} of {}, {}×{} px, {ppd:.1} px/° on an office display (100 cd/m², 1000:1, 250 lux)",
                job.frame,
                shot.path.display(),
                size[0],
                size[1]
            ),
            format!(
                "task region: {} px ({:.1} % of the frame: the task objects dilated by 1°)",
                regions.count(Region::Task),
                100.0 * regions.count(Region::Task) as f64 / (w * h) as f64
            ),
            format!(
                "reference: {}",
                match &job.reference {
                    Reference::File(p) => p.display().to_string(),
                    Reference::Spp(s) => format!("{s} spp rendered here"),
                }
            ),
            format!(
                "{} seeds; {:.1} s rendering, {:.1} s judging",
                job.seeds, render_total, judge_total
            ),
        ],
        command: job.command.clone(),
    };
    let budgets_of = |mode: Mode| -> Vec<f64> {
        let mut b: Vec<f64> = runs.iter().filter(|r| r.0 == mode).map(|r| r.1).collect();
        b.sort_by(f64::total_cmp);
        b
    };
    let viewer: Vec<(&'static str, Vec<f64>)> = job
        .modes
        .iter()
        .map(|&m| (mode_name(m), budgets_of(m)))
        .collect();
    crate::report::write_sweep_report(
        &job.out.join("report.html"),
        &header,
        &summary,
        &modes,
        &viewer,
        &curves,
    )?;
    Ok(text_summary(&summary, &modes, &job.out))
}

/// The savings on the task region and the quality elsewhere, as printed at the end.
fn text_summary(summary: &SweepSummary, modes: &[&'static str], out: &Path) -> String {
    let mut s = String::new();
    let (render, judge) = summary.seconds;
    let _ = writeln!(
        s,
        "{} renders judged ({render:.1} s rendering, {judge:.1} s judging); results in {}",
        summary
            .records
            .iter()
            .filter(|r| r.region == "whole")
            .count(),
        out.display()
    );
    for metric in [Metric::RelMse, Metric::FlipLdr, Metric::Jod] {
        let _ = writeln!(
            s,
            "saving at equal task-region {} against uniform (whole frame / rest, mode vs uniform at the same budget):",
            metric.label()
        );
        for v in summary
            .savings
            .iter()
            .filter(|v| v.metric == metric && v.region == "task")
        {
            let at = |region: &str, mode: &str| {
                curve(&summary.records, mode, region, metric)
                    .iter()
                    .find(|p| p.budget == v.budget)
                    .map(|p| p.mean)
            };
            let pair = |region: &str| match (at(region, v.mode), at(region, "uniform")) {
                (Some(a), Some(b)) => format!("{a:.4} vs {b:.4}"),
                _ => "-".into(),
            };
            let _ = writeln!(
                s,
                "  {:<9} {:>6} {}: {:>10}   whole {}, rest {}",
                v.mode,
                v.budget,
                summary.unit.short(),
                v.ratio_text(),
                pair("whole"),
                pair("rest")
            );
        }
    }
    if !modes.contains(&"uniform") {
        let _ = writeln!(s, "  (no uniform mode in --modes: no savings)");
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(budget: f64, mean: f64) -> Point {
        Point {
            budget,
            mean,
            sd: 0.0,
        }
    }

    /// relMSE ∝ 1/spp is a straight line in log–log: the interpolated match of a point
    /// on it is exact.
    #[test]
    fn matching_budget_is_exact_on_a_power_law() {
        let c: Vec<Point> = [1.0, 2.0, 4.0, 8.0, 16.0].map(|b| p(b, 0.32 / b)).to_vec();
        let m = matching_budget(&c, 0.32 / 5.0, Metric::RelMse).unwrap();
        assert!((m - 5.0).abs() < 1e-9, "{m}");
        assert_eq!(matching_budget(&c, 0.5, Metric::RelMse), Err(true));
        assert_eq!(matching_budget(&c, 0.01, Metric::RelMse), Err(false));
        // JOD rises linearly in log spp here: 6 at 2 spp, 8 at 8 spp, so 7 at 4 spp.
        let j = vec![p(2.0, 6.0), p(8.0, 8.0)];
        let m = matching_budget(&j, 7.0, Metric::Jod).unwrap();
        assert!((m - 4.0).abs() < 1e-9, "{m}");
    }
}
