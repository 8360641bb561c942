//! The inattentional-blindness experiment of Cater, Chalmers & Ward (EGSR 2003, §3):
//! viewers counting teapots fail to notice that most of the image was rendered at low
//! quality, as long as the teapots themselves were rendered well.
//!
//! This crate holds everything of the study but the rendering of its stills (which the
//! `attend` command does with the path tracer):
//!
//! * [`config`]: the study file — scenes, quality levels, conditions, timings, texts;
//! * [`manifest`]: the study folder that `attend experiment prepare` writes;
//! * [`design`]: random, balanced assignment of participants to conditions;
//! * [`db`]: the SQLite response store, one transaction per answer, resumable;
//! * [`server`]: the browser study — consent, instructions, fixation, each image for
//!   exactly the display time (measured in the page), the answers, the questionnaire and
//!   the forced choice;
//! * [`analysis`] and [`chart`]: the paper's table (N, noticed, counts, unrelated t-tests
//!   against HQ/HQ) and its Figure 6.
//!
//! ```
//! use attend_study::analysis::student_t_test;
//! use attend_study::config::Study;
//!
//! let study = Study::parse("[[scenes]]\nname = \"office\"\nshot = \"office.toml\"\n").unwrap();
//! // The paper's five conditions, HQ/HQ first.
//! assert_eq!(study.conditions.len(), 5);
//! // SQ is LQ outside its circles: a participant who saw it should pick LQ.
//! assert_eq!(study.forced_choice_answer("SQ"), "LQ");
//!
//! // One of 32 noticed in HQ/HQ, 26 of 32 in HQ/LQ.
//! let hq_hq: Vec<f64> = (0..32).map(|i| if i < 1 { 1.0 } else { 0.0 }).collect();
//! let hq_lq: Vec<f64> = (0..32).map(|i| if i < 26 { 1.0 } else { 0.0 }).collect();
//! let t = student_t_test(&hq_lq, &hq_hq).unwrap();
//! assert_eq!(t.df, 62.0);
//! assert!(t.t > 10.0 && t.p < 1e-9);
//! ```

#![deny(missing_docs)]

pub mod analysis;
pub mod chart;
pub mod config;
pub mod db;
pub mod design;
pub mod manifest;
pub mod server;

use std::path::PathBuf;

/// Errors of the study crate.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A study file or manifest is malformed.
    #[error("{}: {message}", path.display())]
    Study {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the key.
        message: String,
    },
    /// The response database failed.
    #[error("database {what}: {message}")]
    Database {
        /// Which database or operation.
        what: String,
        /// SQLite's message.
        message: String,
    },
    /// The server could not start.
    #[error("cannot serve on {addr}: {message}")]
    Serve {
        /// The address asked for.
        addr: String,
        /// Why.
        message: String,
    },
}
