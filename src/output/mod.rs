//! Output sets written all or nothing.
//!
//! A build writes several files of one stem (map, report, pictures, exports). A reader
//! (a batch job, a viewer watching the folder, `eval`) must never see a set that is
//! partly new: a PNG beside an old map, or a report without its map. Two kinds of set:
//!
//! - [`LinkedSet`] (what `build`, `stitch` and `run-task` write; module [`linked`]): the
//!   set is written into a fresh folder under `out/.linemap/` and one name,
//!   `.linemap/current`, is switched to it by one rename; every visible file is a
//!   relative link through that name. A kill at any instant leaves the old set or the
//!   new one, and readers ([`read_output`]) check the set against its manifest.
//! - [`OutputSet`] (what `synth` writes into `data/`, whose files the repository commits
//!   and so must stay plain files): every file renamed into place, one after another.
//!   A failed commit is rolled back, but a kill during the commit (a few milliseconds)
//!   can leave new files beside old ones.
//!
//! [`OutputSet`] in two steps:
//!
//! 1. **Stage.** Every file is written to a temporary `.linemap-*` file in the output
//!    folder and synced. Nothing visible changes; a failure (full disk, a bad image)
//!    drops the temporary files and leaves the folder as it was.
//! 2. **Commit.** The staged files are renamed into place in staging order, the caller
//!    staging the map last, so the map's arrival marks a complete set. A file that
//!    already exists is first moved aside; when a rename fails, the files renamed so far
//!    are removed and the moved-aside ones put back, so the folder again holds the old
//!    set. Renames within one folder do not copy data and do not fail for lack of space.
//!
//! Files of the set's family that a run does not write this time (a PNG of the last
//! build, now built without `--png`) are declared with [`OutputSet::supersede`]: the
//! commit moves them aside before the first rename, deletes them with the other old
//! files when it succeeds and puts them back when it fails, so no old picture or export
//! stays beside a new map.
//!
//! A run that is killed mid-way leaves only `.linemap-*` temporary files (and, of a
//! [`LinkedSet`], `.linemap/set-*` folders). Each is named for its owner, `.linemap-<pid>-<start>-<random>` with the process's start time (in
//! clock ticks since boot, from `/proc/<pid>/stat`), so any later run in that folder can
//! tell whether its owner is gone: [`remove_stale`] removes the files whose owner no
//! longer runs (a pid reused by another process has another start time), and files
//! whose owner it cannot tell (no `/proc`, a name without an owner) once they are older
//! than [`STALE_AFTER`]. Every build runs it on its output folder before it starts,
//! whether it then succeeds or fails, and every new set when it opens.
//!
//! Also the encoders every writer shares: [`json_bytes`] (pretty JSON), [`write_json`]
//! (that, written atomically), [`encode_png`].

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::error::{Error, Result};

pub mod linked;
pub use linked::{LinkedSet, SETS_DIR, is_set_link, read_output};

/// Prefix of every temporary file linemap writes.
pub const TEMP_PREFIX: &str = ".linemap-";

/// Temporary files whose owner cannot be told are taken as left over from a killed run
/// and removed once older than this.
pub const STALE_AFTER: Duration = Duration::from_secs(15 * 60);

/// This process's start time (see [`start_ticks`]), read once.
fn own_start() -> Option<u64> {
    static START: std::sync::OnceLock<Option<u64>> = std::sync::OnceLock::new();
    *START.get_or_init(|| start_ticks(std::process::id()))
}

/// This process's owner tag, `<pid>-<start>` (start 0 where it cannot be read).
fn owner_tag() -> &'static str {
    static TAG: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    TAG.get_or_init(|| format!("{}-{}", std::process::id(), own_start().unwrap_or(0)))
}

/// The start time of process `pid` in clock ticks since boot (field 22 of
/// `/proc/<pid>/stat`); `None` when there is no such process or no `/proc`.
fn start_ticks(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces.
    let after = stat.get(stat.rfind(')')? + 1..)?;
    after.split_whitespace().nth(19)?.parse().ok()
}

/// Whether the owner of the temporary file `name` still runs: `Some(false)` when its
/// name gives a pid and start time and no such process runs, `None` when that cannot
/// be told (another naming, no `/proc`, a start time of 0).
fn owner_alive(name: &str) -> Option<bool> {
    let rest = name
        .strip_prefix(TEMP_PREFIX)
        .or_else(|| name.strip_prefix(linked::SET_PREFIX))?;
    let mut parts = rest.splitn(3, '-');
    let pid: u32 = parts.next()?.parse().ok()?;
    let start: u64 = parts.next()?.parse().ok()?;
    parts.next()?;
    // Without a /proc of our own, a missing /proc/<pid> says nothing.
    own_start()?;
    if start == 0 {
        return None;
    }
    Some(start_ticks(pid) == Some(start))
}

