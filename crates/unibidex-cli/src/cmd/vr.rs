//! `unibidex vr`: the stand-alone WebXR server and its tools.

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use unibidex_core::Arm;
use unibidex_webxr::{Transport, VrConfig, VrServer, VrStats};

/// VR subcommands.
#[derive(Debug, Subcommand)]
pub enum VrCmd {
    /// Serve the VR page and print the received poses and link statistics.
    Serve(ServeArgs),
    /// Send a vibration to a controller of the page paired with a running server.
    Buzz(BuzzArgs),
    /// Hand over control: disconnect the operator in control and print a new pairing URL.
    Takeover(ControlArgs),
    /// Print a running server's link statistics as JSON.
    Status(ControlArgs),
}

/// A controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Hand {
    /// Left controller.
    Left,
    /// Right controller.
    Right,
}

impl From<Hand> for Arm {
    fn from(h: Hand) -> Arm {
        match h {
            Hand::Left => Arm::Left,
            Hand::Right => Arm::Right,
        }
    }
}

/// Server options shared by every command that serves the VR page.
#[derive(Debug, Clone, Args)]
pub struct ServerOpts {
    /// Serve plain HTTP on localhost (USB-tethered headset with `adb reverse`) instead of HTTPS.
    #[arg(long)]
    pub http: bool,
    /// Port of the page server (0 = any free port).
    #[arg(long, default_value_t = 8443)]
    pub port: u16,
    /// Address to listen on (default: all interfaces for HTTPS, 127.0.0.1 for HTTP).
    #[arg(long)]
    pub bind: Option<IpAddr>,
    /// Port of the local control endpoint on 127.0.0.1 (0 = any free port).
    #[arg(long, default_value_t = 8444)]
    pub control_port: u16,
    /// Disable the local control endpoint.
    #[arg(long)]
    pub no_control: bool,
    /// Directory for the self-signed certificate (default: ~/.config/unibidex).
    #[arg(long)]
    pub config_dir: Option<PathBuf>,
    /// Use this pairing token instead of a random one (at least 8 letters or digits).
    #[arg(long)]
    pub token: Option<String>,
    /// Accept controller poses the browser marks as emulated (`emulatedPosition`) instead of
    /// treating them as tracking loss (for runtimes that mark every controller pose so, such as
    /// the IWER emulator).
    #[arg(long)]
    pub accept_emulated_position: bool,
}

impl ServerOpts {
    /// The server configuration these options describe.
    pub fn config(&self) -> VrConfig {
        VrConfig {
            transport: if self.http {
                Transport::Http
            } else {
                Transport::Https
            },
            bind: self.bind,
            port: self.port,
            control_port: (!self.no_control).then_some(self.control_port),
            config_dir: self.config_dir.clone(),
            token: self.token.clone(),
            controls: unibidex_webxr::Controls {
                emulated_position_is_lost: !self.accept_emulated_position,
                ..unibidex_webxr::Controls::default()
            },
            ..VrConfig::default()
        }
    }
}

/// Arguments of `unibidex vr serve`.
#[derive(Debug, Args)]
pub struct ServeArgs {
    #[command(flatten)]
    pub server: ServerOpts,
    /// Print one JSON object per line (a `listening` event, then `stats` every second).
    #[arg(long)]
    pub json: bool,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Statistics period, seconds.
    #[arg(long, default_value_t = 1.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::open_closed(0.0, 3600.0).unit("s")))]
    pub every: f64,
}

/// Arguments of commands that talk to a running server.
#[derive(Debug, Args)]
pub struct ControlArgs {
    /// Port of the server's control endpoint on 127.0.0.1.
    #[arg(long, default_value_t = 8444)]
    pub control_port: u16,
}

/// Arguments of `unibidex vr buzz`.
#[derive(Debug, Args)]
pub struct BuzzArgs {
    /// Which controller.
    #[arg(long, value_enum, default_value_t = Hand::Right)]
    pub hand: Hand,
    /// Intensity, 0..1.
    #[arg(long, default_value_t = 0.8, value_parser = super::settings::f32_in(unibidex_core::setting::Range::closed(0.0, 1.0)))]
    pub intensity: f32,
    /// Duration, ms.
    #[arg(long, default_value_t = 200, value_parser = super::settings::int_in::<u32>(1, 10_000, "ms"))]
    pub ms: u32,
    #[command(flatten)]
    pub control: ControlArgs,
}

/// Runs a VR subcommand.
pub fn run(cmd: VrCmd) -> anyhow::Result<()> {
    match cmd {
        VrCmd::Serve(a) => serve(a),
        VrCmd::Buzz(a) => buzz(a),
        VrCmd::Takeover(a) => {
            let r = unibidex_webxr::control::takeover_remote(control_addr(a.control_port))?;
            println!("control handed over; the new operator opens:");
            for u in &r.urls {
                println!("  {u}");
            }
            if let Some(q) = r
                .urls
                .first()
                .and_then(|u| unibidex_webxr::qr::terminal_qr(u))
            {
                println!("{q}");
            }
            Ok(())
        }
        VrCmd::Status(a) => {
            let s = unibidex_webxr::control::status_remote(control_addr(a.control_port))?;
            println!("{}", serde_json::to_string_pretty(&s)?);
            Ok(())
        }
    }
}

