//! A USB foot pedal (or any Linux input device) as an episode control: the leader-arm
//! operator's hands are on the arms, so episodes are started, stopped and discarded by foot.
//!
//! A pedal appears as an input device (`/dev/input/by-id/usb-…-event-kbd`, `/dev/input/eventN`)
//! that sends key events. [`PedalInput::start`] opens it (or any readable file or FIFO of the
//! same records, for tests and scripted input) and reads it on a thread of its own; the control
//! thread takes the resulting [`EpisodeAction`]s with [`PedalInput::try_action`], which never
//! blocks, and feeds them to the same episode state machine (the record crate's
//! `ButtonControl`) the VR buttons use.
//!
//! Default mapping (a 3-pedal switch sends `a`, `b`, `c` out of the box): left `KEY_A` =
//! discard, middle `KEY_B` = start / stop and save, right `KEY_C` = save and start the next
//! episode. Presses count on the way down; autorepeat and releases are ignored, and a second
//! press of the same pedal within [`PedalConfig::debounce_ms`] is a bounce. The device is
//! grabbed (`EVIOCGRAB`) so its key presses do not also type into the terminal.
//!
//! A device that vanishes (unplugged) is logged as an error and reopened once it is back; the
//! session and the recording go on, episodes saved before are untouched.

pub mod event;
pub mod keymap;

pub use event::{EVENT_SIZE, EventParser, InputEvent};
pub use keymap::{KeyCode, KeyMap, PressFilter};

use serde::Deserialize;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What an operator's button or pedal press asks of the episodes, before the recorder turns it into
/// an episode command (it knows whether an episode is running).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EpisodeAction {
    /// Start an episode, or stop and save the running one.
    Toggle,
    /// Throw the running episode away (nothing happens when none runs).
    Discard,
    /// Save the running episode, if any, and start the next one at once.
    Next,
}

impl EpisodeAction {
    /// The action's name as written in config files: `toggle`, `discard`, `next`.
    pub fn name(self) -> &'static str {
        match self {
            EpisodeAction::Toggle => "toggle",
            EpisodeAction::Discard => "discard",
            EpisodeAction::Next => "next",
        }
    }
}

/// The `[pedal]` table of the config file.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PedalConfig {
    /// The input device (or file, or FIFO) to read; `--pedal PATH` overrides it.
    pub path: Option<PathBuf>,
    /// Keys that start an episode or stop and save the running one (default `KEY_B`, the
    /// middle pedal).
    pub toggle: Vec<KeyCode>,
    /// Keys that throw the running episode away (default `KEY_A`, the left pedal).
    pub discard: Vec<KeyCode>,
    /// Keys that save the running episode and start the next (default `KEY_C`, the right
    /// pedal).
    pub next: Vec<KeyCode>,
    /// A second press of the same pedal within this time is a bounce, ms.
    pub debounce_ms: u64,
    /// Grab the device so its presses reach no other program (the terminal, a focused window).
    pub grab: bool,
}

impl Default for PedalConfig {
    fn default() -> Self {
        let keys = KeyMap::default();
        Self {
            path: None,
            toggle: keys.toggle,
            discard: keys.discard,
            next: keys.next,
            debounce_ms: 250,
            grab: true,
        }
    }
}

impl PedalConfig {
    /// The key mapping.
    pub fn keys(&self) -> KeyMap {
        KeyMap {
            toggle: self.toggle.clone(),
            discard: self.discard.clone(),
            next: self.next.clone(),
        }
    }
}

/// Why the pedal could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum PedalError {
    /// The path does not exist.
    #[error(
        "pedal {path}: no such device (list them with `ls -l /dev/input/by-id/`; a pedal is \
         usually the one ending in -event-kbd)"
    )]
    NotFound {
        /// The path given.
        path: PathBuf,
    },
    /// No permission to read it.
    #[error(
        "pedal {path}: permission denied (add yourself to the `input` group and log in again, or \
         add a udev rule giving your user read access)"
    )]
    PermissionDenied {
        /// The path given.
        path: PathBuf,
    },
    /// It is a directory.
    #[error("pedal {path}: is a directory, not an input device")]
    NotADevice {
        /// The path given.
        path: PathBuf,
    },
    /// Any other failure to open it or to start its reader.
    #[error("pedal {path}: {source}")]
    Io {
        /// The path given.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}

impl PedalError {
    fn from_io(path: &Path, e: std::io::Error) -> Self {
        let path = path.to_path_buf();
        match e.kind() {
            std::io::ErrorKind::NotFound => PedalError::NotFound { path },
            std::io::ErrorKind::PermissionDenied => PedalError::PermissionDenied { path },
            _ => PedalError::Io { path, source: e },
        }
    }
}

/// Counters of a pedal reader.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PedalStatus {
    /// Events read.
    pub events: u64,
    /// Actions passed on.
    pub actions: u64,
    /// Records rejected as malformed.
    pub malformed: u64,
    /// Presses ignored as bounces.
    pub bounces: u64,
    /// Times the device vanished.
    pub disconnects: u64,
    /// The reader has stopped (end of a file or FIFO, or an error it does not recover from).
    pub ended: bool,
    /// The last error, if any.
    pub last_error: Option<String>,
}

