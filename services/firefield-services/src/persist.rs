//! The edge's state on disk (issue 7, "Faults"): the fire map and the current goal, so that an
//! edge service killed with `kill -9` and restarted carries on where it was.
//!
//! Each piece is one small JSON file under the service's `--state-dir`, replaced atomically:
//! written to a temporary file in the same directory, flushed to the disk, renamed over the old
//! one, and the directory flushed, so that a crash at any moment leaves either the old or the
//! new state, never a torn one. A file that does not parse (written by something else, or a
//! disk fault) is set aside as `NAME.corrupt` and reported, never silently overwritten.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

/// The version of the state files' layout.
const VERSION: u32 = 1;

/// A directory of state files.
#[derive(Debug, Clone)]
pub struct StateDir {
    dir: PathBuf,
}

#[derive(Serialize, serde::Deserialize)]
struct Envelope<T> {
    version: u32,
    robot_id: String,
    value: Option<T>,
}

impl StateDir {
    /// Opens (creating it if needed) the directory.
    pub fn open(dir: impl Into<PathBuf>) -> Result<Self, String> {
        let dir = dir.into();
        std::fs::create_dir_all(&dir)
            .map_err(|e| format!("--state-dir {}: cannot create it: {e}", dir.display()))?;
        // Find out now, not at the first save, when the directory cannot be written.
        let probe = dir.join(".firefield-write-test");
        std::fs::write(&probe, b"")
            .and_then(|()| std::fs::remove_file(&probe))
            .map_err(|e| format!("--state-dir {}: cannot write to it: {e}", dir.display()))?;
        Ok(Self { dir })
    }

    #[must_use]
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(format!("{name}.json"))
    }

    /// Replaces `name` with `value` (`None`: nothing current, e.g. no goal) atomically.
    pub fn save<T: Serialize>(
        &self,
        name: &str,
        robot_id: &str,
        value: Option<&T>,
    ) -> Result<(), String> {
        let path = self.path(name);
        let envelope = Envelope {
            version: VERSION,
            robot_id: robot_id.to_owned(),
            value,
        };
        let bytes = serde_json::to_vec_pretty(&envelope)
            .map_err(|e| format!("{}: cannot encode: {e}", path.display()))?;
        write_atomically(&path, &bytes).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// What `name` holds for `robot_id`: `Ok(None)` when there is no file or nothing current.
    /// A file that does not parse, of another layout version or of another robot is set aside
    /// (renamed `NAME.json.corrupt`) and reported as an error; the service starts empty.
    pub fn load<T: DeserializeOwned>(
        &self,
        name: &str,
        robot_id: &str,
    ) -> Result<Option<T>, String> {
        let path = self.path(name);
        let bytes = match std::fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: cannot read: {e}", path.display())),
        };
        let parsed = serde_json::from_slice::<Envelope<T>>(&bytes)
            .map_err(|e| e.to_string())
            .and_then(|env| {
                if env.version != VERSION {
                    Err(format!(
                        "layout version {} (expected {VERSION})",
                        env.version
                    ))
                } else if env.robot_id != robot_id {
                    Err(format!(
                        "state of robot {:?}, not {robot_id:?}",
                        env.robot_id
                    ))
                } else {
                    Ok(env.value)
                }
            });
        parsed.map_err(|reason| {
            let aside = path.with_extension("json.corrupt");
            let moved = std::fs::rename(&path, &aside).map_or_else(
                |e| format!(" (could not set it aside: {e})"),
                |()| format!(" (set aside as {})", aside.display()),
            );
            format!("{}: {reason}{moved}", path.display())
        })
    }
}

/// Saves one state file in the background, newest value first: a service hands it a value
/// and goes on (no disk wait in its loop); values that come faster than the disk takes them are
/// coalesced, so at most one write is waiting, and the order of what lands is the order given.
#[derive(Debug)]
pub struct Saver {
    slot: std::sync::Arc<Slot>,
    task: tokio::task::JoinHandle<()>,
}

#[derive(Debug, Default)]
struct Slot {
    latest: std::sync::Mutex<Option<Vec<u8>>>,
    closed: std::sync::atomic::AtomicBool,
    notify: tokio::sync::Notify,
}

