//! What `attend eval sweep` draws and writes for people: quality-vs-cost curves
//! (`plotters`, as SVG and PNG, text in the embedded DejaVu Sans so no system font is
//! needed) and `report.html`, one page that opens from disk with no network: the curves,
//! the savings, an image viewer (reference beside each mode and budget, with the task
//! mask, the FLIP map and the samples-per-pixel map to switch on) and per-region tables.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::OnceLock;

use anyhow::{Context, Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::output;
use crate::stats::FrameRecord;
use crate::sweep::{BudgetUnit, Metric, Point, Record, SweepSummary, budget_tag, curve, curve_by};

/// Size of a curves figure, pixels: three panels side by side.
const FIGURE: (u32, u32) = (1260, 420);

/// Line colour of a mode.
fn colour(mode: &str) -> RGBColor {
    match mode {
        "task" => RGBColor(200, 40, 30),
        "adaptive" => RGBColor(40, 100, 180),
        _ => RGBColor(60, 60, 60),
    }
}

/// Registers the embedded font under plotters' "sans-serif" once per process.
fn font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded DejaVu Sans font would not load"))
    }
}

/// Draws one metric's figure onto `root`: a panel per region, a line per mode with the
/// seeds' ± sd as error bars.
fn draw<B: DrawingBackend>(
    root: DrawingArea<B, Shift>,
    metric: Metric,
    records: &[Record],
    modes: &[&'static str],
    unit: BudgetUnit,
) -> Result<()>
where
    B::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<B::ErrorType>| anyhow!("drawing the curves: {e}");
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((1, 3));
    let (mut b_lo, mut b_hi) = (f64::INFINITY, 0.0f64);
    for r in records {
        b_lo = b_lo.min(r.budget);
        b_hi = b_hi.max(r.budget);
    }
    for (panel, region) in panels.iter().zip(["whole", "task", "rest"]) {
        let curves: Vec<(&str, Vec<Point>)> = modes
            .iter()
            .map(|&m| (m, curve(records, m, region, metric)))
            .filter(|(_, c)| !c.is_empty())
            .collect();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in curves.iter().flat_map(|c| &c.1) {
            lo = lo.min(p.mean - p.sd);
            hi = hi.max(p.mean + p.sd);
        }
        if !(lo.is_finite() && hi.is_finite()) {
            continue;
        }
        let caption = format!("{} — {region}", metric.label());
        let mut chart = ChartBuilder::on(panel);
        chart
            .caption(caption, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(64);
        let budgets: Vec<f64> = {
            let mut b: Vec<f64> = records.iter().map(|r| r.budget).collect();
            b.sort_by(f64::total_cmp);
            b.dedup();
            b
        };
        // Ticks at the budgets rendered, nowhere else.
        let x = ((b_lo / 1.25)..(b_hi * 1.25))
            .log_scale()
            .with_key_points(budgets);
        let x_label = |v: &f64| format!("{v}");
        if metric.higher_is_better() {
            let pad = ((hi - lo) * 0.08).max(0.05);
            let mut c = chart
                .build_cartesian_2d(x, (lo - pad)..(hi + pad))
                .map_err(err)?;
            c.configure_mesh()
                .x_desc(unit.axis())
                .y_desc(metric.label())
                .x_label_formatter(&x_label)
                .light_line_style(TRANSPARENT)
                .draw()
                .map_err(err)?;
            series(&mut c, &curves).map_err(err)?;
            c.configure_series_labels()
                .border_style(BLACK)
                .background_style(WHITE.mix(0.8))
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(err)?;
        } else {
            let lo = lo.max(hi * 1e-6).max(f64::MIN_POSITIVE);
            let (lo, hi) = (lo / 1.3, hi * 1.3);
            let y = (lo..hi).log_scale().with_key_points(log_ticks(lo, hi));
            let mut c = chart.build_cartesian_2d(x, y).map_err(err)?;
            c.configure_mesh()
                .x_desc(unit.axis())
                .y_desc(metric.label())
                .x_label_formatter(&x_label)
                .light_line_style(TRANSPARENT)
                .y_label_formatter(&|v| format!("{v}"))
                .draw()
                .map_err(err)?;
            series(&mut c, &curves).map_err(err)?;
            c.configure_series_labels()
                .border_style(BLACK)
                .background_style(WHITE.mix(0.8))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Ticks for a logarithmic axis over [lo, hi]: 1, 2 and 5 times the powers of ten in
/// it, or every digit times them where that gives fewer than three.
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let decades = lo.log10().floor() as i32..=hi.log10().ceil() as i32;
    let within = |digits: &[f64]| -> Vec<f64> {
        decades
            .clone()
            .flat_map(|e| digits.iter().map(move |d| d * 10f64.powi(e)))
            .filter(|v| (lo..=hi).contains(v))
            // Printed as written: 0.2, not 0.20000000000000001.
            .map(|v| format!("{v:.1e}").parse().unwrap_or(v))
            .collect()
    };
    let coarse = within(&[1.0, 2.0, 5.0]);
    if coarse.len() >= 3 {
        coarse
    } else {
        within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0])
    }
}

/// The lines, markers and error bars of `curves` on chart `c`.
fn series<'a, DB, X, Y>(
    c: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    curves: &[(&str, Vec<Point>)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
{
    for (mode, points) in curves {
        let col = colour(mode);
        c.draw_series(LineSeries::new(
            points.iter().map(|p| (p.budget, p.mean)),
            col.stroke_width(2),
        ))?
        .label(*mode)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        c.draw_series(
            points
                .iter()
                .map(|p| Circle::new((p.budget, p.mean), 3, col.filled())),
        )?;
        c.draw_series(points.iter().filter(|p| p.sd > 0.0).map(|p| {
            ErrorBar::new_vertical(p.budget, p.mean - p.sd, p.mean, p.mean + p.sd, col, 6)
        }))?;
    }
    Ok(())
}

/// Writes `DIR/METRIC.svg` and `DIR/METRIC.png`.
pub fn write_curves(
    dir: &Path,
    metric: Metric,
    records: &[Record],
    modes: &[&'static str],
    unit: BudgetUnit,
) -> Result<()> {
    write_figure(
        dir,
        metric.key(),
        FIGURE,
        |area| draw(area, metric, records, modes, unit),
        |area| draw(area, metric, records, modes, unit),
    )?;
    Ok(())
}

/// Draws a figure of `size` twice, with `svg` and `png` (the same drawing on each
/// backend), to `DIR/NAME.svg` and `DIR/NAME.png`; returns the SVG text.
fn write_figure(
    dir: &Path,
    name: &str,
    size: (u32, u32),
    svg: impl FnOnce(DrawingArea<SVGBackend, Shift>) -> Result<()>,
    png: impl FnOnce(DrawingArea<BitMapBackend, Shift>) -> Result<()>,
) -> Result<String> {
    font()?;
    let mut text = String::new();
    svg(SVGBackend::with_string(&mut text, size).into_drawing_area())?;
    output::write_atomic(&dir.join(format!("{name}.svg")), text.as_bytes())?;
    let mut rgb = vec![0u8; (size.0 * size.1 * 3) as usize];
    png(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())?;
    let img = image::RgbImage::from_raw(size.0, size.1, rgb)
        .context("the figure's bitmap has the wrong size")?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .context("cannot encode the figure as PNG")?;
    output::write_atomic(&dir.join(format!("{name}.png")), &bytes)?;
    Ok(text)
}

/// What a report says about how it was made.
pub struct Header {
    /// Page title.
    pub title: String,
    /// Lines under it (shot, region, reference, seeds and time split).
    pub lines: Vec<String>,
    /// The command line that produced it.
    pub command: String,
}

impl Header {
    /// The start of a report page: head (the shared style and `style`), title, lines,
    /// command line, and the versions of attend and the judges (`judges_note` after them).
    fn page(&self, style: &str, judges_note: &str) -> String {
        let mut h = String::new();
        let _ = write!(
            h,
            "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{STYLE}\n{style}</style></head><body>\n<h1>{}</h1>\n",
            esc(&self.title),
            esc(&self.title)
        );
        for l in &self.lines {
            let _ = writeln!(h, "<p>{}</p>", esc(l));
        }
        let _ = writeln!(
            h,
            "<pre id=\"command\">{}</pre>\n<p>attend {}; {}{judges_note}</p>",
            esc(&self.command),
            env!("CARGO_PKG_VERSION"),
            attend_eval::JUDGES
        );
        h
    }
}

/// `s` escaped for HTML text and attribute values.
pub fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;margin:1.5em;max-width:1300px;color:#222}
table{border-collapse:collapse;margin:.5em 0 1.5em}td,th{border:1px solid #ccc;padding:2px 8px;text-align:right}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}pre{background:#f6f6f6;padding:.5em;white-space:pre-wrap}
.pair{display:flex;gap:12px;flex-wrap:wrap}figure{margin:0}.stack{position:relative}
.stack img,.pair img{width:480px;image-rendering:pixelated;display:block}.stack .overlay{position:absolute;left:0;top:0}
.controls{margin:.5em 0}.controls label{margin-right:1em}svg{max-width:100%;height:auto}";

/// The image viewer's script: `VIEWER` maps each mode to its budgets' file stems.
const SCRIPT: &str = "const modeSel=document.getElementById('mode'),budgetSel=document.getElementById('budget');
function fillBudgets(){const keep=budgetSel.value;budgetSel.innerHTML='';
for(const [b,stem] of VIEWER[modeSel.value]){const o=document.createElement('option');o.value=stem;o.textContent=b+' '+UNIT;budgetSel.appendChild(o);}
if([...budgetSel.options].some(o=>o.value===keep))budgetSel.value=keep;}
function show(){const stem=budgetSel.value,layer=document.querySelector('input[name=layer]:checked').value;
const test=document.getElementById('test');test.src='images/'+stem+(layer==='image'?'':'_'+layer)+'.png';
test.dataset.layer=layer;document.getElementById('caption').textContent=modeSel.value+', '+budgetSel.selectedOptions[0].textContent+(layer==='image'?'':' ('+layer+' map)');
document.getElementById('mask').style.display=document.getElementById('showmask').checked?'block':'none';}
modeSel.addEventListener('change',()=>{fillBudgets();show();});budgetSel.addEventListener('change',show);
for(const e of document.querySelectorAll('input[name=layer],#showmask'))e.addEventListener('change',show);
fillBudgets();show();";

/// The task region as a PNG overlay: a translucent tint inside, clear outside.
pub fn write_mask_png(path: &Path, mask: &[bool], [w, h]: [u32; 2]) -> Result<()> {
    let img = image::RgbaImage::from_fn(w, h, |x, y| {
        if mask[(y * w + x) as usize] {
            image::Rgba([255, 200, 0, 110])
        } else {
            image::Rgba([0, 0, 0, 0])
        }
    });
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .context("cannot encode the task mask")?;
    output::write_atomic(path, &bytes)
}

/// Writes `attend eval compare`'s `report.html` beside its images (`reference.png`,
/// `test.png`, `flip.png`, `jod.png`, `task.png`): the scores per region, and the test
/// beside the reference with each map to switch on.
pub fn write_compare_report(
    path: &Path,
    header: &Header,
    c: &attend_eval::Comparison,
    has_mask: bool,
) -> Result<()> {
    let mut h = header.page("", "");
    h.push_str("<table id=\"scores\"><tr><th>region</th><th>pixels</th><th>relMSE</th><th>LDR-FLIP</th><th>HDR-FLIP</th><th>JOD</th><th>frame change test / ref</th></tr>\n");
    for r in &c.regions {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{:.5}</td><td>{:.4}</td><td>{:.4}</td><td>{}</td><td>{}</td></tr>",
            r.region.name(),
            r.pixels,
            r.relmse,
            r.flip_ldr,
            r.flip_hdr,
            r.jod.map_or("-".into(), |j| format!("{j:.3}")),
            r.frame_change
                .map_or("-".into(), |[t, f]| format!("{t:.4} / {f:.4}"))
        );
    }
    h.push_str("</table>\n");
    if let Some(f) = c.foveated_flip_ldr {
        let _ = writeln!(
            h,
            "<p>Foveated LDR-FLIP (a viewer fixating the nearest task object): {f:.4}</p>"
        );
    }
    let m = c.means_ratio;
    let _ = writeln!(
        h,
        "<p>Channel means over the reference's: {:.4}, {:.4}, {:.4}</p>",
        m[0], m[1], m[2]
    );
    h.push_str("<div class=\"controls\">");
    for (value, label) in [
        ("test", "test"),
        ("flip", "FLIP map"),
        ("jod", "ColorVideoVDP map"),
    ] {
        let _ = write!(
            h,
            "<label><input type=\"radio\" name=\"layer\" value=\"{value}\"{}> {label}</label>",
            if value == "test" { " checked" } else { "" }
        );
    }
    if has_mask {
        h.push_str("<label><input type=\"checkbox\" id=\"showmask\"> task region</label>");
    }
    h.push_str("</div>\n<div class=\"pair\"><figure><img id=\"reference\" src=\"reference.png\" alt=\"reference\"><figcaption>reference</figcaption></figure>\n<figure><div class=\"stack\"><img id=\"test\" src=\"test.png\" alt=\"test\">");
    if has_mask {
        h.push_str("<img id=\"mask\" class=\"overlay\" src=\"task.png\" alt=\"task region\" style=\"display:none\">");
    }
    h.push_str("</div><figcaption id=\"caption\">test</figcaption></figure></div>\n<script>for(const e of document.querySelectorAll('input[name=layer]'))e.addEventListener('change',()=>{const v=document.querySelector('input[name=layer]:checked').value;document.getElementById('test').src=v+'.png';document.getElementById('caption').textContent=v==='test'?'test':v+' map';});\nconst m=document.getElementById('showmask');if(m)m.addEventListener('change',()=>{document.getElementById('mask').style.display=m.checked?'block':'none';});</script>\n</body></html>\n");
    output::write_atomic(path, h.as_bytes())
}

/// Writes the sweep's `report.html`.
pub fn write_sweep_report(
    path: &Path,
    header: &Header,
    summary: &SweepSummary,
    modes: &[&'static str],
    viewer: &[(&'static str, Vec<f64>)],
    curves: &Path,
) -> Result<()> {
    let mut h = header.page(
        "",
        " (pinned against their reference implementations in attend-eval's tests)",
    );
    h.push_str("<h2>Quality against cost</h2>\n<p>Mean ± sd over the seeds. The task region is the task objects dilated by 1°; a region's JOD is that of the render with only that region taken from it.</p>\n");
    for metric in Metric::ALL {
        let file = curves.join(format!("{}.svg", metric.key()));
        let svg = std::fs::read_to_string(&file)
            .with_context(|| format!("cannot read {}", file.display()))?;
        let _ = writeln!(
            h,
            "<figure id=\"curve-{}\">{}</figure>",
            metric.key(),
            svg.trim_start_matches(|c| c != '<')
        );
    }
    h.push_str("<h2>Savings against plain equal-spp rendering</h2>\n<p>The uniform budget that reaches each mode's mean quality, interpolated on the uniform curve; a bound where the curve does not reach it.</p>\n<table id=\"savings\"><tr><th>mode</th><th>budget</th><th>region</th><th>metric</th><th>quality</th><th>uniform budget</th><th>saving</th></tr>\n");
    for v in &summary.savings {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.5}</td><td>{}</td><td>{}</td></tr>",
            v.mode,
            v.budget,
            v.region,
            v.metric.label(),
            v.quality,
            v.uniform.map_or("-".into(), |u| format!("{u:.2}")),
            esc(&v.ratio_text())
        );
    }
    h.push_str(
        "</table>\n<h2>Images</h2>\n<div class=\"controls\"><label>mode <select id=\"mode\">",
    );
    for (m, _) in viewer {
        let _ = write!(h, "<option value=\"{m}\">{m}</option>");
    }
    h.push_str("</select></label><label>budget <select id=\"budget\"></select></label>");
    for (value, label) in [
        ("image", "image"),
        ("flip", "FLIP map"),
        ("spp", "samples per pixel"),
    ] {
        let _ = write!(
            h,
            "<label><input type=\"radio\" name=\"layer\" value=\"{value}\"{}> {label}</label>",
            if value == "image" { " checked" } else { "" }
        );
    }
    h.push_str("<label><input type=\"checkbox\" id=\"showmask\"> task region</label></div>\n<div class=\"pair\"><figure><img id=\"reference\" src=\"images/reference.png\" alt=\"reference\"><figcaption>reference</figcaption></figure>\n<figure><div class=\"stack\"><img id=\"test\" alt=\"render\"><img id=\"mask\" class=\"overlay\" src=\"images/task.png\" alt=\"task region\"></div><figcaption id=\"caption\"></figcaption></figure></div>\n");
    h.push_str("<h2>Per region</h2>\n");
    for region in ["whole", "task", "rest"] {
        let _ = writeln!(
            h,
            "<h3>{region}</h3>\n<table id=\"table-{region}\"><tr><th>mode</th><th>budget ({})</th><th>spp in region</th><th>relMSE</th><th>LDR-FLIP</th><th>HDR-FLIP</th><th>JOD</th></tr>",
            summary.unit.short()
        );
        for &mode in modes {
            let spp = curve_by(&summary.records, mode, region, |r| Some(r.region_spp));
            let cols: Vec<Vec<Point>> = Metric::ALL
                .iter()
                .map(|&m| curve(&summary.records, mode, region, m))
                .collect();
            for s in &spp {
                let _ = write!(
                    h,
                    "<tr><td>{mode}</td><td>{}</td><td>{:.1}</td>",
                    s.budget, s.mean
                );
                for c in &cols {
                    match c.iter().find(|p| p.budget == s.budget) {
                        Some(p) => {
                            let _ = write!(h, "<td>{:.5} ± {:.5}</td>", p.mean, p.sd);
                        }
                        None => h.push_str("<td>-</td>"),
                    }
                }
                h.push_str("</tr>\n");
            }
        }
        h.push_str("</table>\n");
    }
    let js_viewer: Vec<String> = viewer
        .iter()
        .map(|(m, budgets)| {
            let list: Vec<String> = budgets
                .iter()
                .map(|b| format!("[{b},\"{m}_{}\"]", budget_tag(*b, summary.unit)))
                .collect();
            format!("\"{m}\":[{}]", list.join(","))
        })
        .collect();
    let _ = write!(
        h,
        "<script>const VIEWER={{{}}};const UNIT=\"{}\";\n{SCRIPT}</script>\n</body></html>\n",
        js_viewer.join(","),
        summary.unit.short()
    );
    output::write_atomic(path, h.as_bytes())
}

/// Maps `attend render --maps` writes per frame, as `maps/frame_NNNN_KEY.png`.
const MAP_LAYERS: [(&str, &str); 8] = [
    ("task", "task map"),
    ("objects", "objects"),
    ("depth", "depth"),
    ("motion", "motion"),
    ("error", "error estimate"),
    ("ec", "error conspicuity"),
    ("spp", "samples per pixel"),
    ("ibr", "reused (IBR)"),
];

/// Line colours of several series, told apart.
fn palette(k: usize) -> RGBColor {
    const P: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    P[k % P.len()]
}

/// A tick label: whole numbers from 1000 up, three significant digits below.
fn short(v: f64) -> String {
    if v.abs() >= 1000.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A panel of lines over the frames: `series` holds (label, values per frame).
fn frame_panel<B: DrawingBackend>(
    area: &DrawingArea<B, Shift>,
    title: &str,
    y_desc: &str,
    frames: &[f64],
    series: &[(&str, Vec<f64>)],
) -> Result<(), DrawingAreaErrorKind<B::ErrorType>> {
    let (x0, x1) = (
        frames.first().copied().unwrap_or(0.0),
        frames.last().copied().unwrap_or(0.0),
    );
    let top = series
        .iter()
        .flat_map(|s| &s.1)
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(34)
        .y_label_area_size(64)
        .build_cartesian_2d((x0 - 0.5)..(x1 + 0.5), 0.0..(top * 1.1).max(1e-9))?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .y_desc(y_desc)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| short(*v))
        .light_line_style(TRANSPARENT)
        .draw()?;
    for (k, (label, values)) in series.iter().enumerate() {
        let col = palette(k);
        chart
            .draw_series(LineSeries::new(
                frames.iter().copied().zip(values.iter().copied()),
                col.stroke_width(2),
            ))?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

/// Per-frame statistics of a render, from its `stats.jsonl`: the last record of each
/// frame, in frame order.
struct FrameStats {
    frames: Vec<u32>,
    rows: Vec<FrameRecord>,
}

impl FrameStats {
    fn read(path: &Path) -> Result<Self> {
        let mut by_frame = std::collections::BTreeMap::new();
        for r in crate::stats::read(path)? {
            by_frame.insert(r.frame, r);
        }
        Ok(Self {
            frames: by_frame.keys().copied().collect(),
            rows: by_frame.into_values().collect(),
        })
    }

    fn column(&self, pick: impl Fn(&FrameRecord) -> f64) -> Vec<f64> {
        self.rows.iter().map(pick).collect()
    }
}

/// Draws the render's per-frame plots: stage times, samples, shares, EC.
fn draw_render<B: DrawingBackend>(root: DrawingArea<B, Shift>, stats: &FrameStats) -> Result<()>
where
    B::ErrorType: 'static,
{
    let err = |e: DrawingAreaErrorKind<B::ErrorType>| anyhow!("drawing the render's plots: {e}");
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((2, 2));
    let frames: Vec<f64> = stats.frames.iter().map(|&f| f as f64).collect();
    let stages: Vec<(&str, Vec<f64>)> = (0..10)
        .map(|k| {
            let name = stats.rows.first().map_or("", |r| r.seconds.named()[k].0);
            (name, stats.column(|r| r.seconds.named()[k].1))
        })
        .collect();
    frame_panel(&panels[0], "time per stage", "seconds", &frames, &stages).map_err(err)?;
    let samples = [
        ("samples", stats.column(|r| r.samples as f64)),
        ("rays", stats.column(|r| r.rays as f64)),
    ];
    frame_panel(
        &panels[1],
        "samples and rays",
        "per frame",
        &frames,
        &samples,
    )
    .map_err(err)?;
    let shares = [
        ("reused (IBR)", stats.column(|r| r.reused_share)),
        ("refined", stats.column(|r| r.refined_share)),
    ];
    frame_panel(&panels[2], "share of the pixels", "share", &frames, &shares).map_err(err)?;
    let ec = [
        (
            "EC max",
            stats.column(|r| r.ec_max.map_or(f64::NAN, f64::from)),
        ),
        ("EC mean", stats.column(|r| r.ec_mean.unwrap_or(f64::NAN))),
    ];
    frame_panel(&panels[3], "error conspicuity", "JND", &frames, &ec).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Size of the render report's plots, pixels (2 × 2 panels).
const RENDER_FIGURE: (u32, u32) = (1200, 760);

/// The flipbook's script: `FRAMES` lists the frame numbers, `LAYERS` the map keys.
const FLIPBOOK: &str = "const slider=document.getElementById('frame'),label=document.getElementById('frame-label');
const pad=n=>String(n).padStart(4,'0');let timer=null;
function show(){const f=FRAMES[slider.value],layer=document.querySelector('input[name=layer]:checked').value;
const img=document.getElementById('view');img.src=layer==='frame'?'frame_'+pad(f)+'.png':'maps/frame_'+pad(f)+'_'+layer+'.png';
label.textContent='frame '+f;const row=STATS[slider.value];
document.getElementById('frame-stats').textContent=row?(row.samples+' samples, stopped on '+row.stop+', reused '+(100*row.reused_share).toFixed(1)+' %, EC max '+(row.ec_max==null?'-':row.ec_max.toFixed(2))):'';}
slider.addEventListener('input',show);for(const e of document.querySelectorAll('input[name=layer]'))e.addEventListener('change',show);
document.getElementById('play').addEventListener('click',()=>{if(timer){clearInterval(timer);timer=null;return;}
timer=setInterval(()=>{slider.value=(Number(slider.value)+1)%FRAMES.length;show();},1000/FPS);});
show();";

/// Writes `DIR/report.html` (and its plots under `DIR/report/`) for the render in `dir`:
/// every frame `stats.jsonl` lists as a flipbook with a frame slider, the maps switchable
/// where `--maps` wrote them, and the per-frame plots.
pub fn write_render_report(dir: &Path, header: &Header, fps: f32) -> Result<()> {
    let stats = FrameStats::read(&dir.join(crate::stats::FILE))?;
    let plots = dir.join("report");
    std::fs::create_dir_all(&plots)
        .with_context(|| format!("cannot create {}", plots.display()))?;
    let svg = write_figure(
        &plots,
        "frames",
        RENDER_FIGURE,
        |area| draw_render(area, &stats),
        |area| draw_render(area, &stats),
    )?;

    let layers: Vec<(&str, &str)> = MAP_LAYERS
        .iter()
        .copied()
        .filter(|(key, _)| {
            stats.frames.first().is_some_and(|f| {
                dir.join("maps")
                    .join(format!("frame_{f:04}_{key}.png"))
                    .is_file()
            })
        })
        .collect();
    let mut h = header.page("#view{width:640px;image-rendering:pixelated}", "");
    let _ = write!(
        h,
        "<h2>Frames</h2>\n<div class=\"controls\"><button id=\"play\">play / pause</button> <input type=\"range\" id=\"frame\" min=\"0\" max=\"{}\" value=\"0\"> <span id=\"frame-label\"></span></div>\n<div class=\"controls\"><label><input type=\"radio\" name=\"layer\" value=\"frame\" checked> frame</label>",
        stats.frames.len().saturating_sub(1)
    );
    for (key, label) in &layers {
        let _ = write!(
            h,
            "<label><input type=\"radio\" name=\"layer\" value=\"{key}\"> {label}</label>"
        );
    }
    if layers.is_empty() {
        h.push_str(" <em>(render with --maps for the diagnostic maps)</em>");
    }
    h.push_str("</div>\n<figure><img id=\"view\" alt=\"frame\"><figcaption id=\"frame-stats\"></figcaption></figure>\n<h2>Per frame</h2>\n");
    let _ = writeln!(
        h,
        "<figure id=\"plots\">{}</figure>",
        svg.trim_start_matches(|c| c != '<')
    );
    h.push_str("<table id=\"stats\"><tr><th>frame</th><th>samples</th><th>rays</th><th>stopped on</th><th>reused</th><th>refined</th><th>EC max</th><th>EC mean</th><th>seconds</th></tr>\n");
    for r in &stats.rows {
        let ec = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{:.1} %</td><td>{:.1} %</td><td>{}</td><td>{}</td><td>{:.3}</td></tr>",
            r.frame,
            r.samples,
            r.rays,
            esc(&r.stop),
            100.0 * r.reused_share,
            100.0 * r.refined_share,
            ec(r.ec_max.map(f64::from)),
            ec(r.ec_mean),
            r.total_seconds
        );
    }
    h.push_str("</table>\n");
    let rows: Vec<String> = stats
        .rows
        .iter()
        .map(|r| {
            serde_json::json!({
                "samples": r.samples, "stop": r.stop,
                "reused_share": r.reused_share, "ec_max": r.ec_max,
            })
            .to_string()
        })
        .collect();
    let frames: Vec<String> = stats.frames.iter().map(|f| f.to_string()).collect();
    let _ = write!(
        h,
        "<script>const FRAMES=[{}];const STATS=[{}];const FPS={};\n{FLIPBOOK}</script>\n</body></html>\n",
        frames.join(","),
        rows.join(","),
        fps.clamp(1.0, 120.0)
    );
    output::write_atomic(&dir.join("report.html"), h.as_bytes())
}