#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    events: AtomicU64,
    actions: AtomicU64,
    malformed: AtomicU64,
    bounces: AtomicU64,
    disconnects: AtomicU64,
    ended: AtomicBool,
    last_error: Mutex<Option<String>>,
}

impl Shared {
    fn set_error(&self, msg: String) {
        if let Ok(mut e) = self.last_error.lock() {
            *e = Some(msg);
        }
    }
}

/// A running pedal reader. Dropping it stops the reader (at its next event; the thread is not
/// joined, since a read from an idle device blocks).
#[derive(Debug)]
pub struct PedalInput {
    path: PathBuf,
    rx: Receiver<EpisodeAction>,
    shared: Arc<Shared>,
}

/// What kind of file the pedal path is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// A character device (an evdev node): grabbed, and reopened when it vanishes.
    Device,
    /// A FIFO: opened on the reader thread (opening blocks until a writer appears).
    Fifo,
    /// A regular file: read once to its end.
    File,
}

impl PedalInput {
    /// Opens the device at `path` and starts its reader. A missing or unreadable device is an
    /// error here, before the session starts (a FIFO is opened by the reader, since opening it
    /// waits for its writer).
    pub fn start(path: &Path, cfg: &PedalConfig) -> Result<Self, PedalError> {
        let meta = std::fs::metadata(path).map_err(|e| PedalError::from_io(path, e))?;
        let kind = file_kind(&meta);
        if meta.is_dir() {
            return Err(PedalError::NotADevice {
                path: path.to_path_buf(),
            });
        }
        let file = match kind {
            Kind::Fifo => None,
            Kind::Device | Kind::File => Some(open(path, kind, cfg.grab)?),
        };
        let (tx, rx) = channel();
        let shared = Arc::new(Shared::default());
        let reader = Reader {
            path: path.to_path_buf(),
            kind,
            grab: cfg.grab,
            filter: PressFilter::new(cfg.keys(), cfg.debounce_ms),
            tx,
            shared: shared.clone(),
        };
        std::thread::Builder::new()
            .name("unibidex-pedal".into())
            .spawn(move || reader.run(file))
            .map_err(|e| PedalError::Io {
                path: path.to_path_buf(),
                source: e,
            })?;
        tracing::info!(path = %path.display(), keys = %cfg.keys().describe(), "pedal opened");
        Ok(Self {
            path: path.to_path_buf(),
            rx,
            shared,
        })
    }

    /// The device path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The next action the pedal asked for, if any. Never blocks; allocation-free.
    pub fn try_action(&self) -> Option<EpisodeAction> {
        self.rx.try_recv().ok()
    }

    /// The reader's counters now.
    pub fn status(&self) -> PedalStatus {
        let s = &self.shared;
        PedalStatus {
            events: s.events.load(Ordering::Relaxed),
            actions: s.actions.load(Ordering::Relaxed),
            malformed: s.malformed.load(Ordering::Relaxed),
            bounces: s.bounces.load(Ordering::Relaxed),
            disconnects: s.disconnects.load(Ordering::Relaxed),
            ended: s.ended.load(Ordering::Relaxed),
            last_error: s.last_error.lock().ok().and_then(|e| e.clone()),
        }
    }
}

impl Drop for PedalInput {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
    }
}

fn file_kind(meta: &std::fs::Metadata) -> Kind {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        if t.is_char_device() {
            return Kind::Device;
        }
        if t.is_fifo() {
            return Kind::Fifo;
        }
    }
    let _ = meta;
    Kind::File
}

fn open(path: &Path, kind: Kind, grab: bool) -> Result<File, PedalError> {
    let f = File::open(path).map_err(|e| PedalError::from_io(path, e))?;
    if kind == Kind::Device && grab {
        grab_device(&f, path);
    }
    Ok(f)
}

