//! `unibidex eval --operator vr` with a scripted WebSocket VR client: the suite's simulated
//! person plays the headset's page (pose frames over `/ws`, paired by the token), seeing the
//! simulated arms through the cell's state stream the page renders (`/cell/ws`), and completes
//! a subtask; its row lands in the results file. The controller's discard button (B) skips the
//! subtask in progress.

use futures_util::{SinkExt, StreamExt};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;
use unibidex_core::{Arm, Bimanual, FollowerState, JointVec, Modality, Nanos, Sample};
use unibidex_eval::Subtask;
use unibidex_eval::operator::{HumanOperator, OperatorParams};
use unibidex_hal::InputDevice;
use unibidex_webxr::protocol::{HandFrame, PoseFrame, encode_frame};

const TASK: Subtask = Subtask::ItemUnpacking;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The simulated person of the subtask `eval --operator vr --seed 0` stages first.
fn person() -> HumanOperator {
    let seed = unibidex_eval::suite::trial_seed(0, 0);
    let staged = unibidex_eval::judge::stage(TASK, seed, None, 1.0 / 250.0).expect("stage");
    let d2r = unibidex_pipeline::preprocess::Preprocessor::new(
        &unibidex_pipeline::PipelineConfig::default().preprocess,
        Modality::Vr,
    )
    .device_to_robot();
    let params = OperatorParams {
        // The page's poses are the person's own: no tracking glitches on top.
        glitch_rate_hz: 0.0,
        ..OperatorParams::default()
    };
    HumanOperator::new(
        Modality::Vr,
        params,
        staged.scene.plans.clone(),
        unibidex_pipeline::CellGeometry::default().bases(),
        staged.home,
        staged.start,
        d2r,
        seed ^ 0x9e37_79b9_7f4a_7c15,
    )
    .expect("the person")
}

fn hand(s: &Sample, arm: Arm) -> HandFrame {
    let a = &s.arms[arm];
    // The server's trigger dead zone (0.05) maps back to the person's gripper.
    let trigger = if a.gripper > 0.0 {
        (0.05 + 0.95 * a.gripper) as f32
    } else {
        0.0
    };
    HandFrame {
        present: true,
        emulated: false,
        pose: Some(a.pose),
        buttons: 0,
        trigger,
        squeeze: if a.engaged { 1.0 } else { 0.0 },
        stick: [0.0; 2],
    }
}

