//! `unibidex status`: the state of a running `sim` or `teleop` session with `--view`, read from
//! its view server's `GET /status.json`: latency per stage, tick lateness, limiter
//! interventions, engaged and watchdog state, recording state and cameras.
//!
//! The numbers leave the control thread as one small value per tick through a bounded queue
//! (see `unibidex_view::status`); asking for them costs the control loop nothing.

use anyhow::{Context, bail};
use clap::Args;
use serde_json::Value;
use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// Arguments of `unibidex status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// Host of the session's live view (a `sim`/`teleop` started with `--view`).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Port of the session's live view (`--view-port`).
    #[arg(long, default_value_t = 8090)]
    pub port: u16,
    /// Print the status as one JSON object (as the server sends it).
    #[arg(long)]
    pub json: bool,
    /// Give up after this long, s.
    #[arg(long, default_value_t = 3.0, value_parser = super::common::parse_duration)]
    pub timeout: f64,
}

/// One HTTP/1.1 GET of `path`; the body of a 200 answer.
fn http_get(host: &str, port: u16, path: &str, timeout: Duration) -> anyhow::Result<String> {
    let addr = (host, port)
        .to_socket_addrs()
        .with_context(|| format!("resolving {host}"))?
        .next()
        .with_context(|| format!("{host} has no address"))?;
    let mut s = TcpStream::connect_timeout(&addr, timeout).with_context(|| {
        format!(
            "no session's view at {addr} (start `unibidex sim` or `teleop` with --view, and give \
             its --view-port)"
        )
    })?;
    s.set_read_timeout(Some(timeout))?;
    s.set_write_timeout(Some(timeout))?;
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nAccept: application/json\r\nConnection: close\r\n\r\n"
    )?;
    let mut raw = Vec::new();
    s.take(16 << 20)
        .read_to_end(&mut raw)
        .with_context(|| format!("reading the answer of {addr}"))?;
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .context("the answer has no end of headers")?;
    let head = String::from_utf8_lossy(&raw[..split]);
    let code = head
        .lines()
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|c| c.parse::<u16>().ok())
        .context("the answer is not HTTP")?;
    let body = String::from_utf8_lossy(&raw[split + 4..]).into_owned();
    if head.lines().any(|l| {
        l.to_ascii_lowercase()
            .starts_with("transfer-encoding: chunked")
    }) {
        bail!("{addr} answered in chunks, which this client does not read");
    }
    match code {
        200 => Ok(body),
        404 => bail!(
            "{addr} has no {path}: it is not a running session's view (a recording's view has \
             no status)"
        ),
        c => bail!("{addr} answered {c}: {}", body.trim()),
    }
}

/// Fetches the status of the session at `host:port`.
pub fn fetch(host: &str, port: u16, timeout: Duration) -> anyhow::Result<Value> {
    let body = http_get(host, port, "/status.json", timeout)?;
    serde_json::from_str(&body).context("the status is not JSON")
}

fn us(v: &Value) -> String {
    v.as_f64()
        .map_or("–".into(), |ns| format!("{:.2}", ns / 1e3))
}

