//! Real-time scheduling of the control thread: where the process may, a real-time session's
//! control thread runs in the `SCHED_FIFO` class, so camera renderers, video encoders and other
//! work on the same cores cannot delay its ticks; where it may not, it says so once and runs in the
//! normal class.

/// The `SCHED_FIFO` priority the control thread asks for (1–99; the default of `chrt -f`).
pub const CONTROL_PRIORITY: i32 = 50;

/// What [`raise_control_thread`] achieved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheduling {
    /// The calling thread now runs in `SCHED_FIFO` at this priority.
    Fifo(i32),
    /// The process may not use a real-time class (no `CAP_SYS_NICE`, or an `RLIMIT_RTPRIO` of 0):
    /// the thread stays in the normal class.
    Normal,
}

/// Puts the calling thread (only it: threads it starts later inherit the class, threads started
/// before keep theirs) in `SCHED_FIFO` at `priority`, or leaves it as it is and says why once.
/// Set `UNIBIDEX_NO_RT=1` to keep the normal class.
pub fn raise_control_thread(priority: i32) -> Scheduling {
    if std::env::var_os("UNIBIDEX_NO_RT").is_some() {
        return Scheduling::Normal;
    }
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: `sched_setscheduler` with pid 0 changes only the calling thread's policy; `param`
    // is a valid, initialised struct that outlives the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        tracing::info!(priority, "control thread runs in SCHED_FIFO");
        Scheduling::Fifo(param.sched_priority)
    } else {
        let e = std::io::Error::last_os_error();
        tracing::warn!(
            "control thread stays in the normal scheduling class ({e}): ticks may be late while \
             other work (cameras, encoders) loads the cores; run as root, with CAP_SYS_NICE or an \
             RLIMIT_RTPRIO for real-time scheduling"
        );
        Scheduling::Normal
    }
}

/// Returns the calling thread to the normal class (after a real-time session).
pub fn lower_control_thread() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: as in `raise_control_thread`; SCHED_OTHER takes priority 0.
    let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}

/// The `[loop]` table of the config: how a real-time session's control thread runs.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopSettings {
    /// `SCHED_FIFO` priority of the control thread, 1–99.
    pub priority: i32,
    /// Whether the control thread of a real-time session gets a CPU of its own: every other
    /// thread of the process (cameras, encoders, recorder, servers) and every encoder it starts
    /// then keeps off that CPU. See [`CpuChoice`]; [`CpuChoice::Auto`] by default.
    pub cpu: CpuChoice,
    /// Lock the process's memory (`mlockall`), so no page of it is paged out or faulted in
    /// while the session runs. Only where the memory-lock limit is unlimited (root, or
    /// `ulimit -l unlimited`); otherwise it says so and runs unlocked.
    pub lock_memory: bool,
    /// When a tick runs: on the fixed schedule (the default), or also as soon as a new input
    /// sample arrives (see [`Phase`]).
    pub phase: Phase,
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self {
            priority: CONTROL_PRIORITY,
            cpu: CpuChoice::Auto,
            lock_memory: false,
            phase: Phase::Fixed,
        }
    }
}

/// `[loop] cpu`: which CPU, if any, a real-time session's control thread has to itself.
///
/// In the config: a CPU number (`cpu = 1`), `"auto"` or `"none"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CpuChoice {
    /// The highest-numbered CPU the process may use, for real-time sessions only, where the
    /// process may use at least three (the default), so that at least two are left for the
    /// rest. On two CPUs the control thread is not pinned: three 640×480 cameras need about 0.9
    /// of a core and do not keep up on one. Off-line sessions keep every CPU.
    #[default]
    Auto,
    /// No pinning: the control thread shares the CPUs with everything else.
    None,
    /// This CPU (0-based), also refused where it is not one the process may use or is the only
    /// one.
    Cpu(usize),
}

impl<'de> serde::Deserialize<'de> for CpuChoice {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(serde::Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Index(usize),
            Word(String),
        }
        match Raw::deserialize(d).map_err(|_| {
            serde::de::Error::custom("expected a CPU number (0, 1, …), \"auto\" or \"none\"")
        })? {
            Raw::Index(i) => Ok(Self::Cpu(i)),
            Raw::Word(w) => match w.as_str() {
                "auto" => Ok(Self::Auto),
                "none" => Ok(Self::None),
                other => Err(serde::de::Error::custom(format!(
                    "unknown value \"{other}\": expected a CPU number (0, 1, …), \"auto\" or \"none\""
                ))),
            },
        }
    }
}

impl std::fmt::Display for CpuChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Auto => f.write_str("auto"),
            Self::None => f.write_str("none"),
            Self::Cpu(c) => write!(f, "{c}"),
        }
    }
}

