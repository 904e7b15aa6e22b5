//! The suite's statistics on queries from stdin, one per line, answers on stdout (for the Python
//! reference check against scipy, `tests/python/test_eval_stats.py`):
//!
//! ```text
//! wilson K N          → lo hi      (95 % Wilson interval)
//! exact K N           → lo hi      (95 % Clopper–Pearson interval)
//! mcnemar B C         → p          (exact McNemar, two-sided)
//! fisher A B C D      → p          (Fisher's exact, two-sided, table [[A, B], [C, D]])
//! holm P1 P2 …        → P1' P2' …  (Holm-adjusted)
//! power N P10 P01     → power      (exact McNemar at α = 0.05)
//! tq P NU             → t          (Student-t quantile)
//! tcdf T NU           → p          (Student-t distribution function)
//! normsf Z            → p          (standard normal upper tail)
//! meanci X1 X2 …      → mean lo hi (mean with its 95 % t interval)
//! wilcoxon D1 D2 …    → p w⁺ n exact (two-sided signed-rank test of the differences)
//! ```
//!
//! `cargo run -p unibidex-eval --example stats < queries.txt`

use std::io::{BufRead, Write};
use unibidex_eval::stats;

fn answer(line: &str) -> Result<String, String> {
    let mut it = line.split_whitespace();
    let op = it.next().ok_or("empty line")?;
    let rest: Vec<&str> = it.collect();
    let ints = || -> Result<Vec<u64>, String> {
        rest.iter()
            .map(|t| t.parse::<u64>().map_err(|e| format!("`{t}`: {e}")))
            .collect()
    };
    let floats = || -> Result<Vec<f64>, String> {
        rest.iter()
            .map(|t| t.parse::<f64>().map_err(|e| format!("`{t}`: {e}")))
            .collect()
    };
    let want = |v: &[u64], n: usize| {
        if v.len() == n {
            Ok(())
        } else {
            Err(format!("`{op}` takes {n} numbers"))
        }
    };
    Ok(match op {
        "wilson" | "exact" => {
            let v = ints()?;
            want(&v, 2)?;
            let i = if op == "wilson" {
                stats::wilson(v[0], v[1], stats::Z95)
            } else {
                stats::clopper_pearson(v[0], v[1], 0.05)
            };
            format!("{:.17e} {:.17e}", i.lo, i.hi)
        }
        "mcnemar" => {
            let v = ints()?;
            want(&v, 2)?;
            format!("{:.17e}", stats::mcnemar_exact(v[0], v[1]))
        }
        "fisher" => {
            let v = ints()?;
            want(&v, 4)?;
            format!("{:.17e}", stats::fisher_exact(v[0], v[1], v[2], v[3]))
        }
        "holm" => stats::holm(&floats()?)
            .iter()
            .map(|p| format!("{p:.17e}"))
            .collect::<Vec<_>>()
            .join(" "),
        "power" => {
            let v = floats()?;
            if v.len() != 3 || v[0] < 0.0 || v[0].fract() != 0.0 {
                return Err("`power` takes N P10 P01".into());
            }
            format!(
                "{:.17e}",
                stats::mcnemar_power(v[0] as u64, v[1], v[2], 0.05)
            )
        }
        "tq" | "tcdf" => {
            let v = floats()?;
            if v.len() != 2 {
                return Err(format!("`{op}` takes 2 numbers"));
            }
            let x = if op == "tq" {
                stats::student_t_quantile(v[0], v[1])
            } else {
                stats::student_t_cdf(v[0], v[1])
            };
            format!("{x:.17e}")
        }
        "normsf" => {
            let v = floats()?;
            if v.len() != 1 {
                return Err("`normsf` takes 1 number".into());
            }
            format!("{:.17e}", stats::normal_sf(v[0]))
        }
        "meanci" => {
            let m = stats::mean_t_interval(&floats()?, 0.95).ok_or("`meanci` takes values")?;
            format!("{:.17e} {:.17e} {:.17e}", m.mean, m.lo, m.hi)
        }
        "wilcoxon" => {
            let w = stats::wilcoxon_signed_rank(&floats()?);
            format!(
                "{:.17e} {:.17e} {} {}",
                w.p,
                w.w_plus,
                w.n,
                u8::from(w.exact)
            )
        }
        _ => return Err(format!("unknown query `{op}`")),
    })
}

fn main() {
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    for line in stdin.lock().lines() {
        let Ok(line) = line else { break };
        if line.trim().is_empty() {
            continue;
        }
        let a = answer(&line).unwrap_or_else(|e| format!("error {e}"));
        if writeln!(out, "{a}").is_err() {
            break;
        }
    }
}
