//! The study's statistics (paper §3.1–3.2, SPEC §10): per condition, how many noticed a
//! difference in quality, the counts and their accuracy, the display times and the forced
//! choice; an unrelated (independent-samples, pooled-variance) t-test of each condition
//! against the baseline (HQ/HQ), on the 0/1 "noticed" answers, reporting t, df and the
//! two-tailed p.
//!
//! The paper pooled each pair of orders (HQ/LQ with LQ/HQ: 32 participants, df = 62
//! against 32 in HQ/HQ); the report gives each condition and each pooled pair.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::config::Study;
use crate::db::Record;
use crate::manifest::Manifest;

/// Result of Student's two-sample t-test with pooled variance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TTest {
    /// The statistic, (mean(a) − mean(b)) / (s_p √(1/n_a + 1/n_b)).
    pub t: f64,
    /// Degrees of freedom, n_a + n_b − 2.
    pub df: f64,
    /// Two-tailed p-value.
    pub p: f64,
}

/// Student's unrelated t-test of `a` against `b` (SciPy's `ttest_ind` with
/// `equal_var=True`). None when a group has fewer than one value, df < 1, or both groups
/// have no variance and equal means (t is undefined); no variance with different means
/// gives t = ±∞, p = 0.
pub fn student_t_test(a: &[f64], b: &[f64]) -> Option<TTest> {
    let (na, nb) = (a.len() as f64, b.len() as f64);
    if a.is_empty() || b.is_empty() || na + nb - 2.0 < 1.0 {
        return None;
    }
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (ma, mb) = (mean(a), mean(b));
    let ss = |x: &[f64], m: f64| x.iter().map(|v| (v - m) * (v - m)).sum::<f64>();
    let df = na + nb - 2.0;
    let pooled = (ss(a, ma) + ss(b, mb)) / df;
    let se = (pooled * (1.0 / na + 1.0 / nb)).sqrt();
    let diff = ma - mb;
    if se == 0.0 {
        if diff == 0.0 {
            return None;
        }
        return Some(TTest {
            t: diff.signum() * f64::INFINITY,
            df,
            p: 0.0,
        });
    }
    let t = diff / se;
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    Some(TTest {
        t,
        df,
        p: 2.0 * dist.sf(t.abs()),
    })
}

/// One row of the report: a condition, or a pooled pair of conditions.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// E.g. `HQ/LQ`, or `HQ/LQ+LQ/HQ` for a pooled pair.
    pub condition: String,
    /// Participants who answered the questionnaire.
    pub n: usize,
    /// Of them, how many said the two images differed in quality.
    pub noticed: usize,
    /// noticed / n.
    pub noticed_share: f64,
    /// Mean count over both images (None in free viewing).
    pub mean_count: Option<f64>,
    /// Share of images counted exactly right (None without a known answer).
    pub count_accuracy: Option<f64>,
    /// Mean measured display time in milliseconds.
    pub mean_display_ms: f64,
    /// Largest deviation of a display time from the target, in milliseconds.
    pub max_display_error_ms: f64,
    /// Share of forced choices that picked the right image.
    pub forced_choice_accuracy: Option<f64>,
    /// The t-test of "noticed" against the baseline (None for the baseline itself).
    pub against_baseline: Option<TTest>,
}

/// The whole report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    /// The study's title.
    pub title: String,
    /// The condition the t-tests compare against.
    pub baseline: String,
    /// Participants who completed the questionnaire (included).
    pub included: usize,
    /// Participants who started but did not reach the questionnaire (excluded).
    pub incomplete: usize,
    /// Images that were shown more than once (after a resume mid-display).
    pub repeated_displays: usize,
    /// One row per condition, in the study's order.
    pub conditions: Vec<Row>,
    /// One row per pair of conditions with the same two levels in either order.
    pub pooled: Vec<Row>,
}

