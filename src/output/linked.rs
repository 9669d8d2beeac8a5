//! Output sets that are whole after a kill at any instant: the set is written into a
//! fresh folder and one name is switched to it.
//!
//! A folder `out/` that receives sets holds, besides the user's view:
//!
//! ```text
//! out/office.incremental.lines.json -> .linemap/current/office.incremental.lines.json
//! out/office.incremental.png        -> .linemap/current/office.incremental.png
//! out/.linemap/current              -> set-<pid>-<start>-<random>
//! out/.linemap/set-<pid>-<start>-<random>/   every file of the folder's sets, and
//!                                             .manifest.json (size and SHA-256 of each)
//! out/.linemap/lock
//! ```
//!
//! Every visible name is a relative symbolic link through the one name
//! `.linemap/current`; a link never changes once made. A commit:
//!
//! 1. **Stage.** The new files are written into a fresh `set-*` folder and synced.
//! 2. **Carry over.** Under the folder's lock (`flock` on `.linemap/lock`, released by
//!    the kernel when a run dies), the current set's files that this commit neither
//!    replaces nor drops are hard-linked into the new folder (no data copied), so the
//!    new folder is the folder's whole new state: other stems of a batch keep theirs.
//!    The manifest is written last into it.
//! 3. **Links.** A name the current set lacks gets its link now; until the switch it
//!    leads nowhere, and a reader sees no file, as in the old set.
//! 4. **Switch.** A new link to the new folder is renamed over `.linemap/current`:
//!    one `rename(2)`, atomic, so every name turns from old to new at one instant.
//! 5. **Tidy.** Links of files the new set does not hold (a PNG of the last build, now
//!    built without `--png`; links of killed runs) are removed, then the old folder.
//!
//! A kill before step 4 leaves the old set (plus links that lead nowhere); after it,
//! the new set. What a kill leaves behind is owner-tagged (`set-<pid>-<start>-*`
//! folders, `.linemap-<pid>-<start>-*` links) and removed by the next run in that
//! folder ([`super::remove_stale`]); stray links by the next commit.
//!
//! **Files that were there before** (a plain file of an older linemap, or of
//! [`super::write_atomic`]) and that the commit replaces or drops: replacing them by
//! links one at a time would show new files beside old ones, so they are first
//! hard-linked into an intermediate set, switched to, and only then turned into links
//! to the same bytes; then the new set is switched to as above. A folder in the place
//! of an output is an error before anything visible changes.
//!
//! **Readers** ([`read_output`]: `eval`, `render`, `compare --baseline`, `stitch`) read
//! a linked output through the set `current` names at that moment and check it against
//! that set's manifest: every file the same build wrote present with its size, the one
//! read with its SHA-256. A set that is not whole (a file truncated or removed by hand, no
//! manifest) is refused with [`Error::NotWhole`]. A plain file is read as before.
//!
//! Why links, not a manifest alone: a manifest lets readers refuse a mixed set, but a
//! kill would still leave one on disk; one switched name leaves none, and the layout a
//! user sees stays `out/<stem>.<method>.lines.json`. Why not `renameat2` with
//! `RENAME_EXCHANGE`: it swaps two names, so a set of several files in a flat folder
//! would still need one swap per file. Copying a folder with `cp -r` or `rsync -a`
//! keeps the links (they are relative); `cp -L` makes plain files of them.
//!
//! Off Unix (no symbolic links without privileges) the commit writes the files one by
//! one, each atomically, as [`super::OutputSet`] does without its roll-back.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::Digest;

use super::{TEMP_PREFIX, owner_tag};
use crate::error::{Error, Result};

/// The folder, inside an output folder, that holds its sets.
pub const SETS_DIR: &str = ".linemap";
/// The one name a commit switches, in [`SETS_DIR`].
const CURRENT: &str = "current";
/// A set's manifest, in its folder (output names never start with a dot and a `set-`).
const MANIFEST: &str = ".manifest.json";
/// The lock file of the commits into one folder, in [`SETS_DIR`].
const LOCK: &str = "lock";
/// Prefix of a set's folder, followed by its owner tag.
pub(crate) const SET_PREFIX: &str = "set-";

/// One file of a set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Entry {
    bytes: u64,
    sha256: String,
    /// The set folder of the commit that wrote it: the files of one build share it, and
    /// a reader checks those (a damaged file of another stem does not block this one).
    written_by: String,
}