/// Files staged for one all-or-nothing commit into one folder.
#[derive(Debug)]
pub struct OutputSet {
    dir: PathBuf,
    staged: Vec<(tempfile::TempPath, PathBuf)>,
    /// Files of the set's family this run does not write: removed at commit.
    superseded: Vec<PathBuf>,
    stale_removed: usize,
}

impl OutputSet {
    /// A set written into `dir` (created if missing); removes stale temporary files.
    pub fn new(dir: &Path) -> Result<OutputSet> {
        Ok(OutputSet {
            dir: dir.to_path_buf(),
            staged: Vec::new(),
            superseded: Vec::new(),
            stale_removed: open_folder(dir)?,
        })
    }

    /// Stale temporary files removed when the set was opened.
    pub fn stale_removed(&self) -> usize {
        self.stale_removed
    }

    /// The path file `name` will have in the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes `bytes` to a temporary file that [`Self::commit`] renames to `name`.
    pub fn stage(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let dest = self.path(name);
        let io_err = |source| Error::Io {
            action: "writing",
            source,
            path: dest.clone(),
        };
        let mut tmp = temp_in(&self.dir).map_err(io_err)?;
        tmp.write_all(bytes).map_err(io_err)?;
        tmp.as_file().sync_all().map_err(io_err)?;
        self.staged.push((tmp.into_temp_path(), dest));
        Ok(())
    }

    /// Declares `name` part of the set although this run does not write it (a PNG the
    /// last build wrote and this one does not): the commit removes an existing `name`
    /// before the staged files land, and puts it back if the commit fails. A name that
    /// is staged is left alone.
    pub fn supersede(&mut self, name: &str) {
        let path = self.path(name);
        self.superseded.push(path);
    }

    /// Moves the superseded files aside, then renames every staged file into place, in
    /// staging order; on a failure the folder is put back as it was. Returns the paths
    /// written.
    pub fn commit(self) -> Result<Vec<PathBuf>> {
        let mut done: Vec<(PathBuf, Option<tempfile::TempPath>)> = Vec::new();
        for dest in &self.superseded {
            if !dest.is_file() || self.staged.iter().any(|(_, staged)| staged == dest) {
                continue;
            }
            let moved = temp_in(&self.dir)
                .map(|t| t.into_temp_path())
                .and_then(|aside| std::fs::rename(dest, &aside).map(|_| aside));
            match moved {
                Ok(aside) => done.push((dest.clone(), Some(aside))),
                Err(source) => {
                    roll_back(done);
                    return Err(Error::Io {
                        action: "moving aside an old output",
                        source,
                        path: dest.clone(),
                    });
                }
            }
        }
        let removed = done.len();
        for (tmp, dest) in self.staged {
            match replace(tmp, &dest, &self.dir) {
                Ok(aside) => done.push((dest, aside)),
                Err(e) => {
                    roll_back(done);
                    return Err(e);
                }
            }
        }
        // Committed: the moved-aside old files are dropped (deleted) here.
        Ok(done
            .into_iter()
            .skip(removed)
            .map(|(dest, _)| dest)
            .collect())
    }
}

/// Puts `tmp` at `dest`, moving an existing `dest` aside first; returns the moved-aside
/// file (deleted when dropped).
fn replace(tmp: tempfile::TempPath, dest: &Path, dir: &Path) -> Result<Option<tempfile::TempPath>> {
    let io_err = |source| Error::Io {
        action: "renaming into place",
        source,
        path: dest.to_path_buf(),
    };
    let aside = if dest.is_file() {
        let aside = temp_in(dir).map_err(io_err)?.into_temp_path();
        std::fs::rename(dest, &aside).map_err(io_err)?;
        Some(aside)
    } else {
        None
    };
    if let Err(e) = tmp.persist(dest) {
        if let Some(aside) = &aside {
            // Best effort: the error below is what the user needs to see.
            let _ = std::fs::rename(aside, dest);
        }
        return Err(io_err(e.error));
    }
    Ok(aside)
}

/// Undoes the renames of a failed commit, newest first.
fn roll_back(done: Vec<(PathBuf, Option<tempfile::TempPath>)>) {
    for (dest, aside) in done.into_iter().rev() {
        let _ = std::fs::remove_file(&dest);
        if let Some(aside) = aside
            && let Err(e) = aside.persist(&dest)
        {
            // Keep the old file under its temporary name rather than delete it.
            let _ = e.path.keep();
        }
    }
}