fn row(name: String, records: &[&Record], manifest: &Manifest, baseline: Option<&[f64]>) -> Row {
    let study: &Study = &manifest.study;
    let noticed: Vec<f64> = records
        .iter()
        .map(|r| {
            let q = r.questionnaire.as_ref().expect("included records answered");
            f64::from(u8::from(q.noticed == "yes"))
        })
        .collect();
    let n = records.len();
    let trials: Vec<_> = records.iter().flat_map(|r| &r.trials).collect();
    let counts: Vec<f64> = trials
        .iter()
        .filter_map(|t| t.count.map(f64::from))
        .collect();
    let judged: Vec<bool> = trials
        .iter()
        .filter_map(|t| Some(t.count? == manifest.answer_for(t.position)?))
        .collect();
    let target = study.display_seconds * 1000.0;
    let forced: Vec<bool> = records
        .iter()
        .flat_map(|r| &r.forced)
        .map(|f| f.correct)
        .collect();
    let share = |k: usize, n: usize| (n > 0).then(|| k as f64 / n as f64);
    let noticed_count = noticed.iter().filter(|&&v| v > 0.0).count();
    Row {
        condition: name,
        n,
        noticed: noticed_count,
        noticed_share: share(noticed_count, n).unwrap_or(0.0),
        mean_count: (!counts.is_empty()).then(|| counts.iter().sum::<f64>() / counts.len() as f64),
        count_accuracy: share(judged.iter().filter(|&&b| b).count(), judged.len()),
        mean_display_ms: if trials.is_empty() {
            0.0
        } else {
            trials.iter().map(|t| t.display_ms).sum::<f64>() / trials.len() as f64
        },
        max_display_error_ms: trials
            .iter()
            .map(|t| (t.display_ms - target).abs())
            .fold(0.0, f64::max),
        forced_choice_accuracy: share(forced.iter().filter(|&&b| b).count(), forced.len()),
        against_baseline: baseline.and_then(|b| student_t_test(&noticed, b)),
    }
}

/// Analyses every record of a study.
pub fn analyze(manifest: &Manifest, records: &[Record]) -> Report {
    let study = &manifest.study;
    let included: Vec<&Record> = records
        .iter()
        .filter(|r| r.questionnaire.is_some())
        .collect();
    let baseline = study
        .conditions
        .iter()
        .find(|c| c.first == c.second)
        .unwrap_or(&study.conditions[0])
        .label();
    let of = |labels: &[String]| -> Vec<&Record> {
        included
            .iter()
            .copied()
            .filter(|r| labels.contains(&r.participant.condition))
            .collect()
    };
    let base_records = of(std::slice::from_ref(&baseline));
    let base_noticed: Vec<f64> = base_records
        .iter()
        .map(|r| {
            f64::from(u8::from(
                r.questionnaire.as_ref().is_some_and(|q| q.noticed == "yes"),
            ))
        })
        .collect();
    let conditions = study
        .conditions
        .iter()
        .map(|c| {
            let label = c.label();
            let rs = of(std::slice::from_ref(&label));
            let base = (label != baseline).then_some(base_noticed.as_slice());
            row(label, &rs, manifest, base)
        })
        .collect();
    let mut pooled = Vec::new();
    for (i, a) in study.conditions.iter().enumerate() {
        for b in &study.conditions[i + 1..] {
            if a.first == b.second && a.second == b.first && a.first != a.second {
                let labels = [a.label(), b.label()];
                let rs = of(&labels);
                pooled.push(row(
                    labels.join("+"),
                    &rs,
                    manifest,
                    Some(base_noticed.as_slice()),
                ));
            }
        }
    }
    Report {
        title: study.title.clone(),
        baseline,
        included: included.len(),
        incomplete: records.len() - included.len(),
        repeated_displays: records
            .iter()
            .flat_map(|r| &r.trials)
            .filter(|t| t.exposures > 1)
            .count(),
        conditions,
        pooled,
    }
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{:.0} %", v * 100.0))
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |v| format!("{v:.digits$}"))
}

fn p_text(p: f64) -> String {
    if p < 0.001 {
        format!("{p:.1e}")
    } else {
        format!("{p:.3}")
    }
}

impl Report {
    fn rows(&self) -> impl Iterator<Item = &Row> {
        self.conditions.iter().chain(&self.pooled)
    }

