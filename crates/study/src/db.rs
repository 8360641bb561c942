//! The response database: SQLite, one transaction per answer, so a crash or a closed tab
//! loses nothing already answered and a participant can resume where they stopped.

use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::config::Study;
use crate::design;

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS participants (
    id TEXT PRIMARY KEY,
    condition TEXT NOT NULL,
    first_level TEXT NOT NULL,
    second_level TEXT NOT NULL,
    fc1_high_left INTEGER NOT NULL,
    fc2_high_left INTEGER NOT NULL,
    created_at REAL NOT NULL,
    user_agent TEXT,
    screen_width INTEGER,
    screen_height INTEGER,
    pixel_ratio REAL,
    completed_at REAL
);
CREATE TABLE IF NOT EXISTS exposures (
    participant TEXT NOT NULL REFERENCES participants(id),
    position INTEGER NOT NULL,
    count INTEGER NOT NULL,
    PRIMARY KEY (participant, position)
);
CREATE TABLE IF NOT EXISTS trials (
    participant TEXT NOT NULL REFERENCES participants(id),
    position INTEGER NOT NULL,
    scene TEXT NOT NULL,
    level TEXT NOT NULL,
    count INTEGER,
    display_ms REAL NOT NULL,
    frames INTEGER NOT NULL,
    decode_ms REAL NOT NULL,
    answered_at REAL NOT NULL,
    PRIMARY KEY (participant, position)
);
CREATE TABLE IF NOT EXISTS questionnaire (
    participant TEXT PRIMARY KEY REFERENCES participants(id),
    age INTEGER,
    sex TEXT NOT NULL,
    cg_experience TEXT NOT NULL,
    noticed TEXT NOT NULL,
    better TEXT NOT NULL,
    quality_first INTEGER NOT NULL,
    quality_second INTEGER NOT NULL,
    remarks TEXT NOT NULL,
    answered_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS forced_choices (
    participant TEXT NOT NULL REFERENCES participants(id),
    position INTEGER NOT NULL,
    shown_level TEXT NOT NULL,
    chosen_level TEXT NOT NULL,
    correct INTEGER NOT NULL,
    answered_at REAL NOT NULL,
    PRIMARY KEY (participant, position)
);
";

/// One participant's record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Participant {
    /// Anonymous random identifier.
    pub id: String,
    /// The condition's label, e.g. `HQ/LQ`.
    pub condition: String,
    /// Level of the first image.
    pub first_level: String,
    /// Level of the second image.
    pub second_level: String,
    /// Whether the high level of the forced choice is on the left, for image 1 and 2.
    pub high_left: [bool; 2],
    /// Unix seconds.
    pub created_at: f64,
    /// Unix seconds, once the last answer is in.
    pub completed_at: Option<f64>,
}

/// What the page reports about the display it ran on.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Screen {
    /// CSS pixels.
    pub width: u32,
    /// CSS pixels.
    pub height: u32,
    /// Device pixels per CSS pixel.
    pub pixel_ratio: f64,
}

/// One image's display and the answer after it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// 1 or 2.
    pub position: u8,
    /// Scene shown.
    pub scene: String,
    /// Level shown.
    pub level: String,
    /// The count the participant gave (None in free viewing).
    pub count: Option<u32>,
    /// Milliseconds between the first and last animation frame of the display, measured
    /// in the page with requestAnimationFrame timestamps.
    pub display_ms: f64,
    /// Animation frames the image was up.
    pub frames: u32,
    /// Milliseconds the page spent decoding the image before the timer started.
    pub decode_ms: f64,
    /// Times the image was shown (more than one only after a resume mid-display); filled
    /// from [`Record::exposures`] when read, ignored when stored.
    pub exposures: u32,
}

