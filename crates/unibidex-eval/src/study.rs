//! The user study's results file: one JSON line per subtask a person ran
//! (`unibidex eval --operator … --results FILE`), appended run after run, and its table over
//! participants (`unibidex eval --report-results FILE`): success per (modality, controller,
//! subtask) with Wilson 95 % intervals ([`crate::stats::wilson`]), as the automated suite
//! reports its cells.

use crate::EvalError;
use crate::stats::{Interval, Z95, wilson};
use crate::task::Subtask;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::Path;

/// One subtask run by a person: a line of the results file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyRow {
    /// Participant id.
    pub participant: String,
    /// Input modality: `vr` or `lf` (leader arms).
    pub modality: String,
    /// The input on the command line (`vr`, `leader:EMULATED`, `leader:PORTS`).
    pub operator: String,
    /// Controller: `unibidex` or `naive` (the modality's naive baseline).
    pub controller: String,
    /// Whether the controller was drawn at random and hidden until the run ended.
    pub blind: bool,
    /// Subtask name (`item-unpacking`, …).
    pub subtask: String,
    /// Success as the suite judges it.
    pub success: bool,
    /// How it ended: `success`, `skipped`, or the failure (`timeout`, `dropped-item`, …).
    pub ended: String,
    /// Time until success (or until it ended), s.
    pub time_s: f64,
    /// Scene seed of the run.
    pub seed: u64,
    /// Id of the run (all subtasks of one routine share it).
    pub run: String,
    /// When the subtask ended, UTC, `YYYY-MM-DDTHH:MM:SSZ`.
    pub date: String,
}

/// Appends rows to the results file (created if missing), one JSON object a line.
pub fn append_rows(path: &Path, rows: &[StudyRow]) -> Result<(), EvalError> {
    let io = |source| EvalError::Io {
        what: format!("writing {}", path.display()),
        source,
    };
    let mut text = String::new();
    for r in rows {
        let line = serde_json::to_string(r).map_err(|e| EvalError::Results {
            path: path.display().to_string(),
            why: e.to_string(),
        })?;
        text.push_str(&line);
        text.push('\n');
    }
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(io)?;
    f.write_all(text.as_bytes()).map_err(io)?;
    f.sync_data().map_err(io)
}

/// The rows of a results file, and how many non-empty lines did not parse.
pub fn read_rows(path: &Path) -> Result<(Vec<StudyRow>, usize), EvalError> {
    let text = std::fs::read_to_string(path).map_err(|source| EvalError::Io {
        what: format!("reading {}", path.display()),
        source,
    })?;
    let mut rows = Vec::new();
    let mut bad = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        match serde_json::from_str::<StudyRow>(line) {
            Ok(r) => rows.push(r),
            Err(_) => bad += 1,
        }
    }
    Ok((rows, bad))
}

/// One cell of the study's table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyCell {
    /// Modality.
    pub modality: String,
    /// Controller.
    pub controller: String,
    /// Subtask (`overall`: the cell's subtasks pooled).
    pub subtask: String,
    /// Subtasks run (skipped ones count as failures).
    pub n: u64,
    /// Successes.
    pub successes: u64,
    /// Success rate.
    pub rate: f64,
    /// Wilson 95 % interval of the rate.
    pub wilson95: Interval,
    /// Mean time of the successful runs, s (`None` without any).
    pub mean_success_time_s: Option<f64>,
    /// Participants with a row in the cell.
    pub participants: usize,
}

/// The study's table: every (modality, controller) with its subtasks in the routine's order
/// and the overall row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StudyTable {
    /// Participants in the file.
    pub participants: usize,
    /// Rows in the file.
    pub rows: usize,
    /// The cells.
    pub cells: Vec<StudyCell>,
}

fn subtask_order(name: &str) -> usize {
    Subtask::ALL
        .iter()
        .position(|t| t.name() == name)
        .unwrap_or(Subtask::ALL.len())
}

fn cell((modality, controller, subtask): (&str, &str, &str), rows: &[&StudyRow]) -> StudyCell {
    let n = rows.len() as u64;
    let k = rows.iter().filter(|r| r.success).count() as u64;
    let times: Vec<f64> = rows
        .iter()
        .filter(|r| r.success)
        .map(|r| r.time_s)
        .collect();
    let people: BTreeSet<&str> = rows.iter().map(|r| r.participant.as_str()).collect();
    StudyCell {
        modality: modality.to_string(),
        controller: controller.to_string(),
        subtask: subtask.to_string(),
        n,
        successes: k,
        rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
        wilson95: wilson(k, n, Z95),
        mean_success_time_s: (!times.is_empty())
            .then(|| times.iter().sum::<f64>() / times.len() as f64),
        participants: people.len(),
    }
}

/// Rows by subtask, in the routine's order.
type BySubtask<'a> = BTreeMap<(usize, &'a str), Vec<&'a StudyRow>>;

