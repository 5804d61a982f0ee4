//! The one way terraplan writes files: a single file through a unique temporary sibling and a
//! rename ([`write_atomic`], [`TempFile`]), and a whole output set staged and published at once
//! ([`OutputSet`]).
//!
//! Every temporary file and staging directory is registered while it exists. The binary calls
//! [`install_signal_cleanup`]: on SIGINT or SIGTERM the registered paths are removed and the
//! process exits 130 or 143. A publish holds the same lock as the cleanup, so a signal during a
//! publish waits for it to finish: the target then holds either the complete old set or the
//! complete new one, never a mix, and no `.tmp-*`/`.staging-*` entry is left behind.
//!
//! Limits (stated, not hidden): a SIGKILL or a power cut can still leave a temporary file or a
//! staging directory (named `.tmp-*`/`.staging-*`; after a kill during a publish, the files it
//! was replacing are in its `.replaced/`), and when the target directory already exists its
//! files are moved aside and the new ones renamed in, a few microseconds apart, inside the
//! locked section (another process reading the directory at that instant can miss a file).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

/// A write failed; names the file or directory.
#[derive(Debug)]
pub struct OutputError {
    /// The file or directory being written.
    pub path: PathBuf,
    /// The I/O error.
    pub source: std::io::Error,
}

impl std::fmt::Display for OutputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.source)
    }
}

/// No `source()`: the message already holds the I/O error, which a `{:#}` chain would
/// otherwise print twice ("Is a directory (os error 21): Is a directory (os error 21)").
impl std::error::Error for OutputError {}

fn oerr(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError {
        path: path.to_path_buf(),
        source,
    }
}

/// Temporary files and staging directories that exist right now (removed on a signal).
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
static COUNTER: AtomicU64 = AtomicU64::new(0);

fn live() -> MutexGuard<'static, Vec<PathBuf>> {
    // A panic while holding the lock leaves a valid Vec: keep using it.
    LIVE.lock().unwrap_or_else(|p| p.into_inner())
}

fn forget(path: &Path) {
    live().retain(|p| p != path);
}

/// A name unique to this process and call: `PREFIX-PID-N`.
fn unique(prefix: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("{prefix}-{}-{n}", std::process::id())
}

fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn remove_any(p: &Path) {
    for _ in 0..3 {
        let r = if p.is_dir() {
            std::fs::remove_dir_all(p)
        } else {
            std::fs::remove_file(p)
        };
        if r.is_ok() || !p.exists() {
            return;
        }
    }
}

/// Remove every registered temporary path (the panic hook calls it before exiting 70). Does
/// nothing when the registry is locked (a publish or a signal cleanup is in progress). Returns
/// how many were removed.
pub fn cleanup_all() -> usize {
    let mut g = match LIVE.try_lock() {
        Ok(g) => g,
        Err(std::sync::TryLockError::Poisoned(p)) => p.into_inner(),
        Err(std::sync::TryLockError::WouldBlock) => return 0,
    };
    let n = g.len();
    for p in g.drain(..) {
        remove_any(&p);
    }
    n
}

/// Install the SIGINT/SIGTERM handler: clean up, then exit 130 (SIGINT) or 143 (SIGTERM).
/// Called once by the binary; a library user that wants the same keeps calling it.
pub fn install_signal_cleanup() -> std::io::Result<()> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])?;
    std::thread::Builder::new()
        .name("terraplan-signals".into())
        .spawn(move || {
            if let Some(sig) = signals.forever().next() {
                // Waits for a publish in progress, then removes what is left and keeps the lock
                // so that no new temporary file can be registered before the exit.
                let mut g = live();
                for p in g.drain(..) {
                    remove_any(&p);
                }
                eprintln!("terraplan: interrupted; temporary files removed, existing outputs left as they were");
                std::process::exit(128 + sig);
            }
        })?;
    Ok(())
}

/// A temporary sibling of `path` (`DIR/.tmp-PID-N-NAME`, extension kept last, so encoders that
/// pick the format from it still work), created empty and registered for cleanup. Write into
/// [`TempFile::path`], then [`TempFile::commit`]; dropping it uncommitted removes it.
pub struct TempFile {
    tmp: PathBuf,
    target: PathBuf,
}

