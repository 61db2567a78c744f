//! When an archive was generated, by a rule that gives the same answer for the same sources, so that packing a
//! commit twice gives the same bytes: `SOURCE_DATE_EPOCH` when it is set (the reproducible-builds convention, which
//! a release build or a packager sets), else the time of the last commit that changed what an archive is made of
//! ([`ARCHIVE_SOURCES`], asked of git in the folder the packer runs in), else [`FALLBACK_EPOCH`] (a source tree
//! without git). Not the time of the commit checked out: a commit that changes only the documentation or the tests
//! leaves every archive as it was, byte for byte, so a hash recorded beside them (an example study's `study.json`)
//! stays true.

use std::process::Command;

use crate::core::xml::iso8601_utc;

/// The date when neither `SOURCE_DATE_EPOCH` nor git gives one: 1980-01-01T00:00:00Z, the earliest time a zip
/// entry can carry and the one every entry of the archives carries, so the fallback is as fixed as they are.
pub const FALLBACK_EPOCH: u64 = 315_532_800;

/// The archives' `generationDateAndTime` by the rule of this module, from the process's environment and git.
pub fn generation_date() -> Result<String, String> {
    let variable = std::env::var("SOURCE_DATE_EPOCH").ok();
    generation_date_from(variable.as_deref(), commit_time)
}

/// The rule itself: `source_date_epoch` (a count of seconds, refused when it is anything else), else
/// `commit_time()`, else the fallback.
pub fn generation_date_from(source_date_epoch: Option<&str>, commit_time: impl FnOnce() -> Option<u64>) -> Result<String, String> {
    let seconds = match source_date_epoch {
        Some(text) => text
            .trim()
            .parse::<u64>()
            .map_err(|_| format!("SOURCE_DATE_EPOCH={text:?} is not a count of seconds since 1970-01-01T00:00:00Z"))?,
        None => commit_time().unwrap_or(FALLBACK_EPOCH),
    };
    Ok(iso8601_utc(seconds))
}

/// What the archives are made of: the crate's sources (the models' documentation pages among them), its manifest
/// and lock file, and the two files outside `src/` that the archives carry (the licence and the model's drawing).
pub const ARCHIVE_SOURCES: &[&str] = &["src", "build.rs", "Cargo.toml", "Cargo.lock", "LICENSE", "docs/model.png"];

/// The committer's time of the last commit that changed [`ARCHIVE_SOURCES`], when git is there to say it.
fn commit_time() -> Option<u64> {
    let output = Command::new("git").args(["log", "-1", "--format=%ct", "--"]).args(ARCHIVE_SOURCES).output().ok()?;
    if !output.status.success() {
        return None;
    }
    String::from_utf8(output.stdout).ok()?.trim().parse().ok()
}