/// Tabulates the rows over participants.
pub fn tabulate(rows: &[StudyRow]) -> StudyTable {
    let mut groups: BTreeMap<(&str, &str), BySubtask<'_>> = BTreeMap::new();
    for r in rows {
        groups
            .entry((r.modality.as_str(), r.controller.as_str()))
            .or_default()
            .entry((subtask_order(&r.subtask), r.subtask.as_str()))
            .or_default()
            .push(r);
    }
    let mut cells = Vec::new();
    for ((m, c), subtasks) in &groups {
        let mut pooled = Vec::new();
        for ((_, s), rs) in subtasks {
            cells.push(cell((m, c, s), rs));
            pooled.extend(rs.iter().copied());
        }
        cells.push(cell((m, c, "overall"), &pooled));
    }
    let people: BTreeSet<&str> = rows.iter().map(|r| r.participant.as_str()).collect();
    StudyTable {
        participants: people.len(),
        rows: rows.len(),
        cells,
    }
}

/// The table as Markdown.
pub fn study_markdown(t: &StudyTable) -> String {
    let mut s = format!(
        "User study: {} participants, {} subtask runs\n\n\
         | Modality | Controller | Subtask | Success | Rate | Wilson 95 % | Mean time (s) | Participants |\n\
         |---|---|---|---|---|---|---|---|\n",
        t.participants, t.rows
    );
    for c in &t.cells {
        let time = c
            .mean_success_time_s
            .map_or("–".to_string(), |v| format!("{v:.1}"));
        s.push_str(&format!(
            "| {} | {} | {} | {}/{} | {:.0} % | {:.0}–{:.0} % | {} | {} |\n",
            c.modality,
            c.controller,
            c.subtask,
            c.successes,
            c.n,
            c.rate * 100.0,
            c.wilson95.lo * 100.0,
            c.wilson95.hi * 100.0,
            time,
            c.participants
        ));
    }
    s
}

/// `t` (seconds since the Unix epoch) as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc_date(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(p: &str, c: &str, s: &str, ok: bool) -> StudyRow {
        StudyRow {
            participant: p.into(),
            modality: "vr".into(),
            operator: "vr".into(),
            controller: c.into(),
            blind: true,
            subtask: s.into(),
            success: ok,
            ended: if ok { "success" } else { "timeout" }.into(),
            time_s: 10.0,
            seed: 0,
            run: "r".into(),
            date: "2026-12-18T10:00:00Z".into(),
        }
    }

    #[test]
    fn dates_are_utc_civil_dates() {
        let t = std::time::UNIX_EPOCH + std::time::Duration::from_secs(1_797_587_400);
        assert_eq!(utc_date(t), "2026-12-18T09:50:00Z");
        assert_eq!(utc_date(std::time::UNIX_EPOCH), "1970-01-01T00:00:00Z");
    }

    #[test]
    fn the_table_pools_participants_per_controller_and_subtask_in_routine_order() {
        let rows = vec![
            row("p1", "unibidex", "shelf-organization", false),
            row("p1", "unibidex", "item-unpacking", true),
            row("p2", "unibidex", "item-unpacking", true),
            row("p2", "naive", "item-unpacking", false),
        ];
        let t = tabulate(&rows);
        assert_eq!(t.participants, 2);
        let names: Vec<(&str, &str, u64, u64)> = t
            .cells
            .iter()
            .map(|c| (c.controller.as_str(), c.subtask.as_str(), c.successes, c.n))
            .collect();
        assert_eq!(
            names,
            [
                ("naive", "item-unpacking", 0, 1),
                ("naive", "overall", 0, 1),
                ("unibidex", "item-unpacking", 2, 2),
                ("unibidex", "shelf-organization", 0, 1),
                ("unibidex", "overall", 2, 3),
            ]
        );
        let c = &t.cells[2];
        assert_eq!(c.wilson95, wilson(2, 2, Z95));
        assert_eq!(c.participants, 2);
        assert!(study_markdown(&t).contains("| vr | unibidex | item-unpacking | 2/2 | 100 % |"));
    }

    #[test]
    fn rows_append_and_read_back_skipping_bad_lines() {
        let p = std::env::temp_dir().join(format!("unibidex-study-{}.jsonl", std::process::id()));
        let _ = std::fs::remove_file(&p);
        append_rows(&p, &[row("p1", "unibidex", "item-unpacking", true)]).expect("append");
        std::fs::OpenOptions::new()
            .append(true)
            .open(&p)
            .and_then(|mut f| f.write_all(b"not json\n"))
            .expect("garbage");
        append_rows(&p, &[row("p2", "naive", "item-unpacking", false)]).expect("append");
        let (rows, bad) = read_rows(&p).expect("read");
        assert_eq!(bad, 1);
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].participant, "p2");
        let _ = std::fs::remove_file(&p);
    }
}