/// What a set holds: every file with its size and hash.
#[derive(Debug, Default, serde::Serialize, serde::Deserialize)]
struct Manifest {
    files: BTreeMap<String, Entry>,
}

fn entry_of(bytes: &[u8], written_by: &str) -> Entry {
    let digest = sha2::Sha256::digest(bytes);
    Entry {
        bytes: bytes.len() as u64,
        sha256: digest.iter().map(|b| format!("{b:02x}")).collect(),
        written_by: written_by.to_string(),
    }
}

/// Files staged for one commit into one folder that readers see whole or not at all
/// (see the module docs).
#[derive(Debug)]
pub struct LinkedSet {
    dir: PathBuf,
    /// The new set's folder, made at the first [`Self::stage`].
    set: Option<tempfile::TempDir>,
    /// Names staged, in staging order.
    staged: Vec<String>,
    manifest: Manifest,
    /// Files of the set's family this run does not write: dropped at commit.
    superseded: Vec<String>,
    stale_removed: usize,
}

impl LinkedSet {
    /// A set written into `dir` (created if missing); removes stale temporary files and
    /// sets of killed runs.
    pub fn new(dir: &Path) -> Result<LinkedSet> {
        Ok(LinkedSet {
            dir: dir.to_path_buf(),
            set: None,
            staged: Vec::new(),
            manifest: Manifest::default(),
            superseded: Vec::new(),
            stale_removed: super::open_folder(dir)?,
        })
    }

    /// Stale temporary files (and sets) removed when the set was opened.
    pub fn stale_removed(&self) -> usize {
        self.stale_removed
    }

