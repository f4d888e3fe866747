//! Sweep-only flags (`--list-cases`, `--case`, `--merge`) given to a study that is not a sweep are an error (exit
//! code 2, naming the flag) before anything runs; sweeps take them.

use std::process::Command;

fn study(program: &str, args: &[&str]) -> (i32, String) {
    let out = Command::new(program)
        .args(args)
        .output()
        .expect("run the study");
    let text =
        String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn sweep_flags_are_rejected_by_a_study_that_is_not_a_sweep() {
    let out = std::env::temp_dir().join(format!("porous_sph_flags_{}", std::process::id()));
    let out = out.to_str().unwrap();
    for args in [
        vec!["--list-cases"],
        vec!["--quick", "--case", "0"],
        vec!["--quick", "--merge", "/nonexistent"],
    ] {
        let mut all = args.clone();
        all.extend(["--out", out]);
        let (code, text) = study(env!("CARGO_BIN_EXE_porosity_study"), &all);
        assert_eq!(code, 2, "{args:?}: {text}");
        let flag = args
            .iter()
            .find(|a| a.starts_with("--") && **a != "--quick")
            .unwrap();
        assert!(
            text.contains(flag),
            "{args:?}: the message names {flag}: {text}"
        );
        assert!(
            text.contains("only apply to sweep studies"),
            "{args:?}: {text}"
        );
    }
}

#[test]
fn a_sweep_lists_its_cases() {
    let (code, text) = study(
        env!("CARGO_BIN_EXE_tradeoff_study"),
        &["--quick", "--list-cases"],
    );
    assert_eq!(code, 0, "{text}");
    assert!(text.lines().any(|l| l.starts_with("0\t")), "{text}");
}