/// Plays the page until the process ends or `deadline`: pose frames at 90 Hz from the person,
/// who sees the arms in the cell's state stream; with `press_b_at`, the right controller's B
/// button is held for 0.2 s from that time on.
async fn play(port: u16, token: &str, deadline: Instant, press_b_at: Option<Duration>) {
    let connect = async {
        loop {
            if let Ok(c) =
                tokio_tungstenite::connect_async(format!("ws://127.0.0.1:{port}/ws?token={token}"))
                    .await
            {
                return c.0;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    };
    let ws = tokio::time::timeout(Duration::from_secs(60), connect)
        .await
        .expect("the WebXR server");
    let (mut tx, mut rx) = ws.split();
    let (pong_tx, mut pong_rx) = tokio::sync::mpsc::unbounded_channel::<String>();
    let t0 = Instant::now();
    tokio::spawn(async move {
        while let Some(Ok(m)) = rx.next().await {
            if let Message::Text(t) = m
                && let Ok(v) = serde_json::from_str::<serde_json::Value>(t.as_str())
                && v["t"] == "ping"
            {
                let c = t0.elapsed().as_secs_f64() * 1e3;
                let _ =
                    pong_tx.send(serde_json::json!({"t": "pong", "s": v["s"], "c": c}).to_string());
            }
        }
    });
    // The arms, as the headset's page sees them.
    let cell = async {
        loop {
            if let Ok(c) =
                tokio_tungstenite::connect_async(format!("ws://127.0.0.1:{port}/cell/ws?hz=60"))
                    .await
            {
                return c.0;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    };
    let mut cell = tokio::time::timeout(Duration::from_secs(60), cell)
        .await
        .expect("the cell's state stream");
    let (q_tx, q_rx) = tokio::sync::watch::channel::<Option<Bimanual<JointVec>>>(None);
    tokio::spawn(async move {
        while let Some(Ok(m)) = cell.next().await {
            let Message::Text(t) = m else { continue };
            let Ok(v) = serde_json::from_str::<serde_json::Value>(t.as_str()) else {
                continue;
            };
            let q = |i: usize| -> Option<JointVec> {
                let a = v["arms"][i]["q"].as_array()?;
                let q: Vec<f64> = a.iter().filter_map(|x| x.as_f64()).collect();
                (q.len() == 7).then(|| JointVec::from_column_slice(&q))
            };
            if let (Some(l), Some(r)) = (q(0), q(1)) {
                let _ = q_tx.send(Some(Bimanual::new(l, r)));
            }
        }
    });
    let mut op = person();
    let start = tokio::time::Instant::now();
    let mut next = start;
    let mut seq = 0u32;
    let mut s = Sample::default();
    while Instant::now() < deadline {
        while let Ok(p) = pong_rx.try_recv() {
            if tx.send(Message::text(p)).await.is_err() {
                return;
            }
        }
        let t = Nanos::from_secs_f64(start.elapsed().as_secs_f64());
        if let Some(q) = *q_rx.borrow() {
            let st = q.map(|q| FollowerState {
                q,
                online: true,
                ..FollowerState::default()
            });
            op.observe(t, &st);
        }
        op.poll(t, &mut s);
        seq = seq.wrapping_add(1);
        let mut right = hand(&s, Arm::Right);
        if let Some(at) = press_b_at {
            let e = start.elapsed();
            if e >= at && e < at + Duration::from_millis(200) {
                right.buttons |= 1 << 5;
            }
        }
        let f = PoseFrame {
            seq,
            t_ms: t0.elapsed().as_secs_f64() * 1e3,
            desktop: false,
            hands: Bimanual::new(hand(&s, Arm::Left), right),
        };
        if tx
            .send(Message::binary(encode_frame(&f).to_vec()))
            .await
            .is_err()
        {
            return;
        }
        next += Duration::from_secs_f64(1.0 / 90.0);
        tokio::time::sleep_until(next).await;
    }
}

/// Runs `eval --operator vr` on [`TASK`] with the scripted client and returns the filed rows
/// and the stderr.
fn run_with_client(name: &str, press_b_at: Option<Duration>) -> (Vec<serde_json::Value>, String) {
    let dir = std::env::temp_dir().join(format!("unibidex-eval-vr-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    let port = free_port();
    let token = "evalvrtoken1234";
    let cfg = dir.join("vr.toml");
    std::fs::write(
        &cfg,
        format!(
            "[vr]\ntransport = \"http\"\nport = {port}\ncontrol_port = {}\ntoken = \"{token}\"\nconfig_dir = \"{}\"\n",
            free_port(),
            dir.display()
        ),
    )
    .expect("config");
    let results = dir.join("results.jsonl");
    let child = Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args([
            "eval",
            "--operator",
            "vr",
            "--controller",
            "unibidex",
            "--participant",
            "vr-script",
            "--subtask",
            TASK.name(),
        ])
        .arg("--results")
        .arg(&results)
        .arg("--config")
        .arg(&cfg)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run unibidex eval --operator vr");
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let deadline = Instant::now() + Duration::from_secs(120);
    let client = std::thread::spawn(move || rt.block_on(play(port, token, deadline, press_b_at)));
    let out = child.wait_with_output().expect("eval output");
    let _ = client.join();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{stderr}");
    let rows: Vec<serde_json::Value> = std::fs::read_to_string(&results)
        .expect("the results file")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a row"))
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    (rows, stderr)
}

#[test]
fn a_scripted_vr_client_completes_a_subtask_and_its_row_is_filed() {
    let (rows, stderr) = run_with_client("done", None);
    assert_eq!(rows.len(), 1, "{rows:?}");
    assert_eq!(rows[0]["modality"], "vr");
    assert_eq!(rows[0]["operator"], "vr");
    assert_eq!(rows[0]["subtask"], TASK.name());
    assert_eq!(rows[0]["success"], true, "{}\n{stderr}", rows[0]);
}

#[test]
fn the_controllers_b_button_skips_the_subtask() {
    let (rows, stderr) = run_with_client("skip", Some(Duration::from_millis(1500)));
    assert_eq!(rows.len(), 1, "{rows:?}\n{stderr}");
    assert_eq!(rows[0]["ended"], "skipped", "{}\n{stderr}", rows[0]);
    assert_eq!(rows[0]["success"], false, "{}", rows[0]);
    // Skipped about when B was pressed (the subtask's time limit is far longer).
    let t = rows[0]["time_s"].as_f64().expect("time_s");
    assert!(t < 10.0, "skipped after {t} s");
}
