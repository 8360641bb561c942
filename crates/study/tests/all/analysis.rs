//! The analysis on a small synthetic data set, against values from an independent
//! implementation: SciPy 1.17.1, `scipy.stats.ttest_ind(condition, hq_hq)` (Student's
//! test, equal_var=True), run on the same 0/1 "noticed" arrays when this test was written:
//!
//! ```text
//! HQ/HQ = [1,0,0,0,0,0,0,0]
//! HQ/LQ = [1,1,1,0]        t = 2.5318484177091665   p = 0.029776397219393402  df = 10
//! LQ/HQ = [1,1,1,1]        t = 4.83045891539648     p = 0.0006913033857629756 df = 10
//! HQ/SQ = [0,0,0,0]        t = -0.6900655593423543  p = 0.5058518285908015    df = 10
//! SQ/HQ = [1,0,0,0]        t = 0.5063696835418333   p = 0.623573521505144     df = 10
//! HQ/LQ+LQ/HQ              t = 4.242640687119285    p = 0.0008197640272555881 df = 14
//! HQ/SQ+SQ/HQ              t = 0.0                  p = 1.0                   df = 14
//! ```

use attend_study::analysis::analyze;
use attend_study::config::Study;
use attend_study::db::{ForcedChoice, Participant, Questionnaire, Record, Trial};
use attend_study::manifest::{MANIFEST_VERSION, Manifest};

fn record(i: usize, condition: &str, noticed: bool, counts: [u32; 2], forced_ok: bool) -> Record {
    let (a, b) = condition.split_once('/').unwrap();
    let trial = |position: u8, level: &str, count| Trial {
        position,
        scene: "office".into(),
        level: level.into(),
        count: Some(count),
        display_ms: 2000.0 + i as f64,
        frames: 120,
        decode_ms: 3.0,
        exposures: 1,
    };
    Record {
        participant: Participant {
            id: format!("{i:032x}"),
            condition: condition.into(),
            first_level: a.into(),
            second_level: b.into(),
            high_left: [true, false],
            created_at: i as f64,
            completed_at: Some(i as f64 + 60.0),
        },
        trials: vec![trial(1, a, counts[0]), trial(2, b, counts[1])],
        questionnaire: Some(Questionnaire {
            age: Some(30),
            sex: "unsaid".into(),
            cg_experience: "basic".into(),
            noticed: if noticed { "yes" } else { "no" }.into(),
            better: "same".into(),
            quality_first: 4,
            quality_second: 4,
            remarks: String::new(),
        }),
        forced: vec![ForcedChoice {
            position: 1,
            shown_level: a.into(),
            chosen_level: a.into(),
            correct: forced_ok,
        }],
        exposures: [1, 1],
    }
}

#[test]
fn the_report_matches_scipy_and_counts_what_it_should() {
    let study = Study::parse("[[scenes]]\nname = \"office\"\nshot = \"office.toml\"\n").unwrap();
    let manifest = Manifest {
        version: MANIFEST_VERSION,
        study,
        answers: vec![Some(5)],
        images: vec![],
    };
    let mut records = Vec::new();
    let mut i = 0;
    let mut add = |condition: &str, noticed: &[bool]| {
        for &n in noticed {
            // Every participant counts 5 then 4: half the counts are right.
            records.push(record(i, condition, n, [5, 4], !n));
            i += 1;
        }
    };
    add(
        "HQ/HQ",
        &[true, false, false, false, false, false, false, false],
    );
    add("HQ/LQ", &[true, true, true, false]);
    add("LQ/HQ", &[true, true, true, true]);
    add("HQ/SQ", &[false, false, false, false]);
    add("SQ/HQ", &[true, false, false, false]);
    // One who stopped before the questionnaire is excluded.
    let mut dropout = record(99, "HQ/LQ", true, [5, 5], true);
    dropout.questionnaire = None;
    records.push(dropout);

    let report = analyze(&manifest, &records);
    assert_eq!((report.included, report.incomplete), (24, 1));
    assert_eq!(report.baseline, "HQ/HQ");
    let expected = [
        ("HQ/HQ", 8, 1, None),
        (
            "HQ/LQ",
            4,
            3,
            Some((2.5318484177091665, 0.029776397219393402, 10.0)),
        ),
        (
            "LQ/HQ",
            4,
            4,
            Some((4.83045891539648, 0.0006913033857629756, 10.0)),
        ),
        (
            "HQ/SQ",
            4,
            0,
            Some((-0.6900655593423543, 0.5058518285908015, 10.0)),
        ),
        (
            "SQ/HQ",
            4,
            1,
            Some((0.5063696835418333, 0.623573521505144, 10.0)),
        ),
        (
            "HQ/LQ+LQ/HQ",
            8,
            7,
            Some((4.242640687119285, 0.0008197640272555881, 14.0)),
        ),
        ("HQ/SQ+SQ/HQ", 8, 1, Some((0.0, 1.0, 14.0))),
    ];
    let rows: Vec<_> = report.conditions.iter().chain(&report.pooled).collect();
    assert_eq!(rows.len(), expected.len());
    for (row, (name, n, noticed, tt)) in rows.iter().zip(expected) {
        assert_eq!(row.condition, name);
        assert_eq!((row.n, row.noticed), (n, noticed), "{name}");
        assert_eq!(row.mean_count, Some(4.5), "{name}");
        assert_eq!(row.count_accuracy, Some(0.5), "{name}");
        assert_eq!(
            row.forced_choice_accuracy,
            Some(1.0 - noticed as f64 / n as f64),
            "{name}"
        );
        match (row.against_baseline, tt) {
            (None, None) => {}
            (Some(r), Some((t, p, df))) => {
                assert!((r.t - t).abs() < 1e-9, "{name}: t {} vs {t}", r.t);
                assert!((r.p - p).abs() < 1e-9, "{name}: p {} vs {p}", r.p);
                assert_eq!(r.df, df, "{name}");
            }
            (got, want) => panic!("{name}: {got:?} vs {want:?}"),
        }
    }
    // Display times: 2000 + i ms, the largest error in HQ/HQ is participant 7's.
    assert_eq!(report.conditions[0].max_display_error_ms, 7.0);

    let md = report.to_markdown();
    assert!(md.contains("| HQ/LQ | 4 | 3 (75 %) |"), "{md}");
    let csv = report.to_csv();
    assert_eq!(csv.lines().count(), 1 + 7);
    assert!(
        csv.lines()
            .nth(2)
            .unwrap()
            .starts_with("HQ/LQ,4,3,0.75,4.5,0.5,")
    );
    let json: serde_json::Value = serde_json::from_str(&report.to_json()).unwrap();
    assert_eq!(json["pooled"][0]["condition"], "HQ/LQ+LQ/HQ");

    let png = attend_study::chart::bar_chart_png(&report);
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    assert!(img.width() > 600 && img.height() > 300);
    // Bars are drawn: the "noticed" colour covers a good part of the plot.
    let blue = img.pixels().filter(|p| p.0 == [46, 89, 150]).count();
    assert!(blue > 2000, "{blue} bar pixels");
}