impl TempFile {
    /// Create the temporary sibling of `target`.
    pub fn new(target: &Path) -> Result<TempFile, OutputError> {
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = parent_of(target).join(format!(".{}-{name}", unique("tmp")));
        let mut g = live();
        std::fs::File::create(&tmp).map_err(oerr(target))?;
        g.push(tmp.clone());
        Ok(TempFile {
            tmp,
            target: target.to_path_buf(),
        })
    }

    /// Where to write.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Flush the file to disk and rename it over the target.
    pub fn commit(self) -> Result<(), OutputError> {
        let res = std::fs::File::open(&self.tmp)
            .and_then(|f| f.sync_all())
            .and_then(|_| std::fs::rename(&self.tmp, &self.target));
        res.map_err(oerr(&self.target))
        // Drop removes the temporary file if the rename did not happen.
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if self.tmp.exists() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        forget(&self.tmp);
    }
}

/// Write `bytes` to `path` through a unique temporary sibling and a rename: readers never see a
/// half-written file, and an existing file survives a failed write.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let t = TempFile::new(path)?;
    std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(t.path())
        .and_then(|mut f| f.write_all(bytes))
        .map_err(oerr(path))?;
    t.commit()
}

/// A whole output set (the files of one command run) staged next to its target directory and
/// published at once, or not at all.
///
/// * The target does not exist: the set is staged in `PARENT/.staging-NAME-PID-N` and published
///   by renaming that directory to the target (one atomic rename).
/// * The target is an existing directory: the set is staged in `TARGET/.staging-PID-N` (same
///   file system) and published by renaming each file into place under the cleanup lock; the
///   files of `managed` that the new set lacks are removed, so no stale file of an older set
///   stays. Other files in the target are never touched. The files replaced or removed are
///   first moved aside into the staging directory; a publish that fails part-way (a directory
///   where a file goes, a rename refused) moves the new files back out and the earlier ones
///   back in, so the target then holds the earlier set whole and the error says so.
///
/// Dropping an unpublished set removes the staging directory: the target is left exactly as it
/// was.
pub struct OutputSet {
    target: PathBuf,
    stage: PathBuf,
    fresh: bool,
    names: Vec<String>,
    published: bool,
}

