//! `emo-train convert`: a file rewritten with bf16 weights (format version 2) is a working
//! agent (inspect, eval in MuJoCo), converts back to f32 exactly, and bad input is refused with
//! the file named.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::process::Command;

fn emo_train(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_emo-train")).args(args).output().unwrap();
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text)
}

#[test]
fn a_bf16_agent_runs_and_converts_back_exactly() {
    let dir = std::env::temp_dir().join(format!("emo-convert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (f32_file, bf16_file, back) = (dir.join("a.emo"), dir.join("b.emo"), dir.join("c.emo"));
    let os = |s: &str| std::ffi::OsString::from(s);
    let (ok, text) = emo_train(&[&os("random-model"), &os("--out"), f32_file.as_os_str()]);
    assert!(ok, "{text}");
    let convert = |from: &std::path::Path, to: &str, out: &std::path::Path| {
        emo_train(&[
            &os("convert"),
            from.as_os_str(),
            &os("--weights"),
            &os(to),
            &os("--samples"),
            &os("100"),
            &os("--out"),
            out.as_os_str(),
        ])
    };
    let (ok, text) = convert(&f32_file, "bf16", &bf16_file);
    assert!(ok && text.contains(".emo version 2") && text.contains("next state"), "{text}");
    let (ok, text) = emo_train(&[&os("inspect"), bf16_file.as_os_str()]);
    assert!(ok && text.contains("version 2 (Bf16 weights)"), "{text}");
    let (ok, text) = emo_train(&[
        &os("eval"),
        &os("--env"),
        &os("HalfCheetah-v4"),
        &os("--episodes"),
        &os("1"),
        &os("--agent"),
        bf16_file.as_os_str(),
    ]);
    assert!(ok, "a bf16 agent in MuJoCo: {text}");
    let (ok, text) = convert(&bf16_file, "f32", &back);
    assert!(ok && text.contains(".emo version 1"), "{text}");
    // Widening is exact: narrowing the widened file gives the bf16 file again, byte for byte.
    let again = dir.join("d.emo");
    assert!(convert(&back, "bf16", &again).0);
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&bf16_file).unwrap());
    // Not an .emo file: refused, the file named, nothing written.
    let junk = dir.join("junk.emo");
    std::fs::write(&junk, b"not a model").unwrap();
    let (ok, text) = convert(&junk, "bf16", &dir.join("never.emo"));
    assert!(!ok && text.contains("junk.emo") && text.contains("not an .emo file"), "{text}");
    assert!(!dir.join("never.emo").exists());
    // No queries to measure the change on: refused, not reported as a change of 0.
    let (ok, text) = emo_train(&[
        &os("convert"),
        f32_file.as_os_str(),
        &os("--weights"),
        &os("bf16"),
        &os("--samples"),
        &os("0"),
        &os("--out"),
        dir.join("unmeasured.emo").as_os_str(),
    ]);
    assert!(!ok && text.contains("--samples 0"), "{text}");
    assert!(!dir.join("unmeasured.emo").exists());
    // Narrowing a file onto itself would lose its f32 weights: refused, the file unchanged.
    let before = std::fs::read(&f32_file).unwrap();
    let (ok, text) = convert(&f32_file, "bf16", &f32_file);
    assert!(!ok && text.contains("cannot be undone"), "{text}");
    assert_eq!(std::fs::read(&f32_file).unwrap(), before);
    std::fs::remove_dir_all(&dir).unwrap();
}