fn control_addr(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

fn buzz(a: BuzzArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.intensity.is_finite() && (0.0..=1.0).contains(&a.intensity),
        "--intensity must be within 0..1"
    );
    let r = unibidex_webxr::control::buzz_remote(
        control_addr(a.control.control_port),
        a.hand.into(),
        a.intensity,
        a.ms,
    )?;
    println!("{}", serde_json::to_string(&r)?);
    anyhow::ensure!(r.connected, "no paired page is connected");
    anyhow::ensure!(
        r.acked,
        "the page did not acknowledge the vibration within 2 s"
    );
    anyhow::ensure!(
        r.played,
        "the {} controller has no haptic actuator",
        Arm::from(a.hand).name()
    );
    Ok(())
}

/// Prints the pairing URLs and QR code (to stderr in JSON mode, so stdout stays JSON lines).
pub fn print_pairing(server: &VrServer, to_stderr: bool) {
    let urls = server.pairing_urls();
    let mut out = String::new();
    out.push_str("Open this on the headset (one operator; the link works once):\n");
    for u in &urls {
        out.push_str(&format!("  {u}\n"));
    }
    if let Some(q) = urls
        .first()
        .and_then(|u| unibidex_webxr::qr::terminal_qr(u))
    {
        out.push_str(&q);
        out.push('\n');
    }
    if let Some(c) = server.certificate() {
        out.push_str(&format!(
            "HTTPS certificate: {} (self-signed; accept it once in the headset browser)\n",
            c.cert.display()
        ));
    }
    if let Some(c) = server.control_addr() {
        out.push_str(&format!(
            "control endpoint: http://{c} (vr buzz / takeover / status)\n"
        ));
    }
    if to_stderr {
        eprint!("{out}");
    } else {
        print!("{out}");
    }
}

fn hand_line(name: &str, h: &unibidex_webxr::stats::HandStats) -> String {
    if h.tracked {
        format!(
            "{name} ({:+.3} {:+.3} {:+.3}){}{}",
            h.pos[0],
            h.pos[1],
            h.pos[2],
            if h.engaged { " engaged" } else { "" },
            if h.gripper > 0.0 {
                format!(" grip {:.2}", h.gripper)
            } else {
                String::new()
            }
        )
    } else {
        format!("{name} lost")
    }
}

fn human_line(s: &VrStats) -> String {
    if !s.connected {
        return format!(
            "waiting for the operator's page (refused {}, frames {})",
            s.refused, s.frames
        );
    }
    format!(
        "{} {:.1} Hz | age {:.1} ms (p95 {:.1}) | jitter {:.2} ms | {} | {} | dropped {}/{}/{} | {}",
        s.mode,
        s.rate_hz,
        s.age_ms.mean,
        s.age_ms.p95,
        s.interval_ms.std,
        hand_line("L", &s.left),
        hand_line("R", &s.right),
        s.dropped.malformed,
        s.dropped.oversized,
        s.dropped.out_of_order,
        s.quality()
    )
}

fn serve(a: ServeArgs) -> anyhow::Result<()> {
    let cfg = a.server.config();
    let (server, _input, _haptics) = VrServer::start(&cfg).context("starting the VR server")?;
    if a.json {
        let ev = serde_json::json!({
            "event": "listening",
            "addr": server.local_addr().to_string(),
            "control": server.control_addr().map(|c| c.to_string()),
            "token": server.token(),
            "urls": server.pairing_urls(),
            "certificate": server.certificate().map(|c| c.cert.display().to_string()),
        });
        println!("{ev}");
    }
    print_pairing(&server, a.json);
    let start = Instant::now();
    let every = Duration::from_secs_f64(a.every.clamp(0.05, 3600.0));
    let mut next = start + every;
    loop {
        let now = Instant::now();
        if let Some(d) = a.duration
            && now.duration_since(start).as_secs_f64() >= d
        {
            break;
        }
        if unibidex_runtime::stop::stop_requested() {
            // A last statistics line, then the server closes its connections.
            let s = server.stats();
            if a.json {
                let mut v = serde_json::to_value(&s)?;
                if let Some(o) = v.as_object_mut() {
                    o.insert("event".into(), "stopped".into());
                    o.insert("t_s".into(), start.elapsed().as_secs_f64().into());
                }
                println!("{v}");
            } else {
                println!("{}", human_line(&s));
                eprintln!(
                    "vr serve: stopped by {} after {:.1} s",
                    unibidex_runtime::stop::stop_signal()
                        .map_or("a stop request", unibidex_runtime::stop::signal_name),
                    start.elapsed().as_secs_f64()
                );
            }
            break;
        }
        if now < next {
            std::thread::sleep((next - now).min(Duration::from_millis(50)));
            continue;
        }
        next += every;
        let s = server.stats();
        if a.json {
            let mut v = serde_json::to_value(&s)?;
            if let Some(o) = v.as_object_mut() {
                o.insert("event".into(), "stats".into());
                o.insert("t_s".into(), start.elapsed().as_secs_f64().into());
                o.insert("quality".into(), s.quality().into());
                o.insert("token".into(), server.token().into());
            }
            println!("{v}");
        } else {
            println!("{}", human_line(&s));
        }
    }
    server.shutdown();
    Ok(())
}