impl OutputSet {
    /// Start staging a set for the directory `target` (its parent is created if missing).
    pub fn begin(target: &Path) -> Result<OutputSet, OutputError> {
        let fresh = !target.exists();
        if !fresh && !target.is_dir() {
            return Err(OutputError {
                path: target.to_path_buf(),
                source: std::io::Error::other("exists and is not a directory"),
            });
        }
        let stage = if fresh {
            let parent = parent_of(target);
            std::fs::create_dir_all(&parent).map_err(oerr(&parent))?;
            let name = target
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "out".into());
            parent.join(format!(".{}", unique(&format!("staging-{name}"))))
        } else {
            target.join(format!(".{}", unique("staging")))
        };
        let mut g = live();
        std::fs::create_dir(&stage).map_err(oerr(&stage))?;
        g.push(stage.clone());
        Ok(OutputSet {
            target: target.to_path_buf(),
            stage,
            fresh,
            names: Vec::new(),
            published: false,
        })
    }

    /// The target directory.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The staging directory (for readers that check a staged file before the publish).
    pub fn staging(&self) -> &Path {
        &self.stage
    }

    /// True when the target directory already holds any of these files (a previous set).
    pub fn target_holds_any(&self, names: &[&str]) -> bool {
        !self.fresh && names.iter().any(|n| self.target.join(n).exists())
    }

    /// The staged path of `name`, recorded as part of the set: write it there (e.g. through a
    /// library writer that takes a path).
    ///
    /// A name may hold a sub-directory (`sortie-01/mission.plan`): it is created in the staging
    /// directory here, and in the target when the set is published.
    pub fn path(&mut self, name: &str) -> PathBuf {
        if !self.names.iter().any(|n| n == name) {
            self.names.push(name.to_string());
        }
        let p = self.stage.join(name);
        if let Some(d) = p.parent() {
            if d != self.stage {
                // A failure shows as the write's own error, naming the file.
                let _ = std::fs::create_dir_all(d);
            }
        }
        p
    }

    /// Where `name` will be once published (for messages).
    pub fn final_path(&self, name: &str) -> PathBuf {
        self.target.join(name)
    }

    /// Stage `name` with these bytes.
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), OutputError> {
        let p = self.path(name);
        let fin = self.final_path(name);
        std::fs::File::create(&p)
            .and_then(|mut f| f.write_all(bytes).and_then(|_| f.sync_all()))
            .map_err(oerr(&fin))
    }

    /// Publish the staged set; `managed` lists every name a set of this command may hold.
    pub fn publish(mut self, managed: &[&str]) -> Result<(), OutputError> {
        let g = live();
        let res = self.publish_locked(managed);
        drop(g);
        if res.is_ok() {
            self.published = true;
            forget(&self.stage);
        }
        res
    }

    fn publish_locked(&self, managed: &[&str]) -> Result<(), OutputError> {
        // Every staged file was flushed to disk when written ([`OutputSet::write`], or the
        // writers' own [`write_atomic`]/[`TempFile::commit`]); a missing one fails the rename.
        if self.fresh {
            return std::fs::rename(&self.stage, &self.target).map_err(oerr(&self.target));
        }
        let unchanged = |path: PathBuf, what: String| OutputError {
            path,
            source: std::io::Error::other(format!(
                "{what}; nothing was published: {} is as it was",
                self.target.display()
            )),
        };
        // Before anything moves: a name of the new set must land on a file or on nothing, in
        // directories (a directory or a file in the way would fail the publish half-way).
        for n in &self.names {
            let fin = self.final_path(n);
            let mut p = fin.as_path();
            while p != self.target {
                let in_the_way = if p == fin {
                    p.symlink_metadata().is_ok_and(|m| m.is_dir())
                } else {
                    p.metadata().is_ok_and(|m| !m.is_dir())
                };
                if in_the_way {
                    let what = if p == fin {
                        "is a directory where this set writes a file"
                    } else {
                        "is a file where this set needs a directory"
                    };
                    return Err(unchanged(p.to_path_buf(), format!("{what}; move it away")));
                }
                match p.parent() {
                    Some(q) => p = q,
                    None => break,
                }
            }
        }
        // Move every file the publish replaces or removes aside (same file system: renames),
        // so a failure part-way can put the earlier set back whole.
        let old = self.stage.join(".replaced");
        std::fs::create_dir(&old).map_err(oerr(&old))?;
        let mut all: Vec<&str> = self.names.iter().map(String::as_str).collect();
        for m in managed {
            if !all.contains(m) {
                all.push(m);
            }
        }
        let mut moved: Vec<&str> = Vec::new();
        let mut placed: Vec<&str> = Vec::new();
        let mut made: Vec<PathBuf> = Vec::new();
        let result: Result<(), OutputError> = (|| {
            for &n in &all {
                let fin = self.final_path(n);
                if fin.symlink_metadata().is_ok_and(|m| !m.is_dir()) {
                    let to = old.join(n);
                    if let Some(d) = to.parent() {
                        std::fs::create_dir_all(d).map_err(oerr(d))?;
                    }
                    std::fs::rename(&fin, &to).map_err(oerr(&fin))?;
                    moved.push(n);
                }
            }
            for n in &self.names {
                let fin = self.final_path(n);
                if let Some(d) = fin.parent() {
                    let mut missing: Vec<PathBuf> = d
                        .ancestors()
                        .take_while(|a| *a != self.target && !a.exists())
                        .map(Path::to_path_buf)
                        .collect();
                    std::fs::create_dir_all(d).map_err(oerr(d))?;
                    missing.reverse();
                    made.extend(missing);
                }
                std::fs::rename(self.stage.join(n), &fin).map_err(oerr(&fin))?;
                placed.push(n);
            }
            Ok(())
        })();
        if let Err(e) = result {
            // Undo: the new files back out, the earlier ones back in, new directories gone.
            let mut lost = Vec::new();
            for &n in placed.iter().rev() {
                let _ = std::fs::rename(self.final_path(n), self.stage.join(n));
            }
            for &n in moved.iter().rev() {
                if std::fs::rename(old.join(n), self.final_path(n)).is_err() {
                    lost.push(n);
                }
            }
            for d in made.iter().rev() {
                let _ = std::fs::remove_dir(d);
            }
            if lost.is_empty() {
                return Err(unchanged(e.path, e.source.to_string()));
            }
            // Keep what could not be put back where the user can find it.
            let keep = self.target.join(format!(".{}", unique("replaced")));
            let kept = std::fs::rename(&old, &keep).is_ok();
            return Err(OutputError {
                path: e.path,
                source: std::io::Error::other(format!(
                    "{}; the publish was undone but {} earlier file(s) could not be put back ({}): \
                     they are in {}",
                    e.source,
                    lost.len(),
                    lost.join(", "),
                    if kept { keep.display() } else { old.display() }
                )),
            });
        }
        // Done: an older set's managed sub-directory left empty (its sortie) goes too.
        for m in managed {
            if !self.names.iter().any(|n| n == m) {
                if let Some(d) = self.final_path(m).parent() {
                    if d != self.target && d.starts_with(&self.target) {
                        let _ = std::fs::remove_dir(d);
                    }
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.stage);
        Ok(())
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if !self.published {
            remove_any(&self.stage);
            forget(&self.stage);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listing(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn write_atomic_replaces_and_leaves_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.txt");
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new");
        assert_eq!(listing(d.path()), ["a.txt"]);
        // A missing directory is an error naming the file, and nothing is registered after it.
        let e = write_atomic(&d.path().join("nope/b.txt"), b"x").unwrap_err();
        assert!(e.to_string().contains("b.txt"), "{e}");
        assert!(!live().iter().any(|p| p.starts_with(d.path())));
    }

    #[test]
    fn temp_files_are_unique_and_removed_when_dropped() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("pic.png");
        let a = TempFile::new(&p).unwrap();
        let b = TempFile::new(&p).unwrap();
        assert_ne!(a.path(), b.path());
        assert!(a.path().to_string_lossy().ends_with(".png"));
        drop(a);
        drop(b);
        assert!(listing(d.path()).is_empty());
    }

    #[test]
    fn a_fresh_set_appears_at_once_or_not_at_all() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("sub/out");
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("a", b"1").unwrap();
        s.write("b", b"2").unwrap();
        assert!(!out.exists(), "nothing visible before the publish");
        s.publish(&["a", "b"]).unwrap();
        assert_eq!(listing(&out), ["a", "b"]);
        assert_eq!(listing(&d.path().join("sub")), ["out"]);
        // Dropped without publishing: the target stays as it was.
        let other = d.path().join("sub/other");
        let mut s = OutputSet::begin(&other).unwrap();
        s.write("a", b"1").unwrap();
        drop(s);
        assert!(!other.exists());
        assert_eq!(listing(&d.path().join("sub")), ["out"]);
    }

    #[test]
    fn an_existing_set_is_replaced_whole_and_other_files_kept() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("out");
        std::fs::create_dir(&out).unwrap();
        for (n, v) in [
            ("a", "old"),
            ("b", "old"),
            ("c", "old"),
            ("notes.txt", "mine"),
        ] {
            std::fs::write(out.join(n), v).unwrap();
        }
        // An unpublished set changes nothing.
        let mut s = OutputSet::begin(&out).unwrap();
        assert!(s.target_holds_any(&["a"]));
        s.write("a", b"new").unwrap();
        drop(s);
        assert_eq!(listing(&out), ["a", "b", "c", "notes.txt"]);
        assert_eq!(std::fs::read_to_string(out.join("a")).unwrap(), "old");
        // A published one replaces a and b, removes the managed c it lacks, keeps notes.txt.
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("a", b"new").unwrap();
        s.write("b", b"new").unwrap();
        s.publish(&["a", "b", "c"]).unwrap();
        assert_eq!(listing(&out), ["a", "b", "notes.txt"]);
        assert_eq!(std::fs::read_to_string(out.join("b")).unwrap(), "new");
        assert_eq!(
            std::fs::read_to_string(out.join("notes.txt")).unwrap(),
            "mine"
        );
    }

    #[test]
    fn sub_directories_are_staged_published_and_emptied() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("out");
        // Fresh: one rename.
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("plan.json", b"1").unwrap();
        s.write("sortie-01/mission.plan", b"a").unwrap();
        s.write("sortie-02/mission.plan", b"b").unwrap();
        s.publish(&["plan.json"]).unwrap();
        assert_eq!(listing(&out), ["plan.json", "sortie-01", "sortie-02"]);
        // Existing: a set with one sortie replaces both, removing the stale sortie-02.
        let managed = [
            "plan.json",
            "mission.plan",
            "sortie-01/mission.plan",
            "sortie-02/mission.plan",
        ];
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("plan.json", b"2").unwrap();
        s.write("sortie-01/mission.plan", b"c").unwrap();
        s.publish(&managed).unwrap();
        assert_eq!(listing(&out), ["plan.json", "sortie-01"]);
        assert_eq!(
            std::fs::read_to_string(out.join("sortie-01/mission.plan")).unwrap(),
            "c"
        );
        // And a single-tour set removes the sorties.
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("mission.plan", b"d").unwrap();
        s.publish(&managed).unwrap();
        assert_eq!(listing(&out), ["mission.plan"]);
    }

    #[test]
    fn a_target_that_is_a_file_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("f");
        std::fs::write(&f, "x").unwrap();
        let e = OutputSet::begin(&f).err().expect("refused");
        assert!(e.to_string().contains("not a directory"), "{e}");
    }

    #[test]
    fn a_publish_that_fails_part_way_puts_the_earlier_set_back() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("out");
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("plan.json", b"old").unwrap();
        s.write("sortie-01/mission.plan", b"old1").unwrap();
        s.write("sortie-02/mission.plan", b"old2").unwrap();
        s.publish(&[]).unwrap();
        std::fs::write(out.join("notes.txt"), "mine").unwrap();
        let managed = [
            "plan.json",
            "sortie-01/mission.plan",
            "sortie-02/mission.plan",
            "sortie-03/mission.plan",
        ];
        let same = |out: &Path| {
            assert_eq!(
                listing(out),
                ["notes.txt", "plan.json", "sortie-01", "sortie-02"]
            );
            for (n, v) in [
                ("plan.json", "old"),
                ("sortie-01/mission.plan", "old1"),
                ("sortie-02/mission.plan", "old2"),
                ("notes.txt", "mine"),
            ] {
                assert_eq!(std::fs::read_to_string(out.join(n)).unwrap(), v, "{n}");
            }
        };
        // A rename that fails after two files are in place (the third staged file is missing):
        // the new files go back out, the earlier ones back in, the new sortie-03 directory goes.
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("plan.json", b"new").unwrap();
        s.write("sortie-01/mission.plan", b"new1").unwrap();
        s.write("sortie-03/mission.plan", b"new3").unwrap();
        let _ = s.path("sortie-02/mission.plan");
        let e = s.publish(&managed).unwrap_err();
        assert!(e.to_string().contains("as it was"), "{e}");
        same(&out);
        // A directory where the new set puts a file: refused before anything moves.
        std::fs::create_dir_all(out.join("sortie-02/profile.png/x")).unwrap();
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("plan.json", b"new").unwrap();
        s.write("sortie-01/mission.plan", b"new1").unwrap();
        s.write("sortie-02/profile.png", b"png").unwrap();
        let e = s.publish(&managed).unwrap_err();
        assert!(e.to_string().contains("is a directory"), "{e}");
        assert!(
            e.path.ends_with("sortie-02/profile.png"),
            "{}",
            e.path.display()
        );
        std::fs::remove_dir_all(out.join("sortie-02/profile.png")).unwrap();
        same(&out);
        // A file where the new set needs a directory: the same.
        std::fs::write(out.join("sortie-03"), "x").unwrap();
        let mut s = OutputSet::begin(&out).unwrap();
        s.write("sortie-03/mission.plan", b"new3").unwrap();
        let e = s.publish(&managed).unwrap_err();
        assert!(e.to_string().contains("is a file"), "{e}");
        std::fs::remove_file(out.join("sortie-03")).unwrap();
        same(&out);
    }
}