/// A new `.linemap-<pid>-<start>-*` temporary file in `dir` (see the module docs),
/// readable by all (0644 on Unix).
/// Opens `dir` for a set of outputs: creates it if missing and removes the stale
/// temporary files and sets of killed runs there; returns how many it removed.
pub(crate) fn open_folder(dir: &Path) -> Result<usize> {
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        action: "creating output folder",
        source,
        path: dir.to_path_buf(),
    })?;
    Ok(remove_stale(dir, STALE_AFTER))
}

pub(crate) fn temp_in(dir: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let mut b = tempfile::Builder::new();
    let prefix = format!("{TEMP_PREFIX}{}-", owner_tag());
    b.prefix(&prefix);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o644));
    }
    b.tempfile_in(dir)
}

/// Removes the `.linemap-*` files and links in `dir` and the sets of its
/// `.linemap/` folder (other than the current one) whose owner no longer runs, and
/// those whose owner cannot be told that were last modified more than `age` ago (see
/// the module docs); returns how many. Errors (a file another run removed first) are
/// ignored.
pub fn remove_stale(dir: &Path, age: Duration) -> usize {
    let sets = dir.join(SETS_DIR);
    let current = linked::current_name(&sets);
    let in_sets = std::fs::read_dir(&sets).into_iter().flatten().flatten();
    let stale = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .chain(in_sets)
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let Ok(t) = e.file_type() else {
                return false;
            };
            (name.starts_with(TEMP_PREFIX) && (t.is_file() || t.is_symlink()))
                || (name.starts_with(linked::SET_PREFIX)
                    && t.is_dir()
                    && e.path().parent() == Some(sets.as_path())
                    && current.as_deref() != Some(e.file_name().as_os_str()))
        });
    let now = std::time::SystemTime::now();
    stale
        .filter(|e| match owner_alive(&e.file_name().to_string_lossy()) {
            Some(alive) => !alive,
            None => e
                .path()
                .symlink_metadata()
                .and_then(|m| m.modified())
                .is_ok_and(|t| now.duration_since(t).is_ok_and(|d| d > age)),
        })
        .filter(|e| {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                std::fs::remove_dir_all(e.path()).is_ok()
            } else {
                std::fs::remove_file(e.path()).is_ok()
            }
        })
        .count()
}

/// Serialises `value` as pretty JSON and writes it atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    write_atomic(path, &json_bytes(value)?)
}

/// Pretty JSON with a final newline.
pub fn json_bytes(value: &impl serde::Serialize) -> Result<Vec<u8>> {
    let mut bytes =
        serde_json::to_vec_pretty(value).map_err(|e| Error::Config(format!("json: {e}")))?;
    bytes.push(b'\n');
    Ok(bytes)
}

/// Encodes an image as PNG bytes.
pub fn encode_png(img: &image::RgbImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::Image(e.to_string()))?;
    Ok(bytes)
}

