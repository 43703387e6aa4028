//! The dataset readers against the reference fixtures in `../shared/data` (written by h5py and
//! numpy, not by this project): shapes, simulator state, episode splits, Minari flattening, and
//! the three halfcheetah files, which hold one transition set written three ways.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::path::{Path, PathBuf};

use emo_train::dataset::{Dataset, Format, LoadOptions};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data").join(name)
}

fn load(name: &str) -> Dataset {
    Dataset::load(&fixture(name), &LoadOptions::default()).unwrap()
}

fn count(flags: &[bool]) -> usize {
    flags.iter().filter(|&&f| f).count()
}

/// Inside every episode, s' of a row is s of the next row: the one invariant every reader must
/// keep, whatever it rebuilt or dropped.
fn assert_episodes_are_continuous(d: &Dataset) {
    let episodes = d.episodes();
    assert_eq!(episodes.first().map(|e| e.start), Some(0));
    assert_eq!(episodes.last().map(|e| e.end), Some(d.len()));
    for pair in episodes.windows(2) {
        assert_eq!(pair[0].end, pair[1].start);
    }
    for e in &episodes {
        assert!(!e.is_empty());
        for i in e.start..e.end - 1 {
            assert!(
                !d.terminals[i] && !d.timeouts[i],
                "{}: end flag inside episode at row {i}",
                d.path.display()
            );
            assert_eq!(d.next_obs(i), d.obs(i + 1), "{}: row {i}", d.path.display());
        }
    }
}

fn assert_sizes(d: &Dataset, rows: usize, obs: usize, act: usize) {
    assert_eq!((d.len(), d.obs_dim, d.act_dim), (rows, obs, act), "{}", d.path.display());
    assert_eq!(d.observations.len(), rows * obs);
    assert_eq!(d.next_observations.len(), rows * obs);
    assert_eq!(d.actions.len(), rows * act);
    assert_eq!((d.rewards.len(), d.terminals.len(), d.timeouts.len()), (rows, rows, rows));
    assert!(!d.is_empty());
}

#[test]
fn hopper_d4rl_hdf5() {
    let d = load("hopper-random-5k.hdf5");
    assert_eq!(d.format, Format::D4rlHdf5);
    assert_sizes(&d, 5000, 11, 3);
    assert_eq!(d.sha256, "4890ce83c2d8c0305fa600773e476e1bb71aafd677fe456b4063246e03b4e396");
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);

    // Hopper falls often: 230 terminations, and the one timeout closes the last episode.
    assert_eq!((count(&d.terminals), count(&d.timeouts)), (230, 1));
    assert!(d.timeouts[4999]);
    let episodes = d.episodes();
    assert_eq!(episodes.len(), 231);
    assert_eq!(episodes[0], 0..13);
    assert!(episodes[..230].iter().all(|e| d.terminals[e.end - 1]));
    assert_episodes_are_continuous(&d);
    // A terminal row's s' is the fallen state, not the next episode's reset state.
    assert_ne!(d.next_obs(12), d.obs(13));
    assert!(d.next_obs(12)[0] <= 0.7 || d.next_obs(12)[1].abs() >= 0.2);

    // qpos/qvel are the simulator state of s: obs = qpos[1:] (5) + clip(qvel, 10) (6).
    let (nq, qpos) = d.qpos.as_ref().unwrap();
    let (nv, qvel) = d.qvel.as_ref().unwrap();
    assert_eq!((*nq, *nv, qpos.len(), qvel.len()), (6, 6, 5000 * 6, 5000 * 6));
    for i in [0, 13, 2500, 4999] {
        let s = d.obs(i);
        for j in 0..5 {
            assert_eq!(f64::from(s[j]), qpos[i * 6 + 1 + j], "row {i}");
        }
        for j in 0..6 {
            assert_eq!(f64::from(s[5 + j]), qvel[i * 6 + j].clamp(-10.0, 10.0), "row {i}");
        }
    }
    let summary = d.summary();
    for part in [
        "hopper-random-5k.hdf5",
        "D4RL HDF5",
        "5000 rows",
        "231 episodes",
        "obs 11 act 3",
        "qpos 6 qvel 6",
        "0 warnings",
    ] {
        assert!(summary.contains(part), "{summary:?} lacks {part:?}");
    }
}