    /// The path file `name` will have in the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// Writes `bytes` as file `name` of the new set; nothing visible changes until
    /// [`Self::commit`].
    pub fn stage(&mut self, name: &str, bytes: &[u8]) -> Result<()> {
        let dest = self.path(name);
        let io_err = |source| Error::Io {
            action: "writing",
            source,
            path: dest.clone(),
        };
        if !is_output_name(name) {
            return Err(io_err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "not a plain file name linemap writes",
            )));
        }
        let set = self.set_dir().map_err(io_err)?;
        let (file_path, written_by) = (set.join(name), file_name_of(set));
        let mut file = std::fs::File::create(&file_path).map_err(io_err)?;
        file.write_all(bytes).map_err(io_err)?;
        file.sync_all().map_err(io_err)?;
        if self
            .manifest
            .files
            .insert(name.to_string(), entry_of(bytes, &written_by))
            .is_none()
        {
            self.staged.push(name.to_string());
        }
        Ok(())
    }

    /// Declares `name` part of the set although this run does not write it (a PNG the
    /// last build wrote and this one does not): the commit drops it with the switch. A
    /// name that is staged is left alone.
    pub fn supersede(&mut self, name: &str) {
        if is_output_name(name) {
            self.superseded.push(name.to_string());
        }
    }

    /// The new set's folder, made on first use.
    fn set_dir(&mut self) -> std::io::Result<&Path> {
        if self.set.is_none() {
            let sets = self.dir.join(SETS_DIR);
            let prefix = format!("{SET_PREFIX}{}-", owner_tag());
            let make = || {
                std::fs::create_dir_all(&sets)?;
                tempfile::Builder::new().prefix(&prefix).tempdir_in(&sets)
            };
            // Another run may remove an empty sets folder between the two steps.
            let dir = make().or_else(|_| make())?;
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o755))?;
            }
            self.set = Some(dir);
        }
        match &self.set {
            Some(d) => Ok(d.path()),
            None => Err(std::io::Error::other("no set folder")),
        }
    }

    /// Makes the staged set the folder's current one at one instant (see the module
    /// docs); on an error before that instant nothing visible has changed. Returns the
    /// paths written.
    pub fn commit(mut self) -> Result<Vec<PathBuf>> {
        let sets = self.dir.join(SETS_DIR);
        self.set_dir().map_err(|source| Error::Io {
            action: "creating output set",
            source,
            path: sets.clone(),
        })?;
        #[cfg(unix)]
        self.commit_linked(&sets)?;
        #[cfg(not(unix))]
        self.commit_copied()?;
        Ok(self.staged.iter().map(|n| self.dir.join(n)).collect())
    }

    #[cfg(unix)]
    fn commit_linked(&mut self, sets: &Path) -> Result<()> {
        let _lock = lock(sets)?;
        let mut retired = Vec::new();
        let mut old = current_set(sets);
        // Plain files in the place of names this commit touches: into a set first.
        let legacy: Vec<String> = self
            .staged
            .iter()
            .chain(&self.superseded)
            .filter(|n| {
                let p = self.dir.join(n);
                p.symlink_metadata().is_ok() && !is_set_link(&p)
            })
            .cloned()
            .collect();
        if !legacy.is_empty() {
            let mid = adopt(&self.dir, sets, old.as_ref(), &legacy)?;
            retired.extend(old.take().map(|(name, _)| name));
            old = Some(mid);
        }
        let Some(set) = self.set.take() else {
            return Err(Error::Config("output set without a folder".into()));
        };
        let set_name = file_name_of(set.path());
        if let Some((name, manifest)) = &old {
            for (file, entry) in &manifest.files {
                let src = sets.join(name).join(file);
                // A file removed from the set by hand is not carried: its link goes.
                let gone = src.symlink_metadata().is_err();
                if gone || self.manifest.files.contains_key(file) || self.superseded.contains(file)
                {
                    continue;
                }
                link_or_copy(&src, &set.path().join(file))?;
                self.manifest.files.insert(file.clone(), entry.clone());
            }
        }
        write_manifest(set.path(), &self.manifest)?;
        let mut created = Vec::new();
        for name in &self.staged {
            let path = self.dir.join(name);
            if is_set_link(&path) {
                continue;
            }
            if let Err(e) = place_link(&self.dir, name) {
                created.iter().for_each(|p| drop(std::fs::remove_file(p)));
                return Err(e);
            }
            created.push(path);
        }
        sync_dir(&self.dir);
        // The one instant: from here the new set is the folder's.
        let kept = set.keep();
        if let Err(e) = switch(sets, &set_name) {
            created.iter().for_each(|p| drop(std::fs::remove_file(p)));
            let _ = std::fs::remove_dir_all(&kept);
            return Err(e);
        }
        remove_stray_links(&self.dir, &self.manifest);
        retired.extend(old.map(|(name, _)| name));
        for name in retired {
            let _ = std::fs::remove_dir_all(sets.join(name));
        }
        Ok(())
    }

    /// Off Unix: each file written into place atomically, the superseded ones removed.
    #[cfg(not(unix))]
    fn commit_copied(&mut self) -> Result<()> {
        for name in &self.superseded {
            if !self.manifest.files.contains_key(name) {
                let _ = std::fs::remove_file(self.dir.join(name));
            }
        }
        let set = self.set_dir().map(Path::to_path_buf).ok();
        for name in &self.staged {
            let from = set.as_ref().map(|s| s.join(name)).unwrap_or_default();
            let bytes = std::fs::read(&from).map_err(|source| Error::Io {
                action: "reading staged output",
                source,
                path: from.clone(),
            })?;
            super::write_atomic(&self.dir.join(name), &bytes)?;
        }
        Ok(())
    }
}

impl Drop for LinkedSet {
    /// An uncommitted set leaves nothing: its folder goes, and the sets folder with it
    /// when that is empty (a first build that failed).
    fn drop(&mut self) {
        if let Some(set) = self.set.take() {
            drop(set);
            let _ = std::fs::remove_dir(self.dir.join(SETS_DIR));
        }
    }
}

/// A plain name of one file in the output folder, none of linemap's own.
fn is_output_name(name: &str) -> bool {
    let p = Path::new(name);
    p.components().count() == 1
        && p.file_name().is_some_and(|f| f == name)
        && !name.starts_with(TEMP_PREFIX)
        && name != SETS_DIR
        && name != MANIFEST
}

