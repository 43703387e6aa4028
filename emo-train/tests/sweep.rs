//! `emo-train sweep` and `emo-table` on this machine: a grid of tiny Pendulum runs, `--jobs 2`,
//! killed in the middle and started again (the finished table equals an uninterrupted sweep's),
//! and the grids it refuses. The Slurm path is tests/slurm/run.sh (it needs the daemons).
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sweep-tests").join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn emo_train(cwd: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_emo-train"));
    c.current_dir(cwd).env("RAYON_NUM_THREADS", "1");
    c
}

fn run(c: &mut Command) -> String {
    let out = c.output().unwrap();
    let text =
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{c:?} failed:\n{text}");
    text
}

fn fails(c: &mut Command) -> String {
    let out = c.output().unwrap();
    assert!(!out.status.success(), "{c:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The names of the cells a sweep folder's plan (`sweep.json`) holds, in its order.
fn planned_cells(sweep: &Path) -> Vec<String> {
    let plan: serde_json::Value =
        serde_json::from_slice(&std::fs::read(sweep.join("sweep.json")).unwrap()).unwrap();
    plan["cells"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap().into()).collect()
}

/// A dataset, a config whose pipeline takes seconds, and a grid of two seeds, in `d`.
fn setup(d: &Path) {
    run(emo_train(d).args([
        "collect",
        "--quiet",
        "--env",
        "Pendulum-v1",
        "--kind",
        "random",
        "--size",
        "3000",
        "--seed",
        "4",
        "--out",
        "pendulum-random.hdf5",
    ]));
    std::fs::write(
        d.join("tiny.toml"),
        "[sac]\nhidden = [64, 64]\nbatch_size = 128\nactor_lr = 1e-3\ncritic_lr = 1e-3\nalpha_lr = 1e-3\n\
         [warm_up]\nmax_epochs = 5\n[regularise]\niterations = 60\nrollout_starts = 200\nrefresh_every = 30\nlog_every = 30\n\
         [policy]\nepochs = 4\nsteps_per_epoch = 150\nrollout_every = 150\nrollout_starts = 300\neval_episodes = 2\nscore_last = 2\ncheckpoint_every = 1\n\
         [diagnostics]\nsamples = 200\n",
    )
    .unwrap();
    std::fs::write(
        d.join("grid.toml"),
        "methods = [\"emo\"]\nseeds = [1, 2]\nconfig = \"tiny.toml\"\n\
         [overrides]\n\"mdp.lambda\" = [0.5]\n\
         [[datasets]]\npath = \"pendulum-random.hdf5\"\nenv = \"Pendulum-v1\"\n",
    )
    .unwrap();
}

/// The table's CSV without the wall-clock column.
fn table(d: &Path, sweep: &str) -> String {
    run(emo_train(d).args(["table", sweep]));
    let csv = std::fs::read_to_string(d.join(sweep).join("table.csv")).unwrap();
    csv.lines().map(|l| l.rsplit_once(',').unwrap().0.to_string()).collect::<Vec<_>>().join("\n")
}

#[test]
fn a_killed_sweep_resumes_to_the_table_of_an_uninterrupted_one() {
    let d = dir("resume");
    setup(&d);
    let text = run(emo_train(&d).args([
        "sweep",
        "--grid",
        "grid.toml",
        "--out",
        "whole",
        "--jobs",
        "2",
        "--quiet",
    ]));
    assert!(text.contains("2 finished now"), "{text}");
    let whole = table(&d, "whole");
    let names =
        ["pendulum-random_emo_mdp.lambda=0.5_seed-1", "pendulum-random_emo_mdp.lambda=0.5_seed-2"];
    for n in names {
        assert!(d.join("whole").join(n).join("report.json").exists(), "{n}");
    }
    // The table: one row, two seeds, the final policy's mean return of the two reports.
    let finals: Vec<f64> = names
        .iter()
        .map(|n| {
            let r: serde_json::Value = serde_json::from_slice(
                &std::fs::read(d.join("whole").join(n).join("report.json")).unwrap(),
            )
            .unwrap();
            r["final_eval"]["return_mean"].as_f64().unwrap()
        })
        .collect();
    let line: Vec<&str> = whole.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(
        &line[..5],
        ["pendulum-random", "emo mdp.lambda=0.5", "return", "2", "2"],
        "{whole}"
    );
    let mean: f64 = line[5].parse().unwrap();
    assert!((mean - (finals[0] + finals[1]) / 2.0).abs() < 1e-9, "{mean} vs {finals:?}");
    let se: f64 = line[6].parse().unwrap();
    assert!(
        (se - (finals[0] - finals[1]).abs() / 2.0).abs() < 1e-9,
        "s.e. of two values is half their gap"
    );
    let md = std::fs::read_to_string(d.join("whole/table.md")).unwrap();
    assert!(
        md.contains("| pendulum-random (return) |") && md.contains("emo mdp.lambda=0.5"),
        "{md}"
    );
    assert_eq!(&std::fs::read(d.join("whole/table.png")).unwrap()[..4], b"\x89PNG");
    // Pipeline runs made without a sweep are tabled too, run by run (method and lambda).
    std::fs::create_dir_all(d.join("loose")).unwrap();
    for n in names {
        std::fs::create_dir_all(d.join("loose").join(n)).unwrap();
        std::fs::copy(
            d.join("whole").join(n).join("report.json"),
            d.join("loose").join(n).join("report.json"),
        )
        .unwrap();
    }
    let loose = table(&d, "loose");
    assert_eq!(loose.replace("emo lambda=0.5", "emo mdp.lambda=0.5"), whole, "{loose}");

    // One job at a time, killed (the sweep and its run) once the first run is learning a policy.
    let mut sweep = emo_train(&d)
        .args(["sweep", "--grid", "grid.toml", "--out", "killed", "--jobs", "1", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let first = d.join("killed").join(names[0]);
    let start = Instant::now();
    loop {
        let metrics = std::fs::read_to_string(first.join("metrics.jsonl")).unwrap_or_default();
        if metrics.contains("\"phase\":\"policy\"") {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the first run never reached the policy stage"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let lock = std::fs::read_to_string(first.join("sweep.lock")).unwrap();
    // `HOST PID` and its tags (when the process started; the Slurm task).
    let pid = lock.split_whitespace().nth(1).unwrap().to_string();
    sweep.kill().unwrap();
    sweep.wait().unwrap();
    let _ = Command::new("kill").args(["-9", pid.trim()]).status();
    std::thread::sleep(Duration::from_millis(200));
    assert!(!first.join("report.json").exists(), "killed before it finished");
    let text = run(emo_train(&d).args(["sweep", "--out", "killed", "--jobs", "2", "--quiet"]));
    assert!(text.contains("2 finished now"), "{text}");
    assert_eq!(table(&d, "killed"), whole, "the resumed sweep's table is the uninterrupted one's");
    let text = run(emo_train(&d).args(["sweep", "--out", "killed", "--status"]));
    assert!(text.contains("2 finished, 0 running, 0 unfinished"), "{text}");
    // A finished cell is shown by its report's figures, as the table gives them.
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(first.join("report.json")).unwrap()).unwrap();
    let want = format!(
        "score {:.1} (last {}), final policy {:.1}",
        report["score"].as_f64().unwrap(),
        report["score_last"].as_u64().unwrap(),
        report["final_eval"]["return_mean"].as_f64().unwrap()
    );
    assert!(text.lines().any(|l| l.contains(names[0]) && l.ends_with(&want)), "{want}:\n{text}");
    // A reader that closes the pipe first (`| head`) ends the command quietly, not in a panic.
    let mut child = emo_train(&d)
        .args(["sweep", "--out", "killed", "--status"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    // Ended by SIGPIPE's default action where it wrote after the close, or done (exit 0) where
    // its two lines fitted into the pipe first; a panic (101) or an error (1) is neither.
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        let piped = out.status.signal() == Some(13);
        assert!(out.status.success() || piped, "{:?}: {err}", out.status);
    }
    // Started again when everything is finished: nothing runs.
    let text = run(emo_train(&d).args(["sweep", "--out", "killed"]));
    assert!(text.contains("0 finished now, 2 kept"), "{text}");
    // A sweep moved to another folder is read where it now is (its plan names the old one).
    std::fs::rename(d.join("whole"), d.join("moved")).unwrap();
    assert_eq!(table(&d, "moved"), whole, "the moved sweep's table");
    let text = run(emo_train(&d).args(["sweep", "--out", "moved", "--status"]));
    assert!(text.contains("2 finished, 0 running, 0 unfinished"), "{text}");
    let text = run(emo_train(&d).args(["sweep", "--out", "moved"]));
    assert!(text.contains("0 finished now, 2 kept"), "{text}");
    assert!(!d.join("whole").exists(), "the old folder was made again");

    // The Slurm job of a finished sweep has nothing to run; of an unfinished one, its cells.
    let text = run(emo_train(&d).args(["sweep", "--out", "killed", "--slurm"]));
    assert!(text.contains("nothing to submit"), "{text}");
    std::fs::remove_file(d.join("killed").join(names[1]).join("report.json")).unwrap();
    run(emo_train(&d).args(["sweep", "--out", "killed", "--slurm", "--jobs", "4"]));
    let script = std::fs::read_to_string(d.join("killed/slurm/sweep.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=1%4\n"), "{script}");
    assert!(
        script.contains("sweep --out")
            && script.contains("cell=\"${cells[$SLURM_ARRAY_TASK_ID]}\"\n")
            && script.contains("--cell=\"$cell\"")
            && script.contains(&format!("\n  [1]='{}'\n", names[1])),
        "{script}"
    );
    // A grid grown into the folder while the array waits re-plans the cells (lambda 0.25's
    // come first), so index 1 is another cell now; the waiting task still runs its own.
    std::fs::write(d.join("old.sbatch"), &script).unwrap();
    std::fs::write(
        d.join("grown.toml"),
        std::fs::read_to_string(d.join("grid.toml")).unwrap().replace("[0.5]", "[0.25, 0.5]"),
    )
    .unwrap();
    run(emo_train(&d).args(["sweep", "--grid", "grown.toml", "--out", "killed", "--slurm"]));
    let planned = planned_cells(&d.join("killed"));
    assert_eq!(planned.len(), 4, "{planned:?}");
    assert_ne!(planned[1], names[1], "the grown plan kept the order: {planned:?}");
    let out = Command::new("bash")
        .arg(d.join("old.sbatch"))
        .env("SLURM_ARRAY_TASK_ID", "1")
        .current_dir(&d)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(d.join("killed").join(names[1]).join("report.json").exists(), "its cell did not run");
    // Its output is in the log named by its cell (an index-named one would be shared by the
    // cells at that index before and after the grid grew).
    let log = d.join("killed/slurm/logs").join(format!("{}.log", names[1]));
    let log = std::fs::read_to_string(&log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    assert!(log.starts_with(&format!("{}: emo-train pipeline", names[1])), "{log}");
    for other in planned.iter().filter(|n| n.contains("lambda=0.25")) {
        assert!(!d.join("killed").join(other).join("report.json").exists(), "{other} ran");
    }
}

/// An `emo-train` rebuilt or removed while a sweep runs: the cells still start, on the binary
/// the sweep started with (its path named a deleted file, and every cell failed to start).
#[test]
fn a_sweep_whose_binary_is_removed_meanwhile_still_runs_its_cells() {
    let d = dir("removed-binary");
    setup(&d);
    let copy = d.join("emo-train-copy");
    std::fs::copy(env!("CARGO_BIN_EXE_emo-train"), &copy).unwrap();
    let mut sweep = Command::new(&copy);
    sweep
        .current_dir(&d)
        .env("RAYON_NUM_THREADS", "1")
        .args(["sweep", "--grid", "grid.toml", "--out", "gone", "--jobs", "1", "--quiet"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    // `spawn` returns once the binary is executing: removing its file now is a rebuild's `mv`.
    let child = sweep.spawn().unwrap();
    std::fs::remove_file(&copy).unwrap();
    let out = child.wait_with_output().unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("2 finished now"), "{text}");
}

/// A cell started through `/proc/self/exe` showed in `ps` as "/proc/self/exe pipeline ...",
/// and `pgrep -f emo-train` did not find it: it shows under the name the sweep was started by.
#[test]
fn a_sweeps_cells_show_under_the_name_it_was_started_by() {
    let d = dir("shown-as");
    setup(&d);
    let copy = d.join("emo-train-shown");
    std::fs::copy(env!("CARGO_BIN_EXE_emo-train"), &copy).unwrap();
    let mut sweep = Command::new(&copy)
        .current_dir(&d)
        .env("RAYON_NUM_THREADS", "1")
        .args(["sweep", "--grid", "grid.toml", "--out", "shown", "--jobs", "1", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Each cell runs for seconds with its pid in its lock: the first one seen is read. A lock
    // holds the sweep's own pid until the cell's process has started; a cell's process is the
    // one whose argv[1] is `pipeline`.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let cell_argv0 = |e: std::fs::DirEntry| {
        let lock = std::fs::read_to_string(e.path().join("sweep.lock")).ok()?;
        let pid: u32 = lock.split_whitespace().nth(1)?.parse().ok()?;
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        let argv: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
        (argv.get(1) == Some(&&b"pipeline"[..]))
            .then(|| String::from_utf8_lossy(argv[0]).into_owned())
    };
    let argv0 = loop {
        let waited = if std::time::Instant::now() > deadline {
            Some("no running cell seen in two minutes")
        } else if sweep.try_wait().unwrap().is_some() {
            Some("the sweep ended before a cell was seen")
        } else {
            None
        };
        if let Some(why) = waited {
            let _ = sweep.kill();
            panic!("{why}");
        }
        let seen =
            std::fs::read_dir(d.join("shown")).into_iter().flatten().flatten().find_map(cell_argv0);
        if let Some(a) = seen {
            break a;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    assert_eq!(argv0, copy.to_str().unwrap());
    assert!(sweep.wait().unwrap().success());
}

/// `[[cases]]`: settings taken together, one case at a time with every override combination,
/// where a product of their values would hold cells the config refuses (cloning's episode
/// filter without cloning) or cells that are the same run.
#[test]
fn a_grids_cases_are_settings_taken_together() {
    let d = dir("cases");
    setup(&d);
    std::fs::write(
        d.join("cases.toml"),
        "methods = [\"emo\"]\nseeds = [1, 2]\nconfig = \"tiny.toml\"\n\
         [overrides]\n\"mdp.lambda\" = [0.5, 1.0]\n\
         [[cases]]\n\"policy.bc_weight\" = 0.0\n\
         [[cases]]\n\"policy.bc_weight\" = 2.5\n\"policy.bc_best_episodes\" = 0.25\n\"policy.real_ratio\" = 0.05\n\
         [[datasets]]\npath = \"pendulum-random.hdf5\"\nenv = \"Pendulum-v1\"\n",
    )
    .unwrap();
    run(emo_train(&d).args(["sweep", "--grid", "cases.toml", "--out", "cases", "--slurm"]));
    let names = planned_cells(&d.join("cases"));
    let base = "pendulum-random_emo_mdp.lambda=";
    let cloned = "policy.bc_best_episodes=0.25_policy.bc_weight=2.5_policy.real_ratio=0.05";
    let mut expected = Vec::new();
    for lambda in ["0.5", "1.0"] {
        for case in ["policy.bc_weight=0.0", cloned] {
            for seed in [1, 2] {
                expected.push(format!("{base}{lambda}_{case}_seed-{seed}"));
            }
        }
    }
    assert_eq!(names, expected);
    let config = |name: &str| -> toml::Table {
        std::fs::read_to_string(d.join("cases").join(name).join("grid.toml"))
            .unwrap()
            .parse()
            .unwrap()
    };
    let c = config(&format!("{base}1.0_{cloned}_seed-2"));
    assert_eq!(c["mdp"]["lambda"].as_float(), Some(1.0));
    assert_eq!(c["policy"]["bc_weight"].as_float(), Some(2.5));
    assert_eq!(c["policy"]["bc_best_episodes"].as_float(), Some(0.25));
    // The grid's config is kept under the case (its other policy keys are still there).
    assert_eq!(c["policy"]["epochs"].as_integer(), Some(4));
    let c = config(&format!("{base}0.5_policy.bc_weight=0.0_seed-1"));
    assert_eq!(c["policy"]["bc_weight"].as_float(), Some(0.0));
    assert!(c["policy"].get("bc_best_episodes").is_none(), "{c}");
    // The same settings as a product: refused, naming the cell the config refuses.
    std::fs::write(
        d.join("product.toml"),
        "methods = [\"emo\"]\nseeds = [1]\nconfig = \"tiny.toml\"\n\
         [overrides]\n\"policy.bc_weight\" = [0.0, 2.5]\n\"policy.bc_best_episodes\" = [1.0, 0.25]\n\"policy.real_ratio\" = [0.05]\n\
         [[datasets]]\npath = \"pendulum-random.hdf5\"\nenv = \"Pendulum-v1\"\n",
    )
    .unwrap();
    let e =
        fails(emo_train(&d).args(["sweep", "--grid", "product.toml", "--out", "p", "--status"]));
    assert!(
        e.contains("bc_best_episodes=0.25_policy.bc_weight=0.0") && e.contains("bc_weight is 0"),
        "{e}"
    );
}

#[test]
fn bad_grids_are_refused_naming_the_problem() {
    let d = dir("bad");
    setup(&d);
    let grid = |name: &str, text: &str| {
        std::fs::write(d.join(name), text).unwrap();
        name.to_string()
    };
    let ds = "[[datasets]]\npath = \"pendulum-random.hdf5\"\nenv = \"Pendulum-v1\"\n";
    let g = grid(
        "typo.toml",
        &format!("methods = [\"emo\"]\nseeds = [1]\n[overrides]\n\"mdp.lamda\" = [1.0]\n{ds}"),
    );
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("unknown field `lamda`") && e.contains("seed-1"), "{e}");
    let g = grid(
        "seed.toml",
        &format!("methods = [\"emo\"]\nseeds = [1]\n[overrides]\n\"seed\" = [1, 2]\n{ds}"),
    );
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("seed.toml") && e.contains("`seeds`"), "{e}");
    let g = grid("empty.toml", &format!("methods = [\"emo\"]\nseeds = []\n{ds}"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("`seeds` is empty"), "{e}");
    let g = grid("method.toml", &format!("methods = [\"emo\", \"sac\"]\nseeds = [1]\n{ds}"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("method.toml") && e.contains("sac"), "{e}");
    let g = grid("twice.toml", &format!("methods = [\"emo\"]\nseeds = [1, 1]\n{ds}"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("share the folder"), "{e}");
    let case = |keys: &str| {
        format!("methods = [\"emo\"]\nseeds = [1]\n[overrides]\n\"mdp.lambda\" = [1.0]\n[[cases]]\n\"policy.epochs\" = 2\n[[cases]]\n{keys}\n{ds}")
    };
    let g = grid("case-seed.toml", &case("seed = 3"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("case 2 of 2") && e.contains("`seeds`"), "{e}");
    let g = grid("case-both.toml", &case("\"mdp.lambda\" = 2.0"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(
        e.contains("case 2 of 2") && e.contains("\"mdp.lambda\" is also in [overrides]"),
        "{e}"
    );
    let g = grid("case-twice.toml", &case("\"policy.epochs\" = 2"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("share the folder") && e.contains("policy.epochs=2_seed-1"), "{e}");
    // A name too long for a file name (with its Slurm log's `.log`) is refused before any cell.
    let long = "p".repeat(241);
    let g = grid(
        "long.toml",
        &format!("methods = [\"emo\"]\nseeds = [1]\n[[datasets]]\npath = \"{long}.hdf5\"\nenv = \"Pendulum-v1\"\n"),
    );
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("252 bytes") && e.contains("at most 251"), "{e}");
    assert!(!d.join("x").join(format!("{long}_emo_seed-1")).exists(), "{e}");
    // Unquoted, `policy.epochs = 2` is a table in TOML: it would replace the config's [policy].
    let g = grid("case-unquoted.toml", &case("policy.epochs = 3"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("case 2 of 2") && e.contains("\"policy\" is given a table"), "{e}");
    let g = grid("case-under.toml", &case("\"mdp\" = 1.0"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("\"mdp\" and [overrides]' \"mdp.lambda\" set one key"), "{e}");
    let g = grid("case-typo.toml", &case("\"policy.epoch\" = 2"));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("unknown field `epoch`"), "{e}");
    let g = grid(
        "env.toml",
        "methods = [\"emo\"]\nseeds = [1]\n[[datasets]]\npath = \"pendulum-random.hdf5\"\nenv = \"Pendulm-v1\"\n",
    );
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("Pendulm-v1") && e.contains("known: Pendulum-v1"), "{e}");
    let g = grid(
        "config.toml",
        &format!("methods = [\"emo\"]\nseeds = [1]\nconfig = \"nope.toml\"\n{ds}"),
    );
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "x"]));
    assert!(e.contains("nope.toml") && e.contains("relative to the working directory"), "{e}");
    // A dataset missing for one of two datasets: refused before any cell starts (the other
    // dataset's cells too), naming the file; writing a Slurm job for it is still allowed.
    let g = grid(
        "missing.toml",
        &format!(
            "methods = [\"emo\"]\nseeds = [1]\nconfig = \"tiny.toml\"\n{ds}             [[datasets]]\npath = \"gone.hdf5\"\nenv = \"Pendulum-v1\"\n"
        ),
    );
    let e = fails(emo_train(&d).args(["sweep", "--grid", &g, "--out", "missing", "--jobs", "1"]));
    assert!(e.contains("cannot start") && e.contains("gone.hdf5"), "{e}");
    // ... with how many cells wait on it, and the way to run the others.
    assert!(e.contains("1 of the 2 cells still to run read these files"), "{e}");
    assert!(e.contains("--only") && e.contains("--status"), "{e}");
    assert!(!d.join("missing/pendulum-random_emo_seed-1/log.txt").exists(), "a cell started");
    run(emo_train(&d).args(["sweep", "--grid", &g, "--out", "missing", "--slurm"]));
    // `--only` runs the cells that can run, and checks only their inputs; the rest wait.
    let text = run(emo_train(&d)
        .args(["sweep", "--out", "missing", "--only", "random", "--jobs", "1", "--quiet"]));
    assert!(text.contains("1 finished now"), "{text}");
    let status = run(emo_train(&d).args(["sweep", "--out", "missing", "--status"]));
    assert!(status.contains("1 finished, 0 running, 1 unfinished"), "{status}");
    let status =
        run(emo_train(&d).args(["sweep", "--out", "missing", "--status", "--only", "gone"]));
    assert!(status.contains("gone_emo_seed-1") && !status.contains("random_emo"), "{status}");
    assert!(status.contains("0 finished, 0 running, 1 unfinished"), "{status}");
    let e = fails(emo_train(&d).args(["sweep", "--out", "missing", "--only", "seed-9"]));
    assert!(e.contains("--only [\"seed-9\"]") && e.contains("no cell"), "{e}");
    // A folder holding another grid's plan: refused, not mixed.
    let one = grid(
        "one.toml",
        &format!("methods = [\"emo\"]\nseeds = [1]\nconfig = \"tiny.toml\"\n{ds}"),
    );
    let other = grid(
        "other.toml",
        &format!("methods = [\"emo\"]\nseeds = [2]\nconfig = \"tiny.toml\"\n{ds}"),
    );
    run(emo_train(&d).args(["sweep", "--grid", &one, "--out", "mixed", "--slurm"]));
    let e = fails(emo_train(&d).args(["sweep", "--grid", &other, "--out", "mixed", "--slurm"]));
    assert!(e.contains("another sweep") && e.contains("seed-1"), "{e}");
    // The same cells with the grid's config file edited: refused before anything is written,
    // so the planned cell keeps the config it was planned with; `--status` never writes.
    let planned = |f: &str| std::fs::read_to_string(d.join("mixed").join(f)).unwrap();
    let (config_before, plan_before) =
        (planned("pendulum-random_emo_seed-1/grid.toml"), planned("sweep.json"));
    std::fs::write(
        d.join("tiny.toml"),
        std::fs::read_to_string(d.join("tiny.toml")).unwrap().replace("epochs = 4", "epochs = 3"),
    )
    .unwrap();
    let e = fails(emo_train(&d).args(["sweep", "--grid", &one, "--out", "mixed", "--slurm"]));
    assert!(e.contains("pendulum-random_emo_seed-1") && e.contains("another config"), "{e}");
    assert!(e.contains("without --grid") || e.contains("(no --grid)"), "{e}");
    for args in [&["--grid", &one][..], &["--grid", &other], &[]] {
        let status = run(emo_train(&d).args(["sweep", "--out", "mixed", "--status"]).args(args));
        assert!(status.contains("unfinished"), "{status}");
    }
    assert_eq!(planned("pendulum-random_emo_seed-1/grid.toml"), config_before);
    assert_eq!(planned("sweep.json"), plan_before);
    assert!(!d.join("mixed/pendulum-random_emo_seed-2").exists(), "--status planned a cell");
    run(emo_train(&d).args(["sweep", "--grid", &one, "--out", "looked", "--status"]));
    assert!(!d.join("looked").exists(), "--status made the folder");
    let e = fails(emo_train(&d).args(["sweep", "--out", "mixed", "--cell", "7"]));
    assert!(e.contains("cell 7") && e.contains("1 cells"), "{e}");
    let e = fails(emo_train(&d).args(["table", "nowhere"]));
    assert!(e.contains("sweep.json"), "{e}");
    // No runs at a time is no sweep (Slurm would refuse `%0` only at submission).
    for slurm in [false, true] {
        let mut c = emo_train(&d);
        c.args(["sweep", "--out", "mixed", "--jobs", "0"]);
        if slurm {
            c.arg("--slurm");
        }
        let e = fails(&mut c);
        assert!(e.contains("--jobs") && e.contains("zero"), "{e}");
    }
}

#[test]
fn the_shipped_grids_expand_and_every_cell_config_resolves() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = dir("shipped");
    let grids = [
        ("tune", 6 * 3),
        ("report", 6 * 2 * 3),
        ("tune-hc-medium-ratio", 2),
        ("tune-hc-medium-model-seeds", 3),
        ("tune-emo-kit-stage", 2),
        ("tune-walker2d-gamma-200", 2 * 2 * 2),
        ("tune-walker2d-mr-stage-200", 2 * 2 * 2),
        ("tune-random-200", 3 * 3),
        ("report-hc-medium-200", 3),
        ("report-hc-medium-replay-200", 3),
        ("report-hopper-medium-replay-200", 3),
        ("report-hopper-medium-200", 3),
        ("report-walker2d-medium-200", 3),
        ("report-walker2d-medium-replay-200", 3),
        ("report-mopo-200", 6 * 3),
        ("report-ablation-200", 4 * 2 * 3),
        ("report-alpha-walker2d-medium-replay-200", 2 * 4 * 3),
        ("report-informed-200", 2 * 3),
        ("report-random-200", 3 * 2 * 3),
        ("report-walker2d-s3-200", 2 * 3),
        ("tune-walker2d-s4-200", 2 * 2 * 2),
        ("tune-hc-medium-lambda-box-200", 3 * 2),
        ("tune-hc-medium-box-ends-200", 2 * 2),
        ("report-hc-medium-ends-200", 3),
        ("report-hc-medium-replay-ends-200", 3),
        ("tune-hc-medium-replay-box-ends-200", 2 * 2 * 2),
        ("tune-hopper-medium-replay-cloning-200", 3 * 2),
        ("tune-hopper-medium-replay-fall-200", 2 * 2),
        ("report-hopper-medium-replay-gamma-200", 3),
        ("tune-hc-medium-sampled-200", 2),
        ("tune-hopper-medium-replay-sampled-gamma-200", 2),
        ("report-hopper-medium-replay-sampled-gamma-200", 3),
        ("tune-hopper-medium-replay-lambda-200", 3 * 2),
        ("report-hopper-medium-replay-lambda-200", 3),
    ];
    // Every grid the docs ship is one of these: a new grid file fails here until it is listed.
    let mut shipped: Vec<String> = std::fs::read_dir(root.join("docs/runs/grids"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter_map(|n| n.strip_suffix(".toml").map(str::to_owned))
        .collect();
    shipped.sort();
    let mut listed: Vec<String> = grids.iter().map(|(g, _)| g.to_string()).collect();
    listed.sort();
    assert_eq!(shipped, listed, "docs/runs/grids and this test's list");
    for (grid, cells) in grids {
        let target = out.join(grid);
        let text = run(emo_train(&root)
            .args(["sweep", "--grid", &format!("docs/runs/grids/{grid}.toml"), "--slurm", "--out"])
            .arg(&target));
        assert!(text.contains("wrote"), "{text}");
        let plan: serde_json::Value =
            serde_json::from_slice(&std::fs::read(target.join("sweep.json")).unwrap()).unwrap();
        assert_eq!(plan["cells"].as_array().unwrap().len(), cells, "{grid}");
    }
}