    /// A Markdown table.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "# {}\n\n{} participants included, {} incomplete; t-tests of \"noticed a difference\" against {} (unrelated, pooled variance, two-tailed).\n\n",
            self.title, self.included, self.incomplete, self.baseline
        );
        if self.repeated_displays > 0 {
            s.push_str(&format!(
                "{} image(s) were shown more than once after a resume.\n\n",
                self.repeated_displays
            ));
        }
        s.push_str("| condition | N | noticed | mean count | count accuracy | display ms (mean, max error) | forced choice | t | df | p |\n");
        s.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        for r in self.rows() {
            let (t, df, p) = match r.against_baseline {
                Some(tt) => (format!("{:.2}", tt.t), format!("{}", tt.df), p_text(tt.p)),
                None => ("–".into(), "–".into(), "–".into()),
            };
            s.push_str(&format!(
                "| {} | {} | {} ({}) | {} | {} | {:.0} ({:.0}) | {} | {t} | {df} | {p} |\n",
                r.condition,
                r.n,
                r.noticed,
                pct(Some(r.noticed_share)),
                num(r.mean_count, 2),
                pct(r.count_accuracy),
                r.mean_display_ms,
                r.max_display_error_ms,
                pct(r.forced_choice_accuracy),
            ));
        }
        s
    }

    /// Comma-separated values, one line per row, with a header.
    pub fn to_csv(&self) -> String {
        let mut s = String::from(
            "condition,n,noticed,noticed_share,mean_count,count_accuracy,mean_display_ms,max_display_error_ms,forced_choice_accuracy,t,df,p\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        for r in self.rows() {
            let tt = r.against_baseline;
            s.push_str(&format!(
                "{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.condition,
                r.n,
                r.noticed,
                r.noticed_share,
                opt(r.mean_count),
                opt(r.count_accuracy),
                r.mean_display_ms,
                r.max_display_error_ms,
                opt(r.forced_choice_accuracy),
                opt(tt.map(|t| t.t)),
                opt(tt.map(|t| t.df)),
                opt(tt.map(|t| t.p)),
            ));
        }
        s
    }

    /// Pretty-printed JSON (infinite t is written as null).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a report serialises")
    }
}

/// Quotes a CSV field when it needs it (RFC 4180: commas, quotes, line breaks).
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// First characters with which a spreadsheet reads a cell as a formula (OWASP, "CSV
/// Injection"): `=`, `+`, `-`, `@`, tab and carriage return.
const FORMULA_STARTS: [char; 6] = ['=', '+', '-', '@', '\t', '\r'];

/// A participant's free text made safe for a spreadsheet: text it would run as a
/// formula gets a leading `'` (OWASP's advice), so it shows as the text it was.
fn inert(s: &str) -> String {
    if s.starts_with(FORMULA_STARTS) {
        format!("'{s}")
    } else {
        s.to_string()
    }
}