/// Prints the status as text.
pub fn print(s: &Value) {
    let sess = &s["session"];
    let t = s["t_s"]
        .as_f64()
        .map_or("–".into(), |t| format!("{t:.2} s"));
    println!(
        "session        {} · tick {} · {t} · {}{}",
        sess["title"].as_str().unwrap_or("?"),
        s["tick"].as_u64().map_or("–".into(), |t| t.to_string()),
        if sess["realtime"].as_bool() == Some(true) {
            "real time"
        } else {
            "off-line (simulated time)"
        },
        if s["ended"].as_bool() == Some(true) {
            " · ended"
        } else {
            ""
        }
    );
    let eng = |arm: &str| match s["engaged"][arm].as_bool() {
        Some(true) => "engaged",
        Some(false) => "idle",
        None => "–",
    };
    let wd = &s["watchdog"];
    println!(
        "state          left {} · right {} · watchdog {} ({} trips) · {} · {} viewers",
        eng("left"),
        eng("right"),
        if wd["holding"].as_bool() == Some(true) {
            "HOLDING"
        } else {
            "ok"
        },
        wd["trips"].as_u64().unwrap_or(0),
        if s["recording"].as_bool() == Some(true) {
            "recording"
        } else {
            "not recording"
        },
        s["viewers"].as_u64().unwrap_or(0)
    );
    println!(
        "latency        {:<17} {:>10} {:>10} {:>10} {:>10}",
        "stage", "count", "p50 µs", "p99 µs", "max µs"
    );
    // In the order of the chain; a stage that recorded nothing is left out, as in the summary,
    // or named with the follower's reason (`command_out`, `follower`).
    for name in unibidex_runtime::stages::STAGES {
        let q = &s["latency_ns"][name];
        let Some(count) = q["count"].as_u64().filter(|c| *c > 0) else {
            if let Some(why) = s["latency_ns"][format!("{name}_note")].as_str() {
                println!("               {name:<17} not measured: {why}");
            }
            continue;
        };
        println!(
            "               {:<17} {:>10} {:>10} {:>10} {:>10}",
            name,
            count,
            us(&q["p50"]),
            us(&q["p99"]),
            us(&q["max"])
        );
    }
    let l = &s["tick_lateness_ns"];
    if l["ticks"].as_u64().unwrap_or(0) > 0 {
        println!(
            "tick lateness  p50 {} µs · p99 {} µs · max {} µs ({} ticks, {} overruns)",
            us(&l["p50"]),
            us(&l["p99"]),
            us(&l["max"]),
            l["ticks"],
            s["overruns"].as_u64().unwrap_or(0)
        );
    } else {
        println!("tick lateness  – (an off-line session keeps no deadlines)");
    }
    let lim = &s["limiter"];
    if lim.is_object() {
        let arm = |arm: &str| {
            let why: Vec<String> = ["non_finite", "position", "velocity", "acceleration", "step"]
                .iter()
                .filter_map(|r| {
                    let n = lim["arms"][arm][r].as_u64().unwrap_or(0);
                    (n > 0).then(|| format!("{r} {n}"))
                })
                .collect();
            let held = lim["arms"][arm]["held"].as_u64().unwrap_or(0);
            if why.is_empty() {
                format!("{held}")
            } else {
                format!("{held} ({})", why.join(", "))
            }
        };
        println!(
            "limiter        {} commands checked · held: left {} · right {}",
            lim["checked"].as_u64().unwrap_or(0),
            arm("left"),
            arm("right")
        );
    }
    match s["cameras"].as_array() {
        Some(c) if !c.is_empty() => {
            for cam in c {
                let size = cam["size"]
                    .as_array()
                    .map_or("–".into(), |v| format!("{}×{}", v[0], v[1]));
                let age = cam["age_s"]
                    .as_f64()
                    .map_or("no frame yet".into(), |a| format!("{:.0} ms old", a * 1e3));
                let frame = cam["seq"]
                    .as_u64()
                    .map_or(String::new(), |q| format!(" · frame {q}"));
                println!(
                    "camera         {} {size}{frame} · {age} · {} frames shown",
                    cam["name"].as_str().unwrap_or("?"),
                    cam["frames_shown"]
                );
            }
        }
        _ => println!("cameras        none"),
    }
    let dropped = s["dropped_ticks"].as_u64().unwrap_or(0);
    if dropped > 0 {
        println!("note           {dropped} ticks did not reach the status (its queue was full)");
    }
}

/// Runs `unibidex status`.
pub fn run(args: StatusArgs) -> anyhow::Result<()> {
    let s = fetch(
        &args.host,
        args.port,
        Duration::from_secs_f64(args.timeout.clamp(0.1, 60.0)),
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&s)?);
    } else {
        print(&s);
    }
    Ok(())
}