/// `EVIOCGRAB`: the device's events go to this reader only (not to the terminal or the desktop).
#[cfg(target_os = "linux")]
fn grab_device(f: &File, path: &Path) {
    use std::os::fd::AsRawFd;
    // _IOW('E', 0x90, int) with the generic ioctl encoding (x86, ARM, RISC-V).
    const EVIOCGRAB: u64 = (1 << 30) | (4 << 16) | ((b'E' as u64) << 8) | 0x90;
    // SAFETY: EVIOCGRAB takes an int by value; the descriptor is open for the call's duration.
    let r = unsafe { libc::ioctl(f.as_raw_fd(), EVIOCGRAB as _, 1 as libc::c_int) };
    if r != 0 {
        tracing::warn!(
            path = %path.display(),
            error = %std::io::Error::last_os_error(),
            "could not grab the pedal: its presses also reach other programs"
        );
    }
}

#[cfg(not(target_os = "linux"))]
fn grab_device(_f: &File, _path: &Path) {}

struct Reader {
    path: PathBuf,
    kind: Kind,
    grab: bool,
    filter: PressFilter,
    tx: Sender<EpisodeAction>,
    shared: Arc<Shared>,
}

/// How long to wait between attempts to reopen a vanished device.
const REOPEN_EVERY: Duration = Duration::from_secs(1);

impl Reader {
    fn run(mut self, file: Option<File>) {
        let mut file = match file {
            Some(f) => f,
            None => match open(&self.path, self.kind, self.grab) {
                Ok(f) => f,
                Err(e) => {
                    tracing::error!("{e}; episodes are controlled from the other inputs only");
                    self.shared.set_error(e.to_string());
                    self.shared.ended.store(true, Ordering::Relaxed);
                    return;
                }
            },
        };
        loop {
            match self.read_until_error(&mut file) {
                End::Stopped => break,
                End::Eof => {
                    tracing::info!(path = %self.path.display(), "pedal input ended");
                    break;
                }
                End::Error(e) => {
                    self.shared.disconnects.fetch_add(1, Ordering::Relaxed);
                    let msg = format!(
                        "pedal {}: the device stopped ({e}); recording goes on, episodes are \
                         controlled from the other inputs until it is back",
                        self.path.display()
                    );
                    tracing::error!("{msg}");
                    self.shared.set_error(msg);
                    if self.kind != Kind::Device {
                        break;
                    }
                    match self.reopen() {
                        Some(f) => {
                            tracing::info!(path = %self.path.display(), "pedal is back");
                            file = f;
                        }
                        None => break,
                    }
                }
            }
        }
        self.shared.ended.store(true, Ordering::Relaxed);
    }

    /// Retries opening the device until it is back or the input is dropped.
    fn reopen(&self) -> Option<File> {
        loop {
            std::thread::sleep(REOPEN_EVERY);
            if self.shared.stop.load(Ordering::Relaxed) {
                return None;
            }
            if let Ok(f) = open(&self.path, self.kind, self.grab) {
                return Some(f);
            }
        }
    }

    fn read_until_error(&mut self, file: &mut File) -> End {
        let mut parser = EventParser::new();
        let mut buf = [0u8; EVENT_SIZE * 64];
        let mut warned = false;
        loop {
            if self.shared.stop.load(Ordering::Relaxed) {
                return End::Stopped;
            }
            let n = match file.read(&mut buf) {
                Ok(0) => {
                    if parser.pending() > 0 {
                        tracing::warn!(
                            bytes = parser.pending(),
                            "pedal: the input ended inside a record; ignored"
                        );
                    }
                    return End::Eof;
                }
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return End::Error(e),
            };
            let (shared, filter, tx) = (&self.shared, &mut self.filter, &self.tx);
            let mut gone = false;
            parser.feed(
                &buf[..n],
                |ev| {
                    shared.events.fetch_add(1, Ordering::Relaxed);
                    if let Some(action) = filter.on_event(&ev) {
                        tracing::debug!(code = ev.code, action = action.name(), "pedal press");
                        shared.actions.fetch_add(1, Ordering::Relaxed);
                        if tx.send(action).is_err() {
                            gone = true;
                        }
                    }
                },
                |m| {
                    shared.malformed.fetch_add(1, Ordering::Relaxed);
                    if !warned {
                        warned = true;
                        tracing::warn!(
                            "pedal: skipping a malformed input event ({m}); is {} an input \
                             device?",
                            self.path.display()
                        );
                    }
                },
            );
            self.shared
                .bounces
                .store(self.filter.bounces(), Ordering::Relaxed);
            if gone {
                return End::Stopped;
            }
        }
    }
}

