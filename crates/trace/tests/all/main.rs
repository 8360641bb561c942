//! The integration tests of this crate, as one test binary (one build and link instead
//! of one per file); each file is a module, `cargo test -p CRATE --test all MODULE` runs
//! one of them.

mod backends;
mod common;
mod conference;
mod cornell;
mod furnace;