#[test]
fn halfcheetah_float64_with_column_rewards() {
    let d = load("halfcheetah-random-4k-f64.hdf5");
    assert_eq!(d.format, Format::D4rlHdf5);
    assert_sizes(&d, 4000, 17, 6);
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    assert_eq!(count(&d.terminals), 0);
    assert_eq!(d.episodes(), vec![0..1000, 1000..2000, 2000..3000, 3000..4000]);
    assert_episodes_are_continuous(&d);
    assert_eq!(d.qpos.as_ref().map(|q| q.0), Some(9));
    assert_eq!(d.qvel.as_ref().map(|q| q.0), Some(9));
}

#[test]
fn halfcheetah_npz() {
    let d = load("halfcheetah-random-4k.npz");
    assert_eq!(d.format, Format::Npz);
    assert_sizes(&d, 4000, 17, 6);
    assert_eq!(d.sha256, "24591520a990e6f87ac0d8d51e19c66bbf65f760c1e85dbb703716d2b4237d3d");
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    assert_eq!(d.episodes().len(), 4);
    assert!(d.qpos.is_none() && d.qvel.is_none());
    assert_episodes_are_continuous(&d);
    // The timeout rows keep their true s' (the state after step 1000), not the reset state.
    assert_ne!(d.next_obs(999), d.obs(1000));
}

#[test]
fn the_three_halfcheetah_files_agree() {
    let npz = load("halfcheetah-random-4k.npz");
    let f64 = load("halfcheetah-random-4k-f64.hdf5");
    // float64 narrowed to f32 gives exactly the float32 file's values.
    assert_eq!(npz.observations, f64.observations);
    assert_eq!(npz.actions, f64.actions);
    assert_eq!(npz.next_observations, f64.next_observations);
    assert_eq!(npz.rewards, f64.rewards);
    assert_eq!(npz.terminals, f64.terminals);
    assert_eq!(npz.timeouts, f64.timeouts);

    // No next_observations and no timeouts: the 1000-step rule puts the episode ends at rows
    // 999, 1999, 2999 and 3999; those rows' s' is unknown, so they are dropped.
    let no_next = load("halfcheetah-random-4k-no-next.hdf5");
    assert_sizes(&no_next, 3996, 17, 6);
    let dropped = [999, 1999, 2999, 3999];
    let kept: Vec<usize> = (0..4000).filter(|i| !dropped.contains(i)).collect();
    for (row, &orig) in kept.iter().enumerate() {
        assert_eq!(no_next.obs(row), npz.obs(orig), "row {row} (file row {orig})");
        assert_eq!(no_next.act(row), npz.act(orig), "row {row}");
        assert_eq!(no_next.next_obs(row), npz.next_obs(orig), "row {row}");
        assert_eq!(no_next.rewards[row], npz.rewards[orig], "row {row}");
        assert_eq!(no_next.terminals[row], npz.terminals[orig], "row {row}");
    }
    // Each episode lost its last step; the step before it now closes the episode.
    assert_eq!(no_next.episodes(), vec![0..999, 999..1998, 1998..2997, 2997..3996]);
    assert_episodes_are_continuous(&no_next);
    let w = no_next.warnings.join("\n");
    assert!(w.contains("4 timeouts inferred, one every 1000 steps"), "{w}");
    assert!(w.contains("dropped 4 rows"), "{w}");
    // qpos follows the kept rows.
    let (nq, qpos) = no_next.qpos.as_ref().unwrap();
    let (_, qpos64) = f64.qpos.as_ref().unwrap();
    assert_eq!(*nq, 9);
    for (row, &orig) in kept.iter().enumerate().step_by(97) {
        assert_eq!(
            qpos[row * 9..row * 9 + 9].iter().map(|&x| x as f32).collect::<Vec<_>>(),
            qpos64[orig * 9..orig * 9 + 9].iter().map(|&x| x as f32).collect::<Vec<_>>()
        );
    }
}

#[test]
fn the_episode_limit_for_files_without_timeouts_is_an_option() {
    let path = fixture("halfcheetah-random-4k-no-next.hdf5");
    let d =
        Dataset::load(&path, &LoadOptions { max_episode_steps: Some(500), ..Default::default() })
            .unwrap();
    // Ends at 499, 999, ..., 3999: eight dropped rows, eight episodes of 499.
    assert_eq!(d.len(), 3992);
    assert_eq!(d.episodes().len(), 8);
    assert!(d.episodes().iter().all(|e| e.len() == 499));
}