/// The questionnaire's answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Questionnaire {
    /// Years (None: not given).
    pub age: Option<u32>,
    /// female, male, other or unsaid.
    pub sex: String,
    /// none, basic, intermediate or expert.
    pub cg_experience: String,
    /// "Did the two images differ in quality?": yes, no or unsure.
    pub noticed: String,
    /// "Which had the higher quality?": first, second, same or unsure.
    pub better: String,
    /// Quality of the first image, 1 (poor) to 5 (excellent).
    pub quality_first: u8,
    /// Quality of the second image, 1 to 5.
    pub quality_second: u8,
    /// Free text: where any difference was seen.
    pub remarks: String,
}

/// One forced-choice answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForcedChoice {
    /// 1 or 2: "which did you see first / second?"
    pub position: u8,
    /// The level shown at that position.
    pub shown_level: String,
    /// The level chosen.
    pub chosen_level: String,
    /// Whether it is the right one (see [`Study::forced_choice_answer`]).
    pub correct: bool,
}

/// A participant with all their answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Who.
    pub participant: Participant,
    /// Answers after image 1 and 2, as far as given.
    pub trials: Vec<Trial>,
    /// The questionnaire, once answered.
    pub questionnaire: Option<Questionnaire>,
    /// The forced choices, as far as given.
    pub forced: Vec<ForcedChoice>,
    /// How often image 1 and 2 have been put up so far.
    pub exposures: [u32; 2],
}

/// Where a participant is in the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Image `n` and its answer come next.
    Trial(u8),
    /// The questionnaire comes next.
    Questionnaire,
    /// Forced choice `n` comes next.
    Forced(u8),
    /// Everything is answered.
    Done,
}

impl Record {
    /// The next step.
    pub fn stage(&self) -> Stage {
        for p in [1, 2] {
            if !self.trials.iter().any(|t| t.position == p) {
                return Stage::Trial(p);
            }
        }
        if self.questionnaire.is_none() {
            return Stage::Questionnaire;
        }
        for p in [1, 2] {
            if !self.forced.iter().any(|f| f.position == p) {
                return Stage::Forced(p);
            }
        }
        Stage::Done
    }
}

/// Why an answer was refused.
#[derive(Debug, thiserror::Error)]
pub enum Refusal {
    /// No participant with that id.
    #[error("no such participant")]
    UnknownParticipant,
    /// The step was already answered (answers are final).
    #[error("already answered")]
    AlreadyAnswered,
    /// The step is not the participant's next one.
    #[error("out of order: the next step is {0:?}")]
    OutOfOrder(Stage),
    /// The database failed.
    #[error(transparent)]
    Database(#[from] Error),
}

/// The open response database.
pub struct Responses {
    conn: Connection,
}

/// Seconds after joining at which a participant who has not finished stops holding a
/// place in the balance of conditions (our choice: the paper's session takes minutes;
/// an hour leaves slow participants ample room). Their answers stay, and they may still
/// finish: a participant counts again once complete.
pub const ABANDONED_AFTER_S: f64 = 3600.0;

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn sql_err(e: rusqlite::Error) -> Error {
    Error::Database {
        what: "responses".into(),
        message: e.to_string(),
    }
}

fn db_err(path: &str) -> impl Fn(rusqlite::Error) -> Error + '_ {
    move |e| Error::Database {
        what: path.to_string(),
        message: e.to_string(),
    }
}

impl Responses {
    /// Opens (creating if needed) the database at `path`.
    pub fn open(path: &Path) -> Result<Responses, Error> {
        let name = path.display().to_string();
        let conn = Connection::open(path).map_err(db_err(&name))?;
        conn.execute_batch(
            "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;",
        )
        .map_err(db_err(&name))?;
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(db_err(&name))?;
        conn.execute_batch(SCHEMA).map_err(db_err(&name))?;
        Ok(Responses { conn })
    }