enum End {
    Stopped,
    Eof,
    Error(std::io::Error),
}

#[cfg(test)]
mod tests {
    use super::event::{KEY_PRESS, KEY_RELEASE};
    use super::*;
    use std::io::Write;
    use std::time::Instant;

    fn wait_for(p: &PedalInput, n: usize) -> Vec<EpisodeAction> {
        let t0 = Instant::now();
        let mut got = Vec::new();
        while got.len() < n && t0.elapsed() < Duration::from_secs(5) {
            match p.try_action() {
                Some(a) => got.push(a),
                None => std::thread::sleep(Duration::from_millis(2)),
            }
        }
        got
    }

    fn press(t_ms: i64, code: u16) -> Vec<u8> {
        [
            InputEvent::key(t_ms * 1000, code, KEY_PRESS),
            InputEvent::syn(t_ms * 1000),
            InputEvent::key(t_ms * 1000 + 80_000, code, KEY_RELEASE),
            InputEvent::syn(t_ms * 1000 + 80_000),
        ]
        .iter()
        .flat_map(|e| e.encode())
        .collect()
    }

    #[test]
    fn a_file_of_events_gives_the_mapped_actions() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("events");
        let mut bytes = Vec::new();
        bytes.extend(press(1000, 48));
        bytes.extend(press(1050, 48)); // bounce
        bytes.extend([0xffu8; EVENT_SIZE]); // malformed
        bytes.extend(press(2000, 30));
        bytes.extend(press(3000, 46));
        bytes.extend(&press(4000, 48)[..10]); // cut short
        std::fs::write(&path, &bytes).unwrap();
        let p = PedalInput::start(&path, &PedalConfig::default()).unwrap();
        let got = wait_for(&p, 3);
        use EpisodeAction::{Discard, Next, Toggle};
        assert_eq!(got, vec![Toggle, Discard, Next]);
        let t0 = Instant::now();
        while !p.status().ended && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(2));
        }
        let st = p.status();
        assert!(st.ended);
        assert_eq!((st.actions, st.malformed, st.bounces), (3, 1, 1));
        assert_eq!(st.events, 16);
    }

    #[test]
    fn the_config_table_takes_names_and_numbers_and_refuses_typos() {
        #[derive(Deserialize)]
        struct W {
            pedal: PedalConfig,
        }
        let w: W = toml::from_str(
            "[pedal]\npath = \"/dev/input/event7\"\ntoggle = [\"KEY_SPACE\", 48]\n\
             discard = [\"d\"]\ndebounce_ms = 100\n",
        )
        .unwrap();
        let k = w.pedal.keys();
        assert_eq!(k.toggle, vec![KeyCode(57), KeyCode(48)]);
        assert_eq!(k.discard, vec![KeyCode(32)]);
        assert_eq!(k.next, vec![KeyCode::KEY_C]);
        assert_eq!(w.pedal.debounce_ms, 100);
        assert!(w.pedal.grab);
        let err = toml::from_str::<W>("[pedal]\ntoggle = [\"KEY_NOPE\"]\n")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(err.contains("unknown key `KEY_NOPE`"), "{err}");
        assert!(toml::from_str::<W>("[pedal]\ntogle = [1]\n").is_err());
    }

    #[test]
    fn opening_errors_are_clear() {
        let e = PedalInput::start(Path::new("/nonexistent/pedal"), &PedalConfig::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("no such device"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let e = PedalInput::start(dir.path(), &PedalConfig::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("not an input device"), "{e}");
    }

    #[cfg(unix)]
    #[test]
    fn a_fifo_is_read_as_it_is_written_and_its_end_is_clean() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("pedal.fifo");
        let ok = std::process::Command::new("mkfifo")
            .arg(&path)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("mkfifo unavailable: skipped");
            return;
        }
        let p = PedalInput::start(&path, &PedalConfig::default()).unwrap();
        let mut w = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
        // One record written in two pieces, a moment apart.
        let b = press(100, 48);
        w.write_all(&b[..7]).unwrap();
        w.flush().unwrap();
        std::thread::sleep(Duration::from_millis(30));
        w.write_all(&b[7..]).unwrap();
        assert_eq!(wait_for(&p, 1), vec![EpisodeAction::Toggle]);
        w.write_all(&press(900, 30)).unwrap();
        assert_eq!(wait_for(&p, 1), vec![EpisodeAction::Discard]);
        drop(w);
        let t0 = Instant::now();
        while !p.status().ended && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(2));
        }
        assert!(p.status().ended);
        assert_eq!(p.try_action(), None);
    }
}