impl Saver {
    /// Starts the writer of `name` in `state` (needs a tokio runtime).
    #[must_use]
    pub fn spawn(state: &StateDir, name: &str) -> Self {
        let slot = std::sync::Arc::new(Slot::default());
        let path = state.path(name);
        let task = tokio::spawn({
            let slot = std::sync::Arc::clone(&slot);
            async move {
                loop {
                    let next = slot.latest.lock().map_or(None, |mut l| l.take());
                    match next {
                        Some(bytes) => {
                            let target = path.clone();
                            let written = tokio::task::spawn_blocking(move || {
                                write_atomically(&target, &bytes)
                            })
                            .await;
                            match written {
                                Ok(Ok(())) => {}
                                Ok(Err(e)) => {
                                    tracing::warn!(file = %path.display(), error = %e, "state not saved");
                                }
                                Err(e) => {
                                    tracing::warn!(file = %path.display(), error = %e, "state writer failed");
                                }
                            }
                        }
                        None if slot.closed.load(std::sync::atomic::Ordering::Acquire) => break,
                        None => slot.notify.notified().await,
                    }
                }
            }
        });
        Self { slot, task }
    }

    /// Queues `value` (`None`: nothing current) for `robot_id`; replaces a queued older value.
    pub fn save<T: Serialize>(&self, robot_id: &str, value: Option<&T>) {
        let envelope = Envelope {
            version: VERSION,
            robot_id: robot_id.to_owned(),
            value,
        };
        match serde_json::to_vec_pretty(&envelope) {
            Ok(bytes) => {
                if let Ok(mut latest) = self.slot.latest.lock() {
                    *latest = Some(bytes);
                }
                self.slot.notify.notify_one();
            }
            Err(e) => tracing::warn!(error = %e, "state not encoded"),
        }
    }

    /// Writes what is queued and stops.
    pub async fn close(self) {
        self.slot
            .closed
            .store(true, std::sync::atomic::Ordering::Release);
        self.slot.notify.notify_one();
        let _ = self.task.await;
    }
}

/// Writes `bytes` to `path` so that a crash leaves the old or the new content.
fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or_else(|| Path::new("."));
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    // The rename itself reaches the disk with the directory.
    std::fs::File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saves_loads_and_sets_aside_what_it_cannot_read() {
        let tmp = tempfile::tempdir().unwrap();
        let state = StateDir::open(tmp.path().join("edge")).unwrap();
        assert_eq!(state.load::<Vec<u32>>("goal", "spot1").unwrap(), None);
        state.save("goal", "spot1", Some(&vec![1_u32, 2])).unwrap();
        assert_eq!(
            state.load::<Vec<u32>>("goal", "spot1").unwrap(),
            Some(vec![1, 2])
        );
        // Nothing current is a value too (the goal was reached).
        state.save::<Vec<u32>>("goal", "spot1", None).unwrap();
        assert_eq!(state.load::<Vec<u32>>("goal", "spot1").unwrap(), None);
        // No temporary file is left behind.
        let names: Vec<_> = std::fs::read_dir(tmp.path().join("edge"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names, ["goal.json"]);

        // Another robot's state is not taken.
        state.save("goal", "spot2", Some(&vec![3_u32])).unwrap();
        let err = state.load::<Vec<u32>>("goal", "spot1").unwrap_err();
        assert!(err.contains("spot2"), "{err}");
        // Garbage is set aside, not lost and not overwritten.
        std::fs::write(state.path("fires"), b"{not json").unwrap();
        let err = state.load::<Vec<u32>>("fires", "spot1").unwrap_err();
        assert!(err.contains("set aside"), "{err}");
        assert_eq!(
            std::fs::read(tmp.path().join("edge/fires.json.corrupt")).unwrap(),
            b"{not json"
        );
        assert_eq!(state.load::<Vec<u32>>("fires", "spot1").unwrap(), None);
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_saver_writes_the_newest_value_last() {
        let tmp = tempfile::tempdir().unwrap();
        let state = StateDir::open(tmp.path()).unwrap();
        let saver = Saver::spawn(&state, "fires");
        for i in 0..200_u32 {
            saver.save("spot1", Some(&i));
        }
        tokio::time::timeout(std::time::Duration::from_secs(10), saver.close())
            .await
            .unwrap();
        assert_eq!(state.load::<u32>("fires", "spot1").unwrap(), Some(199));
    }

    #[test]
    fn a_directory_that_cannot_be_made_is_an_error() {
        let tmp = tempfile::tempdir().unwrap();
        let file = tmp.path().join("file");
        std::fs::write(&file, b"").unwrap();
        let err = StateDir::open(file.join("sub")).unwrap_err();
        assert!(err.contains("cannot create"), "{err}");
    }
}