fn file_name_of(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The link every visible name of a set is: `.linemap/current/<name>`.
fn link_target(name: &str) -> PathBuf {
    Path::new(SETS_DIR).join(CURRENT).join(name)
}

/// Whether `path` is a set's link (see the module docs).
pub fn is_set_link(path: &Path) -> bool {
    let Some(name) = path.file_name() else {
        return false;
    };
    std::fs::read_link(path).is_ok_and(|t| t == link_target(&name.to_string_lossy()))
}

/// The current set's folder name and manifest, if the folder has one. A manifest that
/// cannot be read is made again from the files (a set damaged by hand is carried as
/// it is rather than blocking every later build).
fn current_set(sets: &Path) -> Option<(String, Manifest)> {
    let name = file_name_of(&std::fs::read_link(sets.join(CURRENT)).ok()?);
    if !name.starts_with(SET_PREFIX) {
        return None;
    }
    let dir = sets.join(&name);
    let manifest = read_manifest(&dir)
        .ok()
        .or_else(|| manifest_of_files(&dir).ok())?;
    Some((name, manifest))
}

fn read_manifest(set: &Path) -> std::io::Result<Manifest> {
    let bytes = std::fs::read(set.join(MANIFEST))?;
    serde_json::from_slice(&bytes).map_err(std::io::Error::other)
}

fn manifest_of_files(set: &Path) -> std::io::Result<Manifest> {
    let mut m = Manifest::default();
    for e in std::fs::read_dir(set)?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name != MANIFEST && e.file_type().is_ok_and(|t| t.is_file()) {
            let bytes = std::fs::read(e.path())?;
            m.files.insert(name, entry_of(&bytes, "(remade)"));
        }
    }
    Ok(m)
}

fn write_manifest(set: &Path, m: &Manifest) -> Result<()> {
    let path = set.join(MANIFEST);
    let io_err = |source| Error::Io {
        action: "writing the output set's manifest",
        source,
        path: path.clone(),
    };
    let mut f = std::fs::File::create(&path).map_err(io_err)?;
    f.write_all(&super::json_bytes(m)?).map_err(io_err)?;
    f.sync_all().map_err(io_err)?;
    sync_dir(set);
    Ok(())
}

/// The folder's commit lock, held until the file is dropped.
#[cfg(unix)]
fn lock(sets: &Path) -> Result<std::fs::File> {
    let path = sets.join(LOCK);
    let io_err = |source| Error::Io {
        action: "locking the output folder",
        source,
        path: path.clone(),
    };
    let f = std::fs::File::options()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(io_err)?;
    f.lock().map_err(io_err)?;
    Ok(f)
}

/// `dest` as a hard link to `src` (a copy where the file system has none, or where
/// `src` is itself a link); a folder is an error naming `dest`'s output.
#[cfg(unix)]
fn link_or_copy(src: &Path, dest: &Path) -> Result<()> {
    let is_link = src
        .symlink_metadata()
        .is_ok_and(|m| m.file_type().is_symlink());
    let done = if is_link {
        Err(std::io::Error::other("a link"))
    } else {
        std::fs::hard_link(src, dest)
    };
    done.or_else(|_| std::fs::copy(src, dest).map(drop))
        .map_err(|source| Error::Io {
            action: "carrying an output into the new set",
            source,
            path: src.to_path_buf(),
        })
}

/// The plain files `legacy` (in `dir`, in the place of outputs) and the current set
/// `old` gathered into a new set that is switched to; then each plain file is replaced
/// by its link, which leads to the same bytes. Returns the new set.
#[cfg(unix)]
fn adopt(
    dir: &Path,
    sets: &Path,
    old: Option<&(String, Manifest)>,
    legacy: &[String],
) -> Result<(String, Manifest)> {
    let mid = tempfile::Builder::new()
        .prefix(&format!("{SET_PREFIX}{}-", owner_tag()))
        .tempdir_in(sets)
        .map_err(|source| Error::Io {
            action: "creating output set",
            source,
            path: sets.to_path_buf(),
        })?;
    let mut manifest = Manifest::default();
    for name in legacy {
        let path = dir.join(name);
        if path.symlink_metadata().is_ok_and(|m| m.is_dir()) {
            return Err(Error::Io {
                action: "renaming into place",
                source: std::io::Error::new(
                    std::io::ErrorKind::IsADirectory,
                    "a folder is in the place of this output",
                ),
                path,
            });
        }
        link_or_copy(&path, &mid.path().join(name))?;
        let bytes = std::fs::read(mid.path().join(name)).map_err(|source| Error::Io {
            action: "reading an older output",
            source,
            path: path.clone(),
        })?;
        manifest
            .files
            .insert(name.clone(), entry_of(&bytes, "(adopted)"));
    }
    if let Some((name, m)) = old {
        for (file, entry) in &m.files {
            let src = sets.join(name).join(file);
            if !manifest.files.contains_key(file) && src.symlink_metadata().is_ok() {
                link_or_copy(&src, &mid.path().join(file))?;
                manifest.files.insert(file.clone(), entry.clone());
            }
        }
    }
    write_manifest(mid.path(), &manifest)?;
    let mid_name = file_name_of(mid.path());
    let kept = mid.keep();
    if let Err(e) = switch(sets, &mid_name) {
        let _ = std::fs::remove_dir_all(&kept);
        return Err(e);
    }
    for name in legacy {
        place_link(dir, name)?;
    }
    Ok((mid_name, manifest))
}