/// When a real-time tick runs (`[loop] phase`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Phase {
    /// Every tick at its deadline, one period after the last: a regular command stream; a new
    /// sample waits up to a period for the tick that uses it.
    #[default]
    Fixed,
    /// After a tick without a new sample (an input slower than the loop, such as a 90 Hz VR
    /// page), the next tick runs as soon as a new sample arrives, once at least half a period
    /// has passed since the last tick, and the schedule restarts from it (the next tick a period
    /// later). A sample then waits about 0.1 ms instead of up to a period; the commands'
    /// intervals vary between half a period and a period (the step still assumes one period).
    /// An input as fast as the loop (leader arms) keeps the fixed schedule. The wait checks the
    /// input every 100 µs, which costs wake-ups. Only inputs that say when a sample arrives
    /// (VR, leader arms) move the tick.
    OnSample,
}

impl Phase {
    /// The name in the config (`fixed`, `on-sample`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::OnSample => "on-sample",
        }
    }
}

/// The `[loop] phase` in force (set by [`apply_loop_settings`] or [`set_phase`]).
static PHASE: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// Sets the phase of the sessions run after this call.
pub fn set_phase(p: Phase) {
    PHASE.store(p as u8, std::sync::atomic::Ordering::Relaxed);
}

/// The phase of real-time sessions ([`Phase::Fixed`] unless `[loop]` or [`set_phase`] says
/// otherwise).
pub fn configured_phase() -> Phase {
    match PHASE.load(std::sync::atomic::Ordering::Relaxed) {
        1 => Phase::OnSample,
        _ => Phase::Fixed,
    }
}

/// Why `[loop]` settings cannot be applied.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[non_exhaustive]
pub enum LoopSettingsError {
    /// The priority is outside 1–99.
    #[error("loop.priority = {0} is out of range: must be a whole number within [1, 99]")]
    Priority(i32),
    /// The CPU is not one this process may run on, or it is the only one.
    #[error(
        "loop.cpu = {cpu}: this process may run on CPUs {allowed:?}; pinning needs one of them and another left for everything else"
    )]
    Cpu {
        /// The CPU asked for.
        cpu: usize,
        /// The CPUs the process may use.
        allowed: Vec<usize>,
    },
}

/// The CPU the control thread is pinned to (`usize::MAX`: none).
static CONTROL_CPU: std::sync::atomic::AtomicUsize =
    std::sync::atomic::AtomicUsize::new(usize::MAX);
/// Whether the control thread locks memory when it is raised.
static LOCK_MEMORY: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
/// The priority the control thread asks for.
static PRIORITY: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(CONTROL_PRIORITY);

/// The CPUs the calling thread may run on.
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the call writes at most its size.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let rc =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if rc != 0 {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: `i` is below CPU_SETSIZE.
        .filter(|&i| unsafe { libc::CPU_ISSET(i, &set) })
        .collect()
}

