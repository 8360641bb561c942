//! The pages people look at. `attend eval sweep` on a tiny frame of the demo: every
//! render judged on every region, the CSV files, the curves and the report; then the
//! report in headless Chromium (when installed): the image viewer switches mode, budget
//! and layer and shows the task mask. `attend render --report`: the flipbook's slider
//! and map switches show the frame and map asked for.

use std::path::Path;
use std::process::Command;

use serde_json::json;

use crate::common;
use common::{Driver, browser};

const ATTEND: &str = env!("CARGO_BIN_EXE_attend");

fn temp_dir(name: &str) -> common::Temp {
    common::temp_in("sweep", name)
}

/// Runs a sweep of three modes at 1 and 2 spp (uniform also at 4), two seeds, into `out`.
fn sweep(out: &Path) -> String {
    let o = Command::new(ATTEND)
        .args([
            "eval",
            "sweep",
            "builtin:demo",
            "--size",
            "96x72",
            "--spp",
            "1,2",
            "--uniform-spp",
            "4",
            "--seeds",
            "2",
            "--reference-spp",
            "32",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "sweep failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn a_sweep_judges_every_render_and_reports_it() {
    let dir = temp_dir("run");
    let out = dir.join("sweep");
    let summary = sweep(&out);
    assert!(summary.contains("14 renders judged"), "{summary}");
    assert!(
        summary.contains("saving at equal task-region relMSE"),
        "{summary}"
    );

    // results.csv: (3 modes × 2 budgets + uniform at 4) × 2 seeds × 3 regions.
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 14 * 3);
    for r in &rows {
        assert_eq!(r.len(), header.len());
        let relmse: f64 = r[col("relmse")].parse().unwrap();
        let flip: f64 = r[col("flip_ldr")].parse().unwrap();
        let jod: f64 = r[col("jod")].parse().unwrap();
        assert!(relmse > 0.0 && relmse.is_finite());
        assert!((0.0..=1.0).contains(&flip));
        assert!((0.0..=10.0).contains(&jod));
    }
    // The regions split the frame, and a uniform render spends its budget everywhere.
    let pixels = |region: &str| -> usize {
        rows.iter()
            .find(|r| r[col("region")] == region)
            .map(|r| r[col("pixels")].parse().unwrap())
            .unwrap()
    };
    assert_eq!(pixels("task") + pixels("rest"), pixels("whole"));
    assert_eq!(pixels("whole"), 96 * 72);
    // (At 1 spp the first-order pass's pairs of samples leave some pixels none.)
    for r in &rows {
        let budget: f64 = r[col("budget")].parse().unwrap();
        let spp: f64 = r[col("region_spp")].parse().unwrap();
        let equal = r[col("mode")] == "uniform" && budget >= 2.0;
        if r[col("region")] == "whole" || equal {
            assert!(
                (spp - budget).abs() < 1e-9,
                "{r:?} spends {spp} of {budget}"
            );
        }
    }
    // More samples, less error: uniform's whole-frame relMSE falls from 1 to 4 spp.
    let whole = |budget: &str| -> f64 {
        let xs: Vec<f64> = rows
            .iter()
            .filter(|r| {
                r[col("mode")] == "uniform"
                    && r[col("region")] == "whole"
                    && r[col("budget")] == budget
            })
            .map(|r| r[col("relmse")].parse().unwrap())
            .collect();
        xs.iter().sum::<f64>() / xs.len() as f64
    };
    assert!(whole("4") < whole("2") && whole("2") < whole("1"));

    let savings = std::fs::read_to_string(out.join("savings.csv")).unwrap();
    // task and adaptive × 2 budgets × 3 regions × 4 metrics.
    assert_eq!(savings.lines().count(), 1 + 2 * 2 * 3 * 4);
    for metric in ["relmse", "flip_ldr", "flip_hdr", "jod"] {
        for ext in ["svg", "png"] {
            let f = out.join("curves").join(format!("{metric}.{ext}"));
            assert!(std::fs::metadata(&f).unwrap().len() > 1000, "{f:?}");
        }
    }
    for f in [
        "reference",
        "task",
        "task_1",
        "task_2_flip",
        "uniform_4_spp",
    ] {
        assert!(out.join("images").join(format!("{f}.png")).is_file(), "{f}");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains("eval sweep builtin:demo"));
    assert!(html.contains("flip-rs 0.1.2") && html.contains("colorvideovdp 0.1.1"));
    // It opens from disk: nothing is fetched from elsewhere.
    for remote in ["src=\"http", "href=\"http", "<link", "@import"] {
        assert!(!html.contains(remote), "the report loads {remote}…");
    }

    let Some((chromium, chromedriver)) = browser() else {
        return;
    };
    let driver = Driver::start(&chromium, &chromedriver, &dir.join("profile"));
    let url = format!("file://{}", out.join("report.html").display());
    driver.goto(&url);
    driver.wait(
        "document.getElementById('test').complete",
        "the first image",
    );
    let src = || {
        driver
            .script("return document.getElementById('test').getAttribute('src');")
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(src(), "images/task_1.png");
    // Four curves, each an inline SVG with drawn lines.
    assert_eq!(
        driver.script("return document.querySelectorAll('figure[id^=curve-] svg').length;"),
        json!(4)
    );
    // The uniform mode lists its three budgets; choosing one shows its image.
    driver.script(
        "const m=document.getElementById('mode');m.value='uniform';m.dispatchEvent(new Event('change'));",
    );
    assert_eq!(
        driver.script("return document.getElementById('budget').options.length;"),
        json!(3)
    );
    driver.script(
        "const b=document.getElementById('budget');b.value='uniform_4';b.dispatchEvent(new Event('change'));",
    );
    assert_eq!(src(), "images/uniform_4.png");
    driver.click("input[name=layer][value=flip]");
    assert_eq!(src(), "images/uniform_4_flip.png");
    driver.wait(
        "document.getElementById('test').complete && document.getElementById('test').naturalWidth == 96",
        "the FLIP map to load",
    );
    driver.click("input[name=layer][value=spp]");
    assert_eq!(src(), "images/uniform_4_spp.png");
    let mask_shown =
        || driver.script("return getComputedStyle(document.getElementById('mask')).display;");
    assert_eq!(mask_shown(), json!("none"));
    driver.click("#showmask");
    assert_eq!(mask_shown(), json!("block"));
    assert!(
        driver
            .script("return document.getElementById('caption').textContent;")
            .as_str()
            .unwrap()
            .contains("uniform, 4 spp")
    );
}

/// Time budgets: every render stops on time, the files are named by seconds, and the
/// uniform mode's extra budgets extend its curve.
#[test]
fn a_sweep_under_time_budgets() {
    let dir = temp_dir("seconds");
    let out = dir.join("sweep");
    let o = Command::new(ATTEND)
        .args([
            "eval",
            "sweep",
            "builtin:demo",
            "--size",
            "96x72",
            "--modes",
            "task,uniform",
            "--seconds",
            "0.05,0.1",
            "--uniform-seconds",
            "0.2",
            "--seeds",
            "1",
            "--reference-spp",
            "32",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    // (2 modes × 2 budgets + uniform at 0.2 s) × 3 regions, all counted in seconds.
    assert_eq!(rows.len(), 5 * 3);
    assert!(rows.iter().all(|r| r[2] == "s"), "{csv}");
    for stem in ["task_0p05s", "uniform_0p1s", "uniform_0p2s"] {
        assert!(
            out.join("images").join(format!("{stem}.png")).is_file(),
            "{stem}"
        );
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("const UNIT=\"s\""));
    // Budgets of one kind only.
    let o = Command::new(ATTEND)
        .args([
            "eval",
            "sweep",
            "builtin:demo",
            "--spp",
            "1",
            "--seconds",
            "1",
        ])
        .arg("--out")
        .arg(dir.join("both"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--seconds"));
}

#[test]
fn a_sweep_refuses_bad_budgets_and_shots_without_a_task() {
    let dir = temp_dir("bad");
    for (args, expect) in [
        (vec!["--spp", "0"], "--spp 0"),
        (vec!["--spp", "1", "--modes", "fast"], "fast"),
        (vec!["--spp", "1", "--frame", "999"], "--frame 999"),
        (vec!["--seconds", "-1"], "--seconds -1"),
    ] {
        let o = Command::new(ATTEND)
            .args(["eval", "sweep", "builtin:demo", "--size", "16x12"])
            .args(&args)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(err.contains(expect), "{args:?}: {err}");
    }
    assert!(!dir.join("out").join("report.html").exists());
}

#[test]
fn a_render_report_flips_through_frames_and_maps() {
    let dir = temp_dir("render");
    let out = dir.join("render");
    let o = Command::new(ATTEND)
        .args([
            "render", "--demo", "--frames", "0..4", "--spp", "2", "--size", "48x36", "--maps",
            "--report", "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "render failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("report.html"));
    for f in ["report.html", "report/frames.svg", "report/frames.png"] {
        assert!(std::fs::metadata(out.join(f)).unwrap().len() > 1000, "{f}");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    // One table row per frame, the stop reason of each.
    assert_eq!(html.matches("<td>samples</td>").count(), 4, "{html}");
    for remote in ["src=\"http", "href=\"http", "<link", "@import"] {
        assert!(!html.contains(remote), "the report loads {remote}…");
    }

    let Some((chromium, chromedriver)) = browser() else {
        return;
    };
    let driver = Driver::start(&chromium, &chromedriver, &dir.join("profile"));
    driver.goto(&format!("file://{}", out.join("report.html").display()));
    let src = || {
        driver
            .script("return document.getElementById('view').getAttribute('src');")
            .as_str()
            .unwrap()
            .to_string()
    };
    assert_eq!(src(), "frame_0000.png");
    assert_eq!(
        driver.script("return document.getElementById('frame').max;"),
        json!("3")
    );
    driver.script(
        "const s=document.getElementById('frame');s.value=2;s.dispatchEvent(new Event('input'));",
    );
    assert_eq!(src(), "frame_0002.png");
    driver.click("input[name=layer][value=ec]");
    assert_eq!(src(), "maps/frame_0002_ec.png");
    driver.wait(
        "document.getElementById('view').complete && document.getElementById('view').naturalWidth == 48",
        "the EC map to load",
    );
    let caption = driver
        .script("return document.getElementById('frame-stats').textContent;")
        .as_str()
        .unwrap()
        .to_string();
    assert!(caption.contains("stopped on samples"), "{caption}");
    // Every map the render wrote has its switch.
    assert_eq!(
        driver.script("return document.querySelectorAll('input[name=layer]').length;"),
        json!(9)
    );
}
