//! Writing output files without ever losing one: each file is written to a temporary file in the target's
//! folder and renamed over the target only once it is complete (a rename within one folder is atomic), so a
//! failed or interrupted write leaves the old file as it was. [`check_target`] refuses, unless forced, a
//! target that is one of the run's input files.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Test hook: with this variable set to a number of milliseconds, every atomic write waits that long between
/// finishing the temporary file and renaming it (so a test can kill the process in between).
pub const PAUSE_ENV: &str = "GRAPHSLAM_TEST_PAUSE_BEFORE_RENAME_MS";

/// A temporary name beside `target`: `.NAME.tmp-PID-N.EXT`, keeping the extension (the figure backends pick
/// their encoder by it) and hidden, so a half-written file never looks like a result.
fn temp_path(target: &Path) -> PathBuf {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = target
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = target
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    let tmp = format!(".{name}.tmp-{}-{n}{ext}", std::process::id());
    match target.parent() {
        Some(d) => d.join(tmp),
        None => PathBuf::from(tmp),
    }
}

fn pause_before_rename() {
    if let Some(ms) = std::env::var(PAUSE_ENV)
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
    {
        std::thread::sleep(std::time::Duration::from_millis(ms));
    }
}

/// Let `write` create the file at the temporary path it is given, then rename it over `target`. When `write`
/// fails, the temporary file is removed and `target` is untouched.
pub fn write_via<E: From<io::Error>>(
    target: &Path,
    write: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let tmp = temp_path(target);
    let result = write(&tmp).and_then(|()| {
        pause_before_rename();
        std::fs::rename(&tmp, target).map_err(E::from)
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Write `target` through a buffered writer, atomically ([`write_via`]); the data reach the disk before
/// the rename.
pub fn write_file(
    target: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> io::Result<()> {
    write_via(target, |tmp| {
        // 1 MiB: a 300 MB file in 300 system calls rather than 37 000.
        let mut w = BufWriter::with_capacity(1 << 20, File::create(tmp)?);
        write(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()
    })
}

/// An output path that would overwrite an input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "refusing to write {target}: it is {what}; pass --force to overwrite it (the write is still atomic)"
)]
pub struct Overwrite {
    /// The output path that was refused.
    pub target: PathBuf,
    /// Which input it is, in words (`the input file …` or `in the folder of the input data set …`).
    pub what: String,
}

/// What a run must not overwrite: its input files and the folders of multi-file data sets (every file in
/// them belongs to the set).
#[derive(Debug, Clone, Default)]
pub struct Inputs {
    /// Input files: an output may not be any of them.
    pub files: Vec<PathBuf>,
    /// Folders of multi-file data sets: an output may not be inside any of them.
    pub folders: Vec<PathBuf>,
}

/// `path` made absolute with its folder resolved (the file itself need not exist).
fn resolve(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = path.canonicalize() {
        return Some(p);
    }
    let name = path.file_name()?;
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    Some(parent.canonicalize().ok()?.join(name))
}

/// Refuse `target` when it is one of `inputs` (the same file, also through links) or lies in one of its
/// folders, unless `force`.
pub fn check_target(target: &Path, inputs: &Inputs, force: bool) -> Result<(), Overwrite> {
    if force {
        return Ok(());
    }
    let Some(t) = resolve(target) else {
        return Ok(()); // the folder does not exist: the write itself will report it
    };
    let refuse = |what: String| Overwrite {
        target: target.to_path_buf(),
        what,
    };
    for f in &inputs.files {
        if resolve(f).is_some_and(|f| f == t) {
            return Err(refuse(format!("the input file {}", f.display())));
        }
    }
    for d in &inputs.folders {
        if let Ok(d) = d.canonicalize()
            && t.starts_with(&d)
        {
            return Err(refuse(format!(
                "in the folder of the input data set {}",
                d.display()
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_keeps_the_old_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.g2o");
        std::fs::write(&target, "old").unwrap();
        let e = write_file(&target, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("refused"))
        })
        .unwrap_err();
        assert_eq!(e.to_string(), "refused");
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        write_file(&target, |w| w.write_all(b"new")).unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "new");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn temporary_name_keeps_folder_and_extension() {
        let t = temp_path(Path::new("a/b/map.png"));
        assert_eq!(t.parent(), Some(Path::new("a/b")));
        assert_eq!(t.extension().unwrap(), "png");
        assert!(
            t.file_name()
                .unwrap()
                .to_str()
                .unwrap()
                .starts_with(".map.png.tmp-")
        );
    }

    #[test]
    fn inputs_and_data_set_folders_are_refused_unless_forced() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("x.graph");
        std::fs::write(&input, "x").unwrap();
        let set = dir.path().join("set");
        std::fs::create_dir(&set).unwrap();
        let inputs = Inputs {
            files: vec![input.clone()],
            folders: vec![set.clone()],
        };
        let via_dot = dir.path().join(".").join("x.graph");
        let e = check_target(&via_dot, &inputs, false).unwrap_err();
        assert!(e.to_string().contains("--force"), "{e}");
        assert!(check_target(&set.join("new.g2o"), &inputs, false).is_err());
        assert!(check_target(&dir.path().join("y.g2o"), &inputs, false).is_ok());
        assert!(check_target(&input, &inputs, true).is_ok());
    }
}