#[test]
fn walker2d_minari_is_flattened() {
    let path = fixture("walker2d-random-3k-minari.hdf5");
    let d = Dataset::load(&path, &LoadOptions::default()).unwrap();
    assert_eq!(d.format, Format::MinariHdf5);
    assert_sizes(&d, 3000, 17, 6);
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    assert!(d.qpos.is_none());
    // 143 episodes: 142 end by termination (the walker falls), the last by truncation.
    let episodes = d.episodes();
    assert_eq!(episodes.len(), 143);
    assert_eq!((count(&d.terminals), count(&d.timeouts)), (142, 1));
    assert!(d.timeouts[2999]);
    assert_episodes_are_continuous(&d);

    // Against the file itself, read here with the HDF5 decoder directly: episodes in numeric
    // id order (episode_10 after episode_9, though it sorts before episode_2 by name), and
    // s = observations[t], s' = observations[t + 1].
    let h5 = hdf5_reader::Hdf5File::open(&path).unwrap();
    let mut row = 0;
    for (id, episode) in episodes.iter().enumerate() {
        let g = format!("episode_{id}");
        let obs: Vec<f64> = read(&h5, &format!("{g}/observations"));
        let act: Vec<f32> = read(&h5, &format!("{g}/actions"));
        let rew: Vec<f64> = read(&h5, &format!("{g}/rewards"));
        let steps = rew.len();
        assert_eq!(obs.len(), (steps + 1) * 17);
        assert_eq!(*episode, row..row + steps, "{g}");
        // A few steps of each episode, first and last included.
        for t in [0, steps / 2, steps - 1] {
            let as32 = |s: &[f64]| s.iter().map(|&x| x as f32).collect::<Vec<f32>>();
            assert_eq!(d.obs(row + t), as32(&obs[t * 17..(t + 1) * 17]), "{g} t {t}");
            assert_eq!(d.next_obs(row + t), as32(&obs[(t + 1) * 17..(t + 2) * 17]), "{g} t {t}");
            assert_eq!(d.act(row + t), &act[t * 6..(t + 1) * 6], "{g} t {t}");
            assert_eq!(d.rewards[row + t], rew[t] as f32, "{g} t {t}");
        }
        row += steps;
    }
    assert_eq!(row, 3000);
}

#[test]
fn a_missing_file_is_an_io_error_naming_it() {
    let path = fixture("no-such-file.hdf5");
    let err = Dataset::load(&path, &LoadOptions::default()).unwrap_err();
    assert!(matches!(err, emo_train::dataset::DatasetError::Io { .. }), "{err}");
    assert!(err.to_string().contains("no-such-file.hdf5"), "{err}");
    assert_eq!(err.file(), path);
}

/// One whole dataset of a Minari file, read directly with hdf5_reader.
fn read<T: Copy + hdf5_reader::H5Type>(h5: &hdf5_reader::Hdf5File, key: &str) -> Vec<T> {
    h5.dataset(key).unwrap().read_array::<T>().unwrap().iter().copied().collect()
}

#[test]
fn dataset_info_describes_the_best_episodes_that_cloning_would_take() {
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_emo-train"))
            .arg("dataset-info")
            .arg(fixture("hopper-random-5k.hdf5"))
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&["--best-episodes", "0.1"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    // 231 episodes: the best ceil(23.1) = 24. Their rows counted here from the file's own
    // flags and rewards (an episode ends at a terminal, a timeout or the last row), not by the
    // cloning code that the command prints.
    let d = load("hopper-random-5k.hdf5");
    let mut episodes: Vec<(f64, usize)> = Vec::new();
    let (mut ret, mut len) = (0.0f64, 0usize);
    for i in 0..d.len() {
        (ret, len) = (ret + f64::from(d.rewards[i]), len + 1);
        if d.terminals[i] || d.timeouts[i] || i + 1 == d.len() {
            episodes.push((ret, len));
            (ret, len) = (0.0, 0);
        }
    }
    assert_eq!(episodes.len(), 231);
    episodes.sort_by(|a, b| b.0.total_cmp(&a.0));
    let rows: usize = episodes[..24].iter().map(|e| e.1).sum();
    assert_eq!(count(&emo_train::policy::cloning::best_episode_rows(&d, 0.1)), rows);
    assert!(text.contains(&format!(": 24 episodes, {rows} rows,")), "{text}");
    assert!(text.contains(&format!("all episodes: 231 episodes, {} rows", d.len())), "{text}");
    let out = run(&["--best-episodes", "1.5"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--best-episodes 1.5"));
}
