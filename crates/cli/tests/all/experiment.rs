//! The experiment end to end: `attend experiment prepare` renders a small study, `serve`
//! serves it, a scripted participant in headless Chromium (driven over WebDriver by
//! chromedriver) goes through consent, instructions, both timed images with their counts
//! (closing and reopening the tab in between, to resume), the questionnaire and the
//! forced choice; the database then holds exactly those answers, with display times
//! within a tolerance of 2 s, and `analyze` reports them.
//!
//! Chromium and chromedriver come from Debian's `chromium` and `chromium-driver`
//! (`.ci/run` installs them). Without them the browser test prints why and skips, unless
//! `ATTEND_REQUIRE_BROWSER=1` (set by CI), where it fails.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

use serde_json::{Value, json};

use crate::common;
use common::{Driver, browser};

const ATTEND: &str = env!("CARGO_BIN_EXE_attend");
/// Allowed deviation of a measured display time from the 2 s target, in ms: a few
/// frames at 60 Hz, for a loaded 2-core CI machine.
const DISPLAY_TOLERANCE_MS: f64 = 250.0;

fn temp_dir(name: &str) -> common::Temp {
    common::temp_in("exp", name)
}

fn prepare(dir: &Path) -> PathBuf {
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        "title = \"Counting teapots\"\nsize = [96, 72]\nseed = 1\npaths_per_pixel = 8\n\n[[scenes]]\nname = \"office\"\nshot = \"builtin:demo\"\n\n[levels]\nHQ = { spp = 4 }\nSQ = { spp = 1, foveal_spp = 4 }\n",
    )
    .unwrap();
    let out = dir.join("study");
    let o = Command::new(ATTEND)
        .args(["experiment", "prepare"])
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "prepare failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("stimuli: resolution (the paper's)"), "{text}");
    for level in ["HQ", "LQ", "SQ"] {
        assert!(
            text.contains(level),
            "prepare's report lists {level}: {text}"
        );
        assert!(
            out.join("images")
                .join(format!("office_{level}.png"))
                .is_file()
        );
    }
    assert!(out.join("masks/office_SQ.png").is_file());
    out
}

