//! How a person takes Q_ref pairs in `unibidex calibrate` with a live device: the device's record
//! button (VR controllers have one), a foot pedal, or the terminal. GELLO leader arms have no
//! button, so with them the pedal or the terminal is the only way; both work with every device.
//!
//! Terminal (one command per line): Enter or `t` takes a pair, `u` takes back the last one, `q`
//! finishes with the pairs taken so far. Pedal (the `[pedal]` keys of episodes): the start/stop
//! pedal and the "next" pedal take a pair, the discard pedal takes back the last one.

use std::io::BufRead;
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use unibidex_record::{EpisodeAction, PedalInput};

/// One thing the person asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PairCmd {
    /// Take a pair now.
    Take,
    /// Take back the last pair taken.
    Undo,
    /// Finish with the pairs taken so far.
    Finish,
}

/// What a typed line asks for; `Err` carries the help line for an unknown command.
pub fn parse_line(line: &str) -> Result<PairCmd, &'static str> {
    match line.trim() {
        "" | "t" | "take" => Ok(PairCmd::Take),
        "u" | "undo" => Ok(PairCmd::Undo),
        "q" | "quit" | "done" => Ok(PairCmd::Finish),
        _ => Err("Enter or t = take a pair, u = take back the last one, q = finish"),
    }
}

/// What a pedal press asks for.
pub fn pedal_cmd(action: EpisodeAction) -> PairCmd {
    match action {
        EpisodeAction::Toggle | EpisodeAction::Next => PairCmd::Take,
        EpisodeAction::Discard => PairCmd::Undo,
    }
}

/// The terminal and the pedal as one non-blocking source of [`PairCmd`]s (polled from the control
/// loop: neither ever blocks it).
pub struct PairKeys {
    terminal: Option<Receiver<PairCmd>>,
    pedal: Option<PedalInput>,
}

impl PairKeys {
    /// Reads the terminal (when `terminal` is set) on a thread of its own, and `pedal` if given.
    pub fn start(terminal: bool, pedal: Option<PedalInput>) -> Self {
        let terminal = terminal.then(|| {
            let (tx, rx) = channel();
            let _ = std::thread::Builder::new()
                .name("unibidex-keys".into())
                .spawn(move || {
                    for line in std::io::stdin().lock().lines() {
                        let Ok(line) = line else { break };
                        match parse_line(&line) {
                            Ok(cmd) => {
                                if tx.send(cmd).is_err() {
                                    break;
                                }
                            }
                            Err(help) => eprintln!("unknown command `{}`: {help}", line.trim()),
                        }
                    }
                });
            rx
        });
        Self { terminal, pedal }
    }

    /// The next command asked for, if any (never blocks). A terminal that closed (end of input)
    /// stops being read.
    pub fn poll(&mut self) -> Option<PairCmd> {
        if let Some(rx) = &self.terminal {
            match rx.try_recv() {
                Ok(cmd) => return Some(cmd),
                Err(TryRecvError::Empty) => {}
                Err(TryRecvError::Disconnected) => self.terminal = None,
            }
        }
        self.pedal.as_ref()?.try_action().map(pedal_cmd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_pedals() {
        assert_eq!(parse_line(""), Ok(PairCmd::Take));
        assert_eq!(parse_line(" t "), Ok(PairCmd::Take));
        assert_eq!(parse_line("u"), Ok(PairCmd::Undo));
        assert_eq!(parse_line("q"), Ok(PairCmd::Finish));
        assert!(parse_line("x").is_err());
        assert_eq!(pedal_cmd(EpisodeAction::Toggle), PairCmd::Take);
        assert_eq!(pedal_cmd(EpisodeAction::Next), PairCmd::Take);
        assert_eq!(pedal_cmd(EpisodeAction::Discard), PairCmd::Undo);
    }
}