/// A unique owner-tagged temporary name in `dir` (see the module docs of `output`).
#[cfg(unix)]
fn temp_name(dir: &Path) -> PathBuf {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    dir.join(format!("{TEMP_PREFIX}{}-l{n}x{nanos}", owner_tag()))
}

/// `target` as a symbolic link at `dest`, made under a temporary name and renamed into
/// place, so `dest` is the old entry or the new link at every instant.
#[cfg(unix)]
fn link_into_place(target: &Path, dest: &Path, dir: &Path) -> Result<()> {
    let tmp = temp_name(dir);
    let io_err = |source| Error::Io {
        action: "renaming into place",
        source,
        path: dest.to_path_buf(),
    };
    std::os::unix::fs::symlink(target, &tmp).map_err(io_err)?;
    std::fs::rename(&tmp, dest).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io_err(e)
    })
}

/// Gives output `name` in `dir` its link.
#[cfg(unix)]
fn place_link(dir: &Path, name: &str) -> Result<()> {
    link_into_place(&link_target(name), &dir.join(name), dir)
}

/// Switches `current` in `sets` to the set `set_name`: the commit's one instant.
#[cfg(unix)]
fn switch(sets: &Path, set_name: &str) -> Result<()> {
    link_into_place(Path::new(set_name), &sets.join(CURRENT), sets)?;
    sync_dir(sets);
    Ok(())
}

/// Removes the set links in `dir` to files the current set (`manifest`) does not hold.
#[cfg(unix)]
fn remove_stray_links(dir: &Path, manifest: &Manifest) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if e.file_type().is_ok_and(|t| t.is_symlink())
            && !manifest.files.contains_key(&name)
            && is_set_link(&e.path())
        {
            let _ = std::fs::remove_file(e.path());
        }
    }
    sync_dir(dir);
}