struct Server {
    child: Child,
    url: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(dir: &Path) -> Server {
    let mut child = Command::new(ATTEND)
        .args(["experiment", "serve"])
        .arg(dir)
        .args(["--bind", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("serve printed no URL: {line:?}"))
        .trim_end_matches('/')
        .to_string();
    Server { child, url }
}

#[test]
fn prepare_refuses_a_folder_with_responses_and_analyze_needs_them() {
    let dir = temp_dir("refuse");
    let out = prepare(&dir);
    let o = Command::new(ATTEND)
        .args(["experiment", "analyze"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("no responses yet"));
    std::fs::write(out.join("responses.sqlite"), b"").unwrap();
    let o = Command::new(ATTEND)
        .args(["experiment", "prepare"])
        .arg(dir.join("study.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds responses"));
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        "[[scenes]]\nname = \"a\"\nshot = \"builtin:demo\"\nspeed = 3\n",
    )
    .unwrap();
    let o = Command::new(ATTEND)
        .args(["experiment", "prepare"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("bad.toml") && err.contains("speed"), "{err}");
}

#[test]
fn a_participant_in_chromium_goes_through_the_study() {
    let Some((chromium, chromedriver)) = browser() else {
        return;
    };
    let dir = temp_dir("browser");
    let study = prepare(&dir);
    let server = serve(&study);
    let driver = Driver::start(&chromium, &chromedriver, &dir.join("profile"));

    driver.goto(&format!("{}/", server.url));
    driver.wait_page("consent");
    assert_eq!(
        driver.script("return document.getElementById('start').disabled;"),
        json!(true),
        "Start is disabled until consent is given"
    );
    driver.click("#agree");
    driver.click("#start");
    driver.wait_page("instructions");
    let id = driver
        .script("return localStorage.getItem('attend-study-participant');")
        .as_str()
        .expect("the page keeps the participant id")
        .to_string();
    driver.click("#begin");

    // Image 1, then its count.
    driver.wait_page("count");
    driver.type_into("#count-input", "5");
    driver.click("#count-submit");
    driver.wait(
        "document.getElementById('count').hidden",
        "the count page to close",
    );
    // The tab is closed and reopened: the participant resumes at image 2.
    driver.goto("about:blank");
    driver.goto(&format!("{}/", server.url));
    driver.wait_page("instructions");
    driver.wait(
        "!document.getElementById('resume-note').hidden",
        "the resume note",
    );
    driver.click("#begin");
    driver.wait_page("count");
    driver.type_into("#count-input", "4");
    driver.click("#count-submit");

    driver.wait_page("questionnaire");
    driver.type_into("#age", "34");
    driver.click("#sex option[value=female]");
    driver.click("#cg option[value=basic]");
    driver.click("input[name=noticed][value=no]");
    driver.click("input[name=better][value=same]");
    driver.click("#quality-first option:nth-of-type(5)");
    driver.click("#quality-second option:nth-of-type(4)");
    driver.type_into("#remarks", "none seen");
    driver.click("#q-submit");

    driver.wait_page("forced");
    driver.wait(
        "document.getElementById('forced-question').textContent.includes('first')",
        "forced choice 1",
    );
    driver.click("#choose-left");
    driver.wait(
        "document.getElementById('forced-question').textContent.includes('second')",
        "forced choice 2",
    );
    driver.click("#choose-right");
    driver.wait_page("done");
    drop(driver);
    drop(server);

    // The database holds exactly those answers.
    let db = attend_study::db::Responses::open(&study.join("responses.sqlite")).unwrap();
    let records = db.records().unwrap();
    assert_eq!(records.len(), 1, "one participant");
    let r = &records[0];
    assert_eq!(r.participant.id, id);
    assert!(r.participant.completed_at.is_some());
    let counts: Vec<Option<u32>> = r.trials.iter().map(|t| t.count).collect();
    assert_eq!(counts, [Some(5), Some(4)]);
    for t in &r.trials {
        assert!(
            (t.display_ms - 2000.0).abs() <= DISPLAY_TOLERANCE_MS,
            "image {} was up {} ms over {} frames",
            t.position,
            t.display_ms,
            t.frames
        );
        assert!(t.frames >= 2, "{} frames", t.frames);
        assert!(t.exposures >= 1 && t.exposures <= 2);
    }
    assert_eq!(
        (r.trials[0].level.as_str(), r.trials[1].level.as_str()),
        (
            r.participant.first_level.as_str(),
            r.participant.second_level.as_str()
        )
    );
    let q = r
        .questionnaire
        .as_ref()
        .expect("the questionnaire is stored");
    assert_eq!(
        (
            q.age,
            q.sex.as_str(),
            q.cg_experience.as_str(),
            q.noticed.as_str(),
            q.better.as_str(),
            q.quality_first,
            q.quality_second,
            q.remarks.as_str()
        ),
        (Some(34), "female", "basic", "no", "same", 4, 3, "none seen")
    );
    assert_eq!(r.forced.len(), 2);
    // Left, then right: which level that is depends on the random layout.
    for (f, left) in r.forced.iter().zip([true, false]) {
        let high_left = r.participant.high_left[f.position as usize - 1];
        let expected = if left == high_left { "HQ" } else { "LQ" };
        assert_eq!(f.chosen_level, expected);
    }

    // analyze reports this participant in their condition.
    let o = Command::new(ATTEND)
        .args(["experiment", "analyze"])
        .arg(&study)
        .args(["--format", "json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["included"], json!(1));
    let row = report["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["condition"] == json!(r.participant.condition))
        .unwrap();
    assert_eq!(row["n"], json!(1));
    assert_eq!(row["noticed"], json!(0));
    assert_eq!(row["mean_count"], json!(4.5));
    // The demo shows five teapots: one of the two counts was right.
    assert_eq!(row["count_accuracy"], json!(0.5));
    assert!(study.join("results.png").is_file());

    // export gives the raw answers, one line for the participant.
    let o = Command::new(ATTEND)
        .args(["experiment", "export"])
        .arg(&study)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 2, "{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    let values: Vec<&str> = lines[1].split(',').collect();
    let field = |name: &str| values[header.iter().position(|h| *h == name).unwrap()];
    assert_eq!(field("participant"), id);
    assert_eq!((field("count_1"), field("count_2")), ("5", "4"));
    assert_eq!(
        (field("age"), field("sex"), field("remarks")),
        ("34", "female", "none seen")
    );
}

#[test]
fn repository_studies_and_their_shots_load() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../studies");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        // Study files have [[scenes]]; the others are their shots.
        if path.extension().is_some_and(|e| e == "toml") && text.contains("[[scenes]]") {
            let study = attend_study::config::Study::load(&path).unwrap();
            for scene in &study.scenes {
                let shot = attend_study::config::resolve_shot(&path, &scene.shot);
                if !scene.shot.starts_with("builtin:") {
                    attend_scene::load_shot(&shot)
                        .unwrap_or_else(|e| panic!("{}: {e}", shot.display()));
                }
            }
            n += 1;
        }
    }
    assert!(n >= 1, "studies/ holds at least one study");
}

/// A study whose shot cannot be loaded is refused before anything is written.
#[test]
fn prepare_with_a_bad_shot_writes_nothing() {
    let dir = temp_dir("badshot");
    let study = dir.join("study.toml");
    std::fs::write(
        &study,
        "title = \"t\"\nsize = [96, 72]\n\n[[scenes]]\nname = \"office\"\nshot = \"builtin:demo\"\n\n[[scenes]]\nname = \"gone\"\nshot = \"missing.toml\"\n\n[levels]\nHQ = { spp = 4 }\nSQ = { spp = 1, foveal_spp = 4 }\n",
    )
    .unwrap();
    let out = dir.join("study");
    let o = Command::new(ATTEND)
        .args(["experiment", "prepare"])
        .arg(&study)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("missing.toml"), "{err}");
    assert!(!out.exists(), "a refused prepare left {}", out.display());
}