/// Writes `bytes` to `path` atomically: a temporary file in the same folder, renamed
/// into place, so a failed run never leaves a half-written output. Missing parent
/// folders are created (`drift -o out/log.mcap` on a fresh checkout).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|source| Error::Io {
        action: "creating folder",
        source,
        path: dir.to_path_buf(),
    })?;
    let io_err = |source| Error::Io {
        action: "writing",
        source,
        path: path.to_path_buf(),
    };
    let mut tmp = temp_in(dir).map_err(io_err)?;
    tmp.write_all(bytes).map_err(io_err)?;
    tmp.as_file().sync_all().map_err(io_err)?;
    tmp.persist(path).map_err(|e| io_err(e.error))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn write_atomic_creates_missing_folders() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a/b/c.txt");
        write_atomic(&path, b"x").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"x");
        assert_eq!(names(&dir.path().join("a/b")), ["c.txt"]);
    }

    #[test]
    fn nothing_is_visible_before_commit_and_all_after() {
        let dir = tempfile::tempdir().unwrap();
        let mut set = OutputSet::new(dir.path()).unwrap();
        set.stage("a.png", b"png").unwrap();
        set.stage("a.lines.json", b"map").unwrap();
        assert!(!dir.path().join("a.png").exists());
        assert!(!dir.path().join("a.lines.json").exists());
        let written = set.commit().unwrap();
        assert_eq!(written.len(), 2);
        assert_eq!(names(dir.path()), ["a.lines.json", "a.png"]);
        assert_eq!(
            std::fs::read(dir.path().join("a.lines.json")).unwrap(),
            b"map"
        );
    }

    #[test]
    fn superseded_files_go_on_commit_and_come_back_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.png"), b"old png").unwrap();
        std::fs::write(dir.path().join("a.svg"), b"old svg").unwrap();
        let mut set = OutputSet::new(dir.path()).unwrap();
        set.supersede("a.svg"); // staged (after): kept
        set.stage("a.svg", b"new svg").unwrap();
        set.stage("a.lines.json", b"map").unwrap();
        set.supersede("a.png");
        set.supersede("a.geojson"); // absent: nothing to do
        let written = set.commit().unwrap();
        assert_eq!(written.len(), 2);
        assert_eq!(names(dir.path()), ["a.lines.json", "a.svg"]);
        assert_eq!(std::fs::read(dir.path().join("a.svg")).unwrap(), b"new svg");

        // A failing commit brings a superseded file back.
        std::fs::write(dir.path().join("a.png"), b"old png").unwrap();
        std::fs::remove_file(dir.path().join("a.lines.json")).unwrap();
        std::fs::create_dir(dir.path().join("a.lines.json")).unwrap();
        std::fs::write(dir.path().join("a.lines.json").join("x"), b"").unwrap();
        let mut set = OutputSet::new(dir.path()).unwrap();
        set.stage("a.lines.json", b"map").unwrap();
        set.supersede("a.png");
        assert!(set.commit().is_err());
        assert_eq!(names(dir.path()), ["a.lines.json", "a.png", "a.svg"]);
        assert_eq!(std::fs::read(dir.path().join("a.png")).unwrap(), b"old png");
    }

    #[test]
    fn a_dropped_set_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let mut set = OutputSet::new(dir.path()).unwrap();
        set.stage("a.png", b"png").unwrap();
        drop(set);
        assert!(names(dir.path()).is_empty());
    }

    #[test]
    fn a_failed_commit_puts_the_old_set_back() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.png"), b"old png").unwrap();
        // The map's place is taken by a non-empty folder: its rename fails.
        std::fs::create_dir(dir.path().join("a.lines.json")).unwrap();
        std::fs::write(dir.path().join("a.lines.json").join("x"), b"").unwrap();
        let mut set = OutputSet::new(dir.path()).unwrap();
        set.stage("a.png", b"new png").unwrap();
        set.stage("a.lines.json", b"map").unwrap();
        let err = set.commit().unwrap_err().to_string();
        assert!(err.contains("a.lines.json"), "{err}");
        assert_eq!(names(dir.path()), ["a.lines.json", "a.png"]);
        assert_eq!(std::fs::read(dir.path().join("a.png")).unwrap(), b"old png");
    }

    #[test]
    fn stale_temp_files_are_removed_young_ones_kept() {
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join(".linemap-old");
        let young = dir.path().join(".linemap-young");
        std::fs::write(&old, b"x").unwrap();
        std::fs::write(&young, b"x").unwrap();
        std::fs::write(dir.path().join("keep.txt"), b"x").unwrap();
        let hour_ago = std::time::SystemTime::now() - Duration::from_secs(3600);
        std::fs::File::options()
            .write(true)
            .open(&old)
            .unwrap()
            .set_modified(hour_ago)
            .unwrap();
        let set = OutputSet::new(dir.path()).unwrap();
        assert_eq!(set.stale_removed(), 1);
        assert_eq!(names(dir.path()), [".linemap-young", "keep.txt"]);
    }

    #[test]
    fn temp_files_of_runs_that_are_gone_are_removed_at_once() {
        if start_ticks(std::process::id()).is_none() {
            eprintln!("SKIPPED: no /proc here, owners cannot be told (the age rule holds)");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        // A process that ran and ended: its pid, with a start time it never had.
        let gone = std::process::Command::new("true").spawn().unwrap();
        let pid = gone.id();
        let mut gone = gone;
        gone.wait().unwrap();
        let mine = temp_in(dir.path()).unwrap().into_temp_path();
        let own_name = mine.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            own_name.starts_with(&format!("{TEMP_PREFIX}{}-", owner_tag())),
            "{own_name}"
        );
        let dead = format!("{TEMP_PREFIX}{pid}-1-abc");
        let reused = format!("{TEMP_PREFIX}{}-1-abc", std::process::id());
        let unknown = format!("{TEMP_PREFIX}young");
        for n in [&dead, &reused, &unknown] {
            std::fs::write(dir.path().join(n), b"x").unwrap();
        }
        assert_eq!(owner_alive(&own_name), Some(true));
        assert_eq!(owner_alive(&dead), Some(false));
        assert_eq!(
            owner_alive(&reused),
            Some(false),
            "a pid with another start time"
        );
        assert_eq!(owner_alive(&unknown), None);
        assert_eq!(remove_stale(dir.path(), STALE_AFTER), 2);
        let mut left = names(dir.path());
        left.sort();
        let mut want = vec![own_name, unknown];
        want.sort();
        assert_eq!(
            left, want,
            "the live owner's file and the young unknown one stay"
        );
    }
}
