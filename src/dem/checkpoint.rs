//! Checkpoint/restart of the complete state, contact histories included, so a restarted
//! run continues bit for bit as an uninterrupted one.

use crate::dem::simulation::Simulation;
use crate::error::{Error, Result};
use std::io::{Read, Write};
use std::path::Path;

const MAGIC: &[u8; 8] = b"SUBSOIL\x01";
/// The format written; bumped whenever the serialised layout changes (then the stored form of
/// what changed keeps a reader for each older format, see `simulation/stored.rs`).
pub const VERSION: u32 = 7;
/// The oldest format this build reads.
pub const OLDEST_READABLE: u32 = 1;

thread_local! {
    /// The format of the file being read on this thread (0: none).
    static READING: std::cell::Cell<u32> = const { std::cell::Cell::new(0) };
}

/// The format of the checkpoint being read on this thread, for the `Deserialize` impls of
/// stored forms that changed between formats; [`VERSION`] outside [`load_state`].
pub fn reading_version() -> u32 {
    match READING.get() {
        0 => VERSION,
        v => v,
    }
}

/// Sets [`READING`] for the lifetime of the guard (also when deserialising panics).
struct Reading;

impl Reading {
    fn new(version: u32) -> Self {
        READING.set(version);
        Reading
    }
}

impl Drop for Reading {
    fn drop(&mut self) {
        READING.set(0);
        REFUSAL.take();
    }
}

thread_local! {
    /// Why a stored form refused the file being read (postcard's errors drop the message).
    static REFUSAL: std::cell::RefCell<Option<String>> = const { std::cell::RefCell::new(None) };
}

/// Called by a stored form's `Deserialize` that refuses what it reads (a state this build
/// cannot continue): the reader's error then gives `reason` instead of postcard's.
pub(crate) fn refuse(reason: &str) {
    REFUSAL.set(Some(reason.to_string()));
}

/// The error of a failed read: the refusal if a stored form gave one, else postcard's.
fn unreadable(what: &str, e: postcard::Error) -> String {
    REFUSAL
        .take()
        .unwrap_or_else(|| format!("unreadable {what} ({e})"))
}

/// Writes `sim` to `path` atomically (a temporary file renamed into place, so an
/// interrupted save never leaves a truncated checkpoint behind).
pub fn save(sim: &Simulation, path: &Path) -> Result<()> {
    save_state(sim, path)
}

/// Reads a checkpoint written by [`save`].
pub fn load(path: &Path) -> Result<Simulation> {
    load_state(path)
}

/// Writes any serialisable run state (a simulation plus what a scenario has recorded).
pub fn save_state<T: serde::Serialize>(state: &T, path: &Path) -> Result<()> {
    save_state_as(state, path, VERSION)
}

/// [`save_state`] with the header of format `version` (tests of the readers of old formats).
pub(crate) fn save_state_as<T: serde::Serialize>(
    state: &T,
    path: &Path,
    version: u32,
) -> Result<()> {
    let body = postcard::to_stdvec(state).map_err(|e| Error::Corrupt {
        file: path.display().to_string(),
        message: format!("could not serialise the state: {e}"),
    })?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    f.write_all(MAGIC).map_err(|e| Error::io(&tmp, e))?;
    f.write_all(&version.to_le_bytes())
        .map_err(|e| Error::io(&tmp, e))?;
    f.write_all(&(body.len() as u64).to_le_bytes())
        .map_err(|e| Error::io(&tmp, e))?;
    f.write_all(&body).map_err(|e| Error::io(&tmp, e))?;
    f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// An opened checkpoint past its header: the file, its format version and body length.
struct Opened {
    file: std::fs::File,
    version: u32,
    len: usize,
}

/// Opens `path` and checks its header; errors are [`Error::Corrupt`] with `corrupt`'s text.
fn open_checked(path: &Path, corrupt: &dyn Fn(&str) -> Error) -> Result<Opened> {
    let mut file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let mut head = [0u8; 20];
    file.read_exact(&mut head)
        .map_err(|_| corrupt("not a subsoil checkpoint (too short)"))?;
    if &head[..8] != MAGIC {
        return Err(corrupt("not a subsoil checkpoint (bad magic)"));
    }
    let version = u32::from_le_bytes([head[8], head[9], head[10], head[11]]);
    if !(OLDEST_READABLE..=VERSION).contains(&version) {
        return Err(corrupt(&format!(
            "checkpoint format {version}, this build reads {OLDEST_READABLE} to {VERSION}"
        )));
    }
    let len =
        u64::from_le_bytes(head[12..20].try_into().map_err(|_| corrupt("bad header"))?) as usize;
    Ok(Opened { file, version, len })
}

/// Reads a state written by [`save_state`].
pub fn load_state<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let corrupt = |m: &str| Error::Corrupt {
        file: path.display().to_string(),
        message: format!("{m}; delete it to have it prepared again"),
    };
    let Opened {
        mut file,
        version,
        len,
    } = open_checked(path, &corrupt)?;
    let mut body = Vec::with_capacity(len);
    file.read_to_end(&mut body)
        .map_err(|e| Error::io(path, e))?;
    if body.len() != len {
        return Err(corrupt(&format!(
            "truncated: {} of {len} bytes",
            body.len()
        )));
    }
    let _reading = Reading::new(version);
    postcard::from_bytes(&body).map_err(|e| corrupt(&unreadable("state", e)))
}

/// Decodes only the leading fields of a checkpoint: `T` is a struct of the saved value's first
/// fields, in order (postcard reads a prefix and ignores the rest). Reads at most `max_bytes`
/// of the body, so that a large state need not be read to learn what it is.
pub fn load_head<T: serde::de::DeserializeOwned>(path: &Path, max_bytes: usize) -> Result<T> {
    let corrupt = |m: &str| Error::Corrupt {
        file: path.display().to_string(),
        message: m.to_string(),
    };
    let Opened { file, version, .. } = open_checked(path, &corrupt)?;
    let mut body = Vec::new();
    file.take(max_bytes as u64)
        .read_to_end(&mut body)
        .map_err(|e| Error::io(path, e))?;
    let _reading = Reading::new(version);
    postcard::take_from_bytes(&body)
        .map(|(v, _)| v)
        .map_err(|e| corrupt(&unreadable("head", e)))
}