    /// Creates a participant, assigning the condition with the fewest participants
    /// relative to its weight (ties broken by `random`), in one transaction. Counted are
    /// the participants who finished and those who joined within [`ABANDONED_AFTER_S`]:
    /// a closed tab does not keep its condition short of finished participants.
    pub fn create_participant(
        &mut self,
        study: &Study,
        id: &str,
        random: u64,
        user_agent: &str,
        screen: &Screen,
    ) -> Result<Participant, Error> {
        let err = sql_err;
        let tx = self
            .conn
            .transaction_with_behavior(TransactionBehavior::Immediate)
            .map_err(&err)?;
        let mut counts = Vec::new();
        for c in &study.conditions {
            let n: u64 = tx
                .query_row(
                    "SELECT COUNT(*) FROM participants WHERE condition = ?1
                     AND (completed_at IS NOT NULL OR created_at > ?2)",
                    params![c.label(), now() - ABANDONED_AFTER_S],
                    |r| r.get(0),
                )
                .map_err(&err)?;
            counts.push(n);
        }
        let ci = design::assign(&study.conditions, &counts, random);
        let c = &study.conditions[ci];
        let p = Participant {
            id: id.to_string(),
            condition: c.label(),
            first_level: c.first.clone(),
            second_level: c.second.clone(),
            high_left: [random >> 32 & 1 == 1, random >> 33 & 1 == 1],
            created_at: now(),
            completed_at: None,
        };
        tx.execute(
            "INSERT INTO participants (id, condition, first_level, second_level, fc1_high_left,
             fc2_high_left, created_at, user_agent, screen_width, screen_height, pixel_ratio)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
            params![
                p.id,
                p.condition,
                p.first_level,
                p.second_level,
                p.high_left[0],
                p.high_left[1],
                p.created_at,
                user_agent,
                screen.width,
                screen.height,
                screen.pixel_ratio
            ],
        )
        .map_err(&err)?;
        tx.commit().map_err(&err)?;
        Ok(p)
    }

    /// One participant with their answers.
    pub fn record(&self, id: &str) -> Result<Option<Record>, Error> {
        let err = sql_err;
        let participant = self
            .conn
            .query_row(
                "SELECT id, condition, first_level, second_level, fc1_high_left, fc2_high_left,
                 created_at, completed_at FROM participants WHERE id = ?1",
                [id],
                |r| {
                    Ok(Participant {
                        id: r.get(0)?,
                        condition: r.get(1)?,
                        first_level: r.get(2)?,
                        second_level: r.get(3)?,
                        high_left: [r.get(4)?, r.get(5)?],
                        created_at: r.get(6)?,
                        completed_at: r.get(7)?,
                    })
                },
            )
            .optional()
            .map_err(&err)?;
        let Some(participant) = participant else {
            return Ok(None);
        };
        let mut st = self
            .conn
            .prepare(
                "SELECT position, scene, level, count, display_ms, frames, decode_ms
                 FROM trials WHERE participant = ?1 ORDER BY position",
            )
            .map_err(&err)?;
        let mut trials = st
            .query_map([id], |r| {
                Ok(Trial {
                    position: r.get(0)?,
                    scene: r.get(1)?,
                    level: r.get(2)?,
                    count: r.get(3)?,
                    display_ms: r.get(4)?,
                    frames: r.get(5)?,
                    decode_ms: r.get(6)?,
                    exposures: 0,
                })
            })
            .map_err(&err)?
            .collect::<Result<Vec<_>, _>>()
            .map_err(&err)?;
        let questionnaire = self
            .conn
            .query_row(
                "SELECT age, sex, cg_experience, noticed, better, quality_first, quality_second,
                 remarks FROM questionnaire WHERE participant = ?1",
                [id],
                |r| {
                    Ok(Questionnaire {
                        age: r.get(0)?,
                        sex: r.get(1)?,
                        cg_experience: r.get(2)?,
                        noticed: r.get(3)?,
                        better: r.get(4)?,
                        quality_first: r.get(5)?,
                        quality_second: r.get(6)?,
                        remarks: r.get(7)?,
                    })
                },
            )
            .optional()
            .map_err(&err)?;
        let mut st = self
            .conn
            .prepare(
                "SELECT position, shown_level, chosen_level, correct FROM forced_choices
                 WHERE participant = ?1 ORDER BY position",
            )
            .map_err(&err)?;
        let forced = st
            .query_map([id], |r| {
                Ok(ForcedChoice {
                    position: r.get(0)?,
                    shown_level: r.get(1)?,
                    chosen_level: r.get(2)?,
                    correct: r.get(3)?,
                })
            })
            .map_err(&err)?
            .collect::<Result<Vec<_>, _>>()
            .map_err(&err)?;
        let mut exposures = [0u32; 2];
        for (pos, slot) in exposures.iter_mut().enumerate() {
            *slot = self
                .conn
                .query_row(
                    "SELECT count FROM exposures WHERE participant = ?1 AND position = ?2",
                    params![id, pos + 1],
                    |r| r.get(0),
                )
                .optional()
                .map_err(&err)?
                .unwrap_or(0);
        }
        // An answered image was shown at least once, reported or not.
        for t in &mut trials {
            t.exposures = exposures[t.position as usize - 1].max(1);
        }
        Ok(Some(Record {
            participant,
            trials,
            questionnaire,
            forced,
            exposures,
        }))
    }

    /// Every participant, in the order they started.
    pub fn records(&self) -> Result<Vec<Record>, Error> {
        let err = sql_err;
        let mut st = self
            .conn
            .prepare("SELECT id FROM participants ORDER BY created_at, id")
            .map_err(&err)?;
        let ids = st
            .query_map([], |r| r.get::<_, String>(0))
            .map_err(&err)?
            .collect::<Result<Vec<_>, _>>()
            .map_err(&err)?;
        let mut out = Vec::with_capacity(ids.len());
        for id in ids {
            out.extend(self.record(&id)?);
        }
        Ok(out)
    }

    fn expect_stage(&self, id: &str, stage: Stage) -> Result<Record, Refusal> {
        let rec = self.record(id)?.ok_or(Refusal::UnknownParticipant)?;
        let next = rec.stage();
        if next == stage {
            return Ok(rec);
        }
        let answered = match (stage, next) {
            (_, Stage::Done) => true,
            (Stage::Trial(a), Stage::Trial(b)) => a < b,
            (Stage::Trial(_), _) => true,
            (Stage::Questionnaire, Stage::Forced(_)) => true,
            (Stage::Forced(a), Stage::Forced(b)) => a < b,
            _ => false,
        };
        Err(if answered {
            Refusal::AlreadyAnswered
        } else {
            Refusal::OutOfOrder(next)
        })
    }

    /// Counts one display of image `position` (the page reports it as the image goes up).
    pub fn record_exposure(&mut self, id: &str, position: u8) -> Result<u32, Refusal> {
        self.expect_stage(id, Stage::Trial(position))?;
        let err = sql_err;
        self.conn
            .execute(
                "INSERT INTO exposures (participant, position, count) VALUES (?1, ?2, 1)
                 ON CONFLICT (participant, position) DO UPDATE SET count = count + 1",
                params![id, position],
            )
            .map_err(&err)
            .map_err(Refusal::from)?;
        let rec = self.record(id)?.ok_or(Refusal::UnknownParticipant)?;
        Ok(rec.exposures[position as usize - 1])
    }

    /// Stores image `trial.position`'s answer.
    pub fn record_trial(&mut self, id: &str, trial: &Trial) -> Result<(), Refusal> {
        self.expect_stage(id, Stage::Trial(trial.position))?;
        let err = sql_err;
        self.conn
            .execute(
                "INSERT INTO trials (participant, position, scene, level, count, display_ms,
                 frames, decode_ms, answered_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![
                    id,
                    trial.position,
                    trial.scene,
                    trial.level,
                    trial.count,
                    trial.display_ms,
                    trial.frames,
                    trial.decode_ms,
                    now()
                ],
            )
            .map_err(&err)?;
        Ok(())
    }

    /// Stores the questionnaire.
    pub fn record_questionnaire(&mut self, id: &str, q: &Questionnaire) -> Result<(), Refusal> {
        self.expect_stage(id, Stage::Questionnaire)?;
        let err = sql_err;
        self.conn
            .execute(
                "INSERT INTO questionnaire (participant, age, sex, cg_experience, noticed, better,
                 quality_first, quality_second, remarks, answered_at)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
                params![
                    id,
                    q.age,
                    q.sex,
                    q.cg_experience,
                    q.noticed,
                    q.better,
                    q.quality_first,
                    q.quality_second,
                    q.remarks,
                    now()
                ],
            )
            .map_err(&err)?;
        Ok(())
    }

    /// Stores a forced choice; the last one also marks the participant complete, in the
    /// same transaction.
    pub fn record_forced(&mut self, id: &str, f: &ForcedChoice) -> Result<(), Refusal> {
        self.expect_stage(id, Stage::Forced(f.position))?;
        let err = sql_err;
        let tx = self.conn.transaction().map_err(&err)?;
        tx.execute(
            "INSERT INTO forced_choices (participant, position, shown_level, chosen_level,
             correct, answered_at) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
            params![
                id,
                f.position,
                f.shown_level,
                f.chosen_level,
                f.correct,
                now()
            ],
        )
        .map_err(&err)?;
        if f.position == 2 {
            tx.execute(
                "UPDATE participants SET completed_at = ?2 WHERE id = ?1",
                params![id, now()],
            )
            .map_err(&err)?;
        }
        tx.commit().map_err(&err)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two conditions of equal weight, four participants (two in each). Both of one
    /// condition abandoned two hours ago: the next two participants go to it, not one to
    /// each. A finished participant who joined as long ago still counts.
    #[test]
    fn abandoned_participants_release_their_condition() {
        let tmp = tempfile::Builder::new()
            .prefix("attend-db-balance-")
            .tempdir()
            .unwrap();
        let dir = tmp.path();
        let study = Study::parse(
            "title = \"t\"\nconditions = [\"HQ/HQ\", \"HQ/LQ\"]\n[[scenes]]\nname = \"a\"\nshot = \"a.toml\"\n",
        )
        .unwrap();
        let mut db = Responses::open(&dir.join("r.sqlite")).unwrap();
        let screen = Screen::default();
        let made: Vec<Participant> = (0..4u64)
            .map(|k| {
                db.create_participant(&study, &format!("p{k}"), k * 7919, "test", &screen)
                    .unwrap()
            })
            .collect();
        let left = made[0].condition.clone();
        let gone: Vec<&str> = made
            .iter()
            .filter(|p| p.condition == left)
            .map(|p| p.id.as_str())
            .collect();
        assert_eq!(gone.len(), 2);
        let long_ago = now() - 2.0 * ABANDONED_AFTER_S;
        for id in &gone {
            db.conn
                .execute(
                    "UPDATE participants SET created_at = ?2 WHERE id = ?1",
                    params![id, long_ago],
                )
                .unwrap();
        }
        for k in 4..6u64 {
            let p = db
                .create_participant(&study, &format!("p{k}"), k * 7919, "test", &screen)
                .unwrap();
            assert_eq!(p.condition, left, "participant {k}");
        }
        // One of the old ones finished after all: it holds its place again, and the
        // condition is now ahead (3 against 2), so the next goes to the other.
        db.conn
            .execute(
                "UPDATE participants SET completed_at = ?2 WHERE id = ?1",
                params![gone[0], now()],
            )
            .unwrap();
        let p = db
            .create_participant(&study, "p6", 6 * 7919, "test", &screen)
            .unwrap();
        assert_ne!(p.condition, left);
    }
}