/// Syncs a folder's entries (best effort: not every file system can).
fn sync_dir(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

/// The current set of the sets folder `sets`, for [`super::remove_stale`]: never removed.
pub(crate) fn current_name(sets: &Path) -> Option<std::ffi::OsString> {
    std::fs::read_link(sets.join(CURRENT))
        .ok()
        .and_then(|t| t.file_name().map(|n| n.to_os_string()))
}

/// Reads the output at `path` (at most `max_bytes`, as [`crate::io::read_bounded`]).
/// A set's link is read through the set `current` names now and checked against its
/// manifest: every file the same build wrote present with its size, this one with its
/// SHA-256; a set that is not whole is [`Error::NotWhole`]. A plain file is read as it
/// is.
pub fn read_output(path: &Path, max_bytes: u64, action: &'static str) -> Result<Vec<u8>> {
    if !is_set_link(path) {
        return Ok(crate::io::read_bounded(path, max_bytes, action)?.0);
    }
    let sets = path.parent().unwrap_or(Path::new(".")).join(SETS_DIR);
    let mut tries = 0;
    loop {
        let set = std::fs::read_link(sets.join(CURRENT)).map_err(|e| Error::NotWhole {
            reason: format!("{SETS_DIR}/{CURRENT} beside it cannot be read ({e})"),
            path: path.to_path_buf(),
        })?;
        let read = read_in_set(path, &sets.join(&set), max_bytes, action);
        // A build that switched the folder to its new set while this one was read: again.
        let replaced = std::fs::read_link(sets.join(CURRENT)).ok() != Some(set);
        tries += 1;
        if read.is_ok() || !replaced || tries == 3 {
            return read;
        }
    }
}

/// [`read_output`] of `path` in the set folder `set_dir`.
fn read_in_set(
    path: &Path,
    set_dir: &Path,
    max_bytes: u64,
    action: &'static str,
) -> Result<Vec<u8>> {
    let not_whole = |reason: String| Error::NotWhole {
        reason,
        path: path.to_path_buf(),
    };
    let name = file_name_of(path);
    let manifest = read_manifest(set_dir).map_err(|e| {
        not_whole(format!(
            "the set {} has no manifest ({e})",
            set_dir.display()
        ))
    })?;
    let Some(entry) = manifest.files.get(&name) else {
        return Err(not_whole(format!(
            "the folder's current set has no {name} (a link left by a run that was killed; \
             the next build in this folder removes it)"
        )));
    };
    let one_build = manifest
        .files
        .iter()
        .filter(|(_, e)| e.written_by == entry.written_by);
    for (file, e) in one_build {
        let got = std::fs::metadata(set_dir.join(file)).map(|m| m.len());
        if got.as_ref().ok() != Some(&e.bytes) {
            let got = got.map_or_else(|e| format!("missing ({e})"), |n| format!("{n} bytes"));
            return Err(not_whole(format!(
                "{file} of its set is {got}, the set's manifest says {} bytes",
                e.bytes
            )));
        }
    }
    let (bytes, _) = crate::io::read_bounded(&set_dir.join(&name), max_bytes, action)?;
    let got = entry_of(&bytes, &entry.written_by);
    if got != *entry {
        return Err(not_whole(format!(
            "its bytes have SHA-256 {}, the set's manifest says {}",
            got.sha256, entry.sha256
        )));
    }
    Ok(bytes)
}

#[cfg(test)]
#[cfg(unix)]
mod tests {
    use super::super::{STALE_AFTER, remove_stale};
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn commit(dir: &Path, files: &[(&str, &[u8])], superseded: &[&str]) -> Result<Vec<PathBuf>> {
        let mut set = LinkedSet::new(dir)?;
        for (name, bytes) in files {
            set.stage(name, bytes)?;
        }
        for name in superseded {
            set.supersede(name);
        }
        set.commit()
    }

    fn sets_in(dir: &Path) -> Vec<String> {
        names(&dir.join(SETS_DIR))
            .into_iter()
            .filter(|n| n.starts_with(SET_PREFIX))
            .collect()
    }

    #[test]
    fn a_commit_switches_the_whole_folder_and_keeps_other_stems() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let mut set = LinkedSet::new(d).unwrap();
        set.stage("a.png", b"png 1").unwrap();
        set.stage("a.lines.json", b"map 1").unwrap();
        assert_eq!(names(d), [SETS_DIR], "nothing visible before the commit");
        assert_eq!(set.commit().unwrap().len(), 2);
        assert_eq!(names(d), [SETS_DIR, "a.lines.json", "a.png"]);
        assert!(is_set_link(&d.join("a.png")));
        assert_eq!(std::fs::read(d.join("a.png")).unwrap(), b"png 1");
        // Another stem: a's files are carried over, not copied or dropped.
        commit(d, &[("b.lines.json", b"map b")], &[]).unwrap();
        assert_eq!(std::fs::read(d.join("a.lines.json")).unwrap(), b"map 1");
        // a again, without its PNG: the PNG goes, the old set folder too.
        commit(d, &[("a.lines.json", b"map 2")], &["a.png", "a.svg"]).unwrap();
        assert_eq!(names(d), [SETS_DIR, "a.lines.json", "b.lines.json"]);
        assert_eq!(std::fs::read(d.join("a.lines.json")).unwrap(), b"map 2");
        assert_eq!(std::fs::read(d.join("b.lines.json")).unwrap(), b"map b");
        assert_eq!(sets_in(d).len(), 1, "{:?}", sets_in(d));
        assert_eq!(
            names(&d.join(SETS_DIR).join(&sets_in(d)[0])),
            [MANIFEST, "a.lines.json", "b.lines.json"]
        );
    }

    #[test]
    fn plain_files_of_older_runs_are_replaced_whole() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        for (n, b) in [
            ("a.png", "old png"),
            ("a.lines.json", "old map"),
            ("keep", "k"),
        ] {
            std::fs::write(d.join(n), b).unwrap();
        }
        commit(d, &[("a.lines.json", b"new map")], &["a.png"]).unwrap();
        assert_eq!(names(d), [SETS_DIR, "a.lines.json", "keep"]);
        assert_eq!(std::fs::read(d.join("a.lines.json")).unwrap(), b"new map");
        assert!(
            !is_set_link(&d.join("keep")),
            "an untouched plain file stays plain"
        );
        assert_eq!(sets_in(d).len(), 1, "the intermediate set is removed");
    }

    #[test]
    fn a_folder_in_the_place_of_an_output_fails_before_anything_changes() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        commit(d, &[("a.png", b"old png"), ("a.lines.json", b"old")], &[]).unwrap();
        std::fs::remove_file(d.join("a.lines.json")).unwrap();
        std::fs::create_dir(d.join("a.lines.json")).unwrap();
        std::fs::write(d.join("a.lines.json/x"), b"").unwrap();
        let err = commit(
            d,
            &[("a.png", b"new"), ("a.svg", b"s"), ("a.lines.json", b"m")],
            &[],
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("a.lines.json"), "{err}");
        assert_eq!(
            names(d),
            [SETS_DIR, "a.lines.json", "a.png"],
            "no new link stays"
        );
        assert_eq!(std::fs::read(d.join("a.png")).unwrap(), b"old png");
        assert_eq!(sets_in(d).len(), 1);
    }

    #[test]
    fn a_dropped_set_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let mut set = LinkedSet::new(dir.path()).unwrap();
        set.stage("a.png", b"png").unwrap();
        drop(set);
        assert!(names(dir.path()).is_empty());
        let mut set = LinkedSet::new(dir.path()).unwrap();
        assert!(set.stage("../a.png", b"png").is_err());
        assert!(set.stage(MANIFEST, b"x").is_err());
    }

    #[test]
    fn readers_refuse_a_set_that_is_not_whole() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        commit(
            d,
            &[("a.report.json", b"report"), ("a.lines.json", b"map")],
            &[],
        )
        .unwrap();
        commit(d, &[("b.lines.json", b"map b")], &[]).unwrap();
        let read = |n: &str| read_output(&d.join(n), 1 << 20, "reading map");
        assert_eq!(read("a.lines.json").unwrap(), b"map");
        let current = d.join(SETS_DIR).join(CURRENT);
        // Another build's file damaged: a's set is still whole.
        std::fs::write(current.join("b.lines.json"), b"map B").unwrap();
        assert_eq!(read("a.lines.json").unwrap(), b"map");
        let err = read("b.lines.json").unwrap_err().to_string();
        assert!(
            err.contains("not whole") && err.contains("SHA-256"),
            "{err}"
        );
        // a's report truncated: a's map is refused, naming the report.
        std::fs::write(current.join("a.report.json"), b"rep").unwrap();
        let err = read("a.lines.json").unwrap_err().to_string();
        assert!(err.contains("a.report.json of its set is 3 bytes"), "{err}");
        assert!(err.contains("a.lines.json"), "{err}");
        std::fs::remove_file(current.join("a.report.json")).unwrap();
        let err = read("a.lines.json").unwrap_err().to_string();
        assert!(err.contains("a.report.json of its set is missing"), "{err}");
        // A link of a killed run, to nothing in the set.
        place_link(d, "c.lines.json").unwrap();
        let err = read("c.lines.json").unwrap_err().to_string();
        assert!(err.contains("no c.lines.json"), "{err}");
        // The next commit removes that link; a plain file is read as it is.
        commit(d, &[("a.lines.json", b"map 2")], &[]).unwrap();
        assert!(d.join("c.lines.json").symlink_metadata().is_err());
        std::fs::write(d.join("plain.json"), b"plain").unwrap();
        assert_eq!(read("plain.json").unwrap(), b"plain");
    }

    #[test]
    fn sets_of_killed_runs_go_the_current_one_stays() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        commit(d, &[("a.lines.json", b"map")], &[]).unwrap();
        let sets = d.join(SETS_DIR);
        // A run that is gone: a pid that ended, with a start time it never had.
        let mut gone = std::process::Command::new("true").spawn().unwrap();
        let pid = gone.id();
        gone.wait().unwrap();
        let dead_set = sets.join(format!("{SET_PREFIX}{pid}-1-abc"));
        std::fs::create_dir(&dead_set).unwrap();
        std::fs::write(dead_set.join("a.png"), b"half").unwrap();
        let dead_link = d.join(format!("{TEMP_PREFIX}{pid}-1-l0"));
        std::os::unix::fs::symlink("nowhere", &dead_link).unwrap();
        if super::super::own_start().is_none() {
            eprintln!("SKIPPED: no /proc here, owners cannot be told");
            return;
        }
        assert_eq!(remove_stale(d, STALE_AFTER), 2);
        assert!(!dead_set.exists() && dead_link.symlink_metadata().is_err());
        assert_eq!(sets_in(d).len(), 1);
        assert_eq!(
            read_output(&d.join("a.lines.json"), 100, "r").unwrap(),
            b"map"
        );
    }
}