/// Sets the calling thread's CPUs.
fn set_cpus(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: as in `allowed_cpus`; every index is below CPU_SETSIZE (they come from it).
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Checks `[loop]` and applies it to the process. Call it on the thread that later runs the
/// session, before any other thread (camera, encoder, recorder, server) is started, and say
/// whether the session runs in real time: with a CPU for the control thread (a number, or
/// `auto` in a real-time session on a process that may use two CPUs or more), this thread and
/// every thread and process started from it afterwards leave that CPU to the control thread,
/// which takes it when the session starts. An off-line session under `auto` keeps every CPU.
pub fn apply_loop_settings(s: &LoopSettings, realtime: bool) -> Result<(), LoopSettingsError> {
    use std::sync::atomic::Ordering;
    if !(1..=99).contains(&s.priority) {
        return Err(LoopSettingsError::Priority(s.priority));
    }
    PRIORITY.store(s.priority, Ordering::Relaxed);
    set_phase(s.phase);
    LOCK_MEMORY.store(s.lock_memory, Ordering::Relaxed);
    CONTROL_CPU.store(usize::MAX, Ordering::Relaxed);
    let allowed = allowed_cpus();
    let cpu = match s.cpu {
        CpuChoice::None => return Ok(()),
        CpuChoice::Cpu(cpu) => {
            if !allowed.contains(&cpu) || allowed.len() < 2 {
                return Err(LoopSettingsError::Cpu { cpu, allowed });
            }
            cpu
        }
        CpuChoice::Auto => match auto_cpu(&allowed, realtime) {
            Some(cpu) => cpu,
            None => {
                if realtime {
                    tracing::info!(
                        "loop.cpu = auto: this process may use CPUs {allowed:?}, fewer than {AUTO_PIN_MIN_CPUS}: the control thread shares them (loop.cpu = N pins it anyway)"
                    );
                }
                return Ok(());
            }
        },
    };
    let others: Vec<usize> = allowed.iter().copied().filter(|&c| c != cpu).collect();
    if let Err(e) = set_cpus(&others) {
        tracing::warn!("cannot keep other threads off CPU {cpu} ({e}): not pinned");
        return Ok(());
    }
    CONTROL_CPU.store(cpu, Ordering::Relaxed);
    tracing::info!(cpu, "the control thread gets CPU {cpu} to itself");
    Ok(())
}

/// The fewest CPUs on which `auto` pins the control thread: one for it, the others for cameras,
/// encoders, servers and drivers.
pub const AUTO_PIN_MIN_CPUS: usize = 3;

/// The CPU `auto` picks: the highest-numbered of `allowed` (CPU 0 usually takes the most
/// interrupts), for a real-time session with at least [`AUTO_PIN_MIN_CPUS`]; none otherwise.
fn auto_cpu(allowed: &[usize], realtime: bool) -> Option<usize> {
    if !realtime || allowed.len() < AUTO_PIN_MIN_CPUS {
        return None;
    }
    allowed.iter().copied().max()
}

/// The CPU the control thread will take when a real-time session starts (after
/// [`apply_loop_settings`]), if any.
pub fn control_cpu() -> Option<usize> {
    let c = CONTROL_CPU.load(std::sync::atomic::Ordering::Relaxed);
    (c != usize::MAX).then_some(c)
}

/// The priority `[loop]` asks for ([`CONTROL_PRIORITY`] by default).
pub fn configured_priority() -> i32 {
    PRIORITY.load(std::sync::atomic::Ordering::Relaxed)
}

/// Pins the calling (control) thread to the `[loop]` CPU and locks memory if asked; says once
/// what could not be done. Returns the CPU pinned to.
pub fn prepare_control_thread() -> Option<usize> {
    use std::sync::atomic::Ordering;
    if LOCK_MEMORY.load(Ordering::Relaxed) {
        lock_memory();
    }
    let cpu = CONTROL_CPU.load(Ordering::Relaxed);
    if cpu == usize::MAX {
        return None;
    }
    match set_cpus(&[cpu]) {
        Ok(()) => Some(cpu),
        Err(e) => {
            tracing::warn!("control thread not pinned to CPU {cpu}: {e}");
            None
        }
    }
}

/// `mlockall` of present and future memory, where the limit allows all of it.
fn lock_memory() {
    // SAFETY: getrlimit writes into a valid struct; mlockall takes flags only.
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    let unlimited = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0
        && lim.rlim_cur == libc::RLIM_INFINITY;
    if !unlimited {
        // A limited lock would make later allocations fail once the limit is reached.
        tracing::warn!(
            "loop.lock_memory: the memory-lock limit is not unlimited (ulimit -l): memory stays unlocked"
        );
        return;
    }
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        let e = std::io::Error::last_os_error();
        tracing::warn!("loop.lock_memory: mlockall failed ({e}): memory stays unlocked");
    } else {
        tracing::info!("process memory locked");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loop_phase_is_read_from_the_config_and_fixed_by_default() {
        let s: LoopSettings = serde_json::from_str(r#"{"phase": "on-sample"}"#).expect("parse");
        assert_eq!(s.phase, Phase::OnSample);
        let d: LoopSettings = serde_json::from_str("{}").expect("parse");
        assert_eq!(d.phase, Phase::Fixed);
        assert!(serde_json::from_str::<LoopSettings>(r#"{"phase": "early"}"#).is_err());
        set_phase(Phase::OnSample);
        assert_eq!(configured_phase(), Phase::OnSample);
        set_phase(Phase::Fixed);
        assert_eq!(configured_phase(), Phase::Fixed);
    }

    #[test]
    fn the_control_cpu_is_read_as_a_number_auto_or_none_and_auto_by_default() {
        let parse = |v: &str| serde_json::from_str::<LoopSettings>(&format!(r#"{{"cpu": {v}}}"#));
        assert_eq!(parse("1").expect("number").cpu, CpuChoice::Cpu(1));
        assert_eq!(parse(r#""auto""#).expect("auto").cpu, CpuChoice::Auto);
        assert_eq!(parse(r#""none""#).expect("none").cpu, CpuChoice::None);
        let e = parse(r#""fast""#).expect_err("unknown word").to_string();
        assert!(e.contains("auto") && e.contains("none"), "{e}");
        assert!(parse("-1").is_err());
        assert!(parse("1.5").is_err());
        let d: LoopSettings = serde_json::from_str("{}").expect("parse");
        assert_eq!(d.cpu, CpuChoice::Auto);
    }

    #[test]
    fn auto_takes_the_highest_cpu_of_a_real_time_session_with_three_or_more() {
        assert_eq!(auto_cpu(&[0, 1, 2], true), Some(2));
        assert_eq!(auto_cpu(&[0, 2, 5], true), Some(5));
        assert_eq!(
            auto_cpu(&[0, 1, 2, 3], false),
            None,
            "off-line sessions keep every CPU"
        );
        assert_eq!(auto_cpu(&[0, 1], true), None, "two CPUs are shared");
        assert_eq!(auto_cpu(&[3], true), None, "one CPU is left to everything");
        assert_eq!(auto_cpu(&[], true), None);
    }
}
