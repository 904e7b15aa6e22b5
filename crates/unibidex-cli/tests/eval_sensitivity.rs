//! `unibidex eval --operator-speed`, `--calib-offset-scale` and `--sensitivity`: the arguments
//! are checked before anything runs.

use std::process::Command;

fn eval(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .arg("eval")
        .args(args)
        .output()
        .expect("run unibidex eval")
}

#[test]
fn out_of_range_scales_and_conflicting_options_are_refused() {
    for (args, says) in [
        (&["--operator-speed", "0"][..], "outside"),
        (&["--operator-speed", "fast"][..], "not a number"),
        (&["--calib-offset-scale=-1"][..], "outside"),
        (&["--sensitivity", "--seeds", "1..2"][..], "cannot be used"),
        (
            &["--sensitivity", "--operator-speed", "2"][..],
            "cannot be used",
        ),
    ] {
        let out = eval(args);
        assert!(!out.status.success(), "{args:?} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