/// Every participant's raw answers, one CSV line each (for analyses of one's own):
/// id, condition, times, each image's count, display time, frames, decode time and
/// exposures, the questionnaire, the forced choices. Missing answers are empty fields.
pub fn raw_csv(records: &[Record]) -> String {
    let mut s = String::from(
        "participant,condition,created_at,completed_at,\
         count_1,display_ms_1,frames_1,decode_ms_1,exposures_1,\
         count_2,display_ms_2,frames_2,decode_ms_2,exposures_2,\
         age,sex,cg_experience,noticed,better,quality_first,quality_second,remarks,\
         forced_1,forced_1_correct,forced_2,forced_2_correct\n",
    );
    let opt = |v: Option<String>| v.unwrap_or_default();
    for r in records {
        let p = &r.participant;
        let mut f: Vec<String> = vec![
            p.id.clone(),
            p.condition.clone(),
            format!("{:.3}", p.created_at),
            opt(p.completed_at.map(|t| format!("{t:.3}"))),
        ];
        for pos in [1u8, 2] {
            let t = r.trials.iter().find(|t| t.position == pos);
            f.push(opt(t.and_then(|t| t.count).map(|c| c.to_string())));
            f.push(opt(t.map(|t| format!("{:.3}", t.display_ms))));
            f.push(opt(t.map(|t| t.frames.to_string())));
            f.push(opt(t.map(|t| format!("{:.3}", t.decode_ms))));
            f.push(r.exposures[pos as usize - 1].to_string());
        }
        let q = r.questionnaire.as_ref();
        f.push(opt(q.and_then(|q| q.age).map(|a| a.to_string())));
        // What participants typed, made safe to open in a spreadsheet.
        let text = |v: Option<&String>| v.map_or(String::new(), |t| inert(t));
        for v in [
            text(q.map(|q| &q.sex)),
            text(q.map(|q| &q.cg_experience)),
            text(q.map(|q| &q.noticed)),
            text(q.map(|q| &q.better)),
            opt(q.map(|q| q.quality_first.to_string())),
            opt(q.map(|q| q.quality_second.to_string())),
            text(q.map(|q| &q.remarks)),
        ] {
            f.push(v);
        }
        for pos in [1u8, 2] {
            let c = r.forced.iter().find(|c| c.position == pos);
            f.push(opt(c.map(|c| c.chosen_level.clone())));
            f.push(opt(c.map(|c| u8::from(c.correct).to_string())));
        }
        let line: Vec<String> = f.iter().map(|v| csv_field(v)).collect();
        s.push_str(&line.join(","));
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ones(k: usize, n: usize) -> Vec<f64> {
        (0..n).map(|i| if i < k { 1.0 } else { 0.0 }).collect()
    }

    /// Expected values from SciPy 1.17.1, `scipy.stats.ttest_ind(a, b)` (equal_var=True),
    /// run on the same arrays when this test was written.
    #[test]
    fn t_test_matches_scipy() {
        // (a, b, t, p, df)
        type Case = (Vec<f64>, Vec<f64>, f64, f64, f64);
        let cases: [Case; 4] = [
            // 1 of 32 vs 26 of 32 noticed (the paper's HQ/HQ vs HQ/LQ shape).
            (
                ones(1, 32),
                ones(26, 32),
                -10.1788813564384,
                7.487769460536156e-15,
                62.0,
            ),
            // 1 of 32 vs 2 of 32 (HQ/HQ vs HQ/SQ shape).
            (
                ones(1, 32),
                ones(2, 32),
                -0.5836602955995385,
                0.5615662910411826,
                62.0,
            ),
            (
                vec![5., 5., 4., 5., 6., 5., 5., 3.],
                vec![4., 5., 5., 5., 5., 4., 6., 5., 5., 4.],
                -0.13977131156292194,
                0.8905850086491388,
                16.0,
            ),
            (
                vec![0., 0., 0., 0., 1., 0., 0., 0.],
                vec![1., 1., 1., 0., 1., 1., 1., 1.],
                -4.242640687119285,
                0.0008197640272555881,
                14.0,
            ),
        ];
        for (a, b, t, p, df) in cases {
            let r = student_t_test(&a, &b).unwrap();
            assert!((r.t - t).abs() < 1e-10, "t {} vs {t}", r.t);
            assert!(
                (r.p - p).abs() <= 1e-9 * p.max(1e-300) + 1e-14,
                "p {} vs {p}",
                r.p
            );
            assert_eq!(r.df, df);
        }
    }

    /// OWASP's CSV-injection advice: a cell a spreadsheet would evaluate starts with `'`.
    #[test]
    fn participant_text_cannot_be_a_formula() {
        for (typed, written) in [
            (
                "=HYPERLINK(\"http://x\",\"y\")",
                "\"'=HYPERLINK(\"\"http://x\"\",\"\"y\"\")\"",
            ),
            ("+1", "'+1"),
            ("-2+3", "'-2+3"),
            ("@SUM(A1)", "'@SUM(A1)"),
            ("\tx", "'\tx"),
            ("fine = ok", "fine = ok"),
        ] {
            assert_eq!(csv_field(&inert(typed)), written, "{typed:?}");
        }
    }

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(csv_field("a, b"), "\"a, b\"");
        assert_eq!(csv_field("say \"hi\"\nbye"), "\"say \"\"hi\"\"\nbye\"");
    }

    #[test]
    fn degenerate_t_tests() {
        assert_eq!(student_t_test(&[], &[1.0]), None);
        assert_eq!(student_t_test(&[0.0, 0.0], &[0.0, 0.0]), None);
        let r = student_t_test(&[0.0, 0.0], &[1.0, 1.0]).unwrap();
        assert_eq!((r.t, r.p), (f64::NEG_INFINITY, 0.0));
    }
}
