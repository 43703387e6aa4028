//! The dataset readers on files built here: NPZ archives written by a small NPY/ZIP writer in
//! this file, HDF5 files written by `hdf5-writer` (the crate the module comment names for
//! writing), and damaged copies of the fixtures. Each bad file must give the right typed error,
//! naming the file and, where it applies, the key and the row.
#![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use emo_train::dataset::{Dataset, DatasetError, Format, LoadOptions};
use hdf5_writer::{
    ByteOrder, DatasetBuilder, Datatype, EnumMember, FilterDescription, Hdf5Builder, FILTER_DEFLATE,
};

// ---------------------------------------------------------------------------------------------
// Writing test files

fn temp_path(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dataset-bad-files");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// One NPY file (version 1.0, header padded to 64 bytes as numpy does).
fn npy(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
    let shape =
        if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) };
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend(u16::try_from(header.len()).unwrap().to_le_bytes());
    out.extend(header.as_bytes());
    out.extend(data);
    out
}

fn f32s(shape: &[usize], v: &[f32]) -> Vec<u8> {
    assert_eq!(shape.iter().product::<usize>(), v.len());
    npy("<f4", shape, &v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<_>>())
}

fn bools(v: &[bool]) -> Vec<u8> {
    npy("|b1", &[v.len()], &v.iter().map(|&b| u8::from(b)).collect::<Vec<_>>())
}

type Members = BTreeMap<String, Vec<u8>>;

fn write_npz(name: &str, members: &Members, compressed: bool) -> PathBuf {
    use zip::write::SimpleFileOptions;
    let method =
        if compressed { zip::CompressionMethod::Deflated } else { zip::CompressionMethod::Stored };
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for (key, bytes) in members {
        zip.start_file(
            format!("{key}.npy"),
            SimpleFileOptions::default().compression_method(method),
        )
        .unwrap();
        zip.write_all(bytes).unwrap();
    }
    let path = temp_path(name);
    std::fs::write(&path, zip.finish().unwrap().into_inner()).unwrap();
    path
}

/// A small valid D4RL transition set: `n` rows, obs 3, act 2, one episode of `n` steps ending in
/// a timeout. s of row i is (i, i + 0.25, i + 0.5); s' of row i is s of row i + 1.
struct Table {
    n: usize,
    obs: Vec<f32>,
    next: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    term: Vec<bool>,
    timeout: Vec<bool>,
}

fn table(n: usize) -> Table {
    let state = |i: usize| [i as f32, i as f32 + 0.25, i as f32 + 0.5];
    let mut timeout = vec![false; n];
    timeout[n - 1] = true;
    Table {
        n,
        obs: (0..n).flat_map(state).collect(),
        next: (1..=n).flat_map(state).collect(),
        act: (0..n).flat_map(|i| [0.1 * i as f32, -0.1 * i as f32]).collect(),
        rew: (0..n).map(|i| i as f32 * 0.5).collect(),
        term: vec![false; n],
        timeout,
    }
}

impl Table {
    fn members(&self) -> Members {
        let n = self.n;
        [
            ("observations", f32s(&[n, 3], &self.obs)),
            ("next_observations", f32s(&[n, 3], &self.next)),
            ("actions", f32s(&[n, 2], &self.act)),
            ("rewards", f32s(&[n], &self.rew)),
            ("terminals", bools(&self.term)),
            ("timeouts", bools(&self.timeout)),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect()
    }
}

fn load(path: &Path) -> Result<Dataset, DatasetError> {
    Dataset::load(path, &LoadOptions::default())
}

fn dropping(path: &Path) -> Result<Dataset, DatasetError> {
    Dataset::load(path, &LoadOptions { drop_nonfinite: true, ..Default::default() })
}

/// The error's message names the file (every variant must).
fn message(err: &DatasetError, path: &Path) -> String {
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()),
        "{text:?} does not name {}",
        path.display()
    );
    assert_eq!(err.file(), path);
    text
}

/// HDF5 datasets by path; inserting a path again replaces that dataset.
type H5 = BTreeMap<String, DatasetBuilder>;

fn h5_bool(name: &str, v: &[bool]) -> (String, DatasetBuilder) {
    // h5py's numpy bool: an enum {FALSE = 0, TRUE = 1} on int8.
    let int8 = Datatype::FixedPoint { size: 1, signed: true, byte_order: ByteOrder::LittleEndian };
    let members = vec![
        EnumMember { name: "FALSE".into(), value: vec![0] },
        EnumMember { name: "TRUE".into(), value: vec![1] },
    ];
    let d = DatasetBuilder::new(
        name,
        Datatype::Enum { base: Box::new(int8), members },
        vec![v.len() as u64],
    )
    .raw_data(v.iter().map(|&b| u8::from(b)).collect::<Vec<_>>());
    (name.into(), d)
}

fn h5_f32(name: &str, shape: &[usize], v: &[f32]) -> (String, DatasetBuilder) {
    let shape: Vec<u64> = shape.iter().map(|&d| d as u64).collect();
    // gzip-chunked like the D4RL files.
    let chunk: Vec<u64> = shape.iter().map(|&d| d.div_ceil(2).max(1)).collect();
    let d = DatasetBuilder::typed_data(name, shape, v)
        .unwrap()
        .chunked(chunk)
        .filter(FilterDescription { id: FILTER_DEFLATE, name: None, client_data: vec![4] });
    (name.into(), d)
}

fn h5_f64(name: &str, shape: &[usize], v: &[f64]) -> (String, DatasetBuilder) {
    (
        name.into(),
        DatasetBuilder::typed_data(name, shape.iter().map(|&d| d as u64).collect::<Vec<_>>(), v)
            .unwrap(),
    )
}

fn write_h5(name: &str, datasets: H5) -> PathBuf {
    let plan =
        datasets.into_values().fold(Hdf5Builder::new(), Hdf5Builder::dataset).into_plan().unwrap();
    let path = temp_path(name);
    std::fs::write(&path, plan.encode(hdf5_writer::WriteOptions::default()).unwrap()).unwrap();
    path
}

fn d4rl_h5(t: &Table) -> H5 {
    let n = t.n;
    H5::from([
        h5_f32("observations", &[n, 3], &t.obs),
        h5_f32("next_observations", &[n, 3], &t.next),
        h5_f32("actions", &[n, 2], &t.act),
        // float64 N x 1 rewards, like the medium-replay files.
        h5_f64("rewards", &[n, 1], &t.rew.iter().map(|&r| f64::from(r)).collect::<Vec<_>>()),
        h5_bool("terminals", &t.term),
        h5_bool("timeouts", &t.timeout),
        h5_f64("infos/qpos", &[n, 4], &(0..n * 4).map(|i| i as f64 * 0.5).collect::<Vec<_>>()),
    ])
}

/// A Minari episode group: `steps` steps, obs 3 (float64, T + 1 rows), act 2.
fn minari_episode(id: usize, steps: usize, terminated: bool) -> H5 {
    let g = format!("episode_{id}");
    let obs: Vec<f64> = (0..=steps)
        .flat_map(|t| [id as f64 * 100.0 + t as f64, t as f64 * 0.5, -(t as f64)])
        .collect();
    let mut term = vec![false; steps];
    let mut trunc = vec![false; steps];
    if terminated {
        term[steps - 1] = true
    } else {
        trunc[steps - 1] = true
    }
    H5::from([
        h5_f64(&format!("{g}/observations"), &[steps + 1, 3], &obs),
        h5_f32(&format!("{g}/actions"), &[steps, 2], &vec![0.5; steps * 2]),
        h5_f64(
            &format!("{g}/rewards"),
            &[steps],
            &(0..steps).map(|t| t as f64).collect::<Vec<_>>(),
        ),
        h5_bool(&format!("{g}/terminations"), &term),
        h5_bool(&format!("{g}/truncations"), &trunc),
    ])
}

/// `datasets` with one dataset put in (replacing the one at its path).
fn with(mut datasets: H5, (name, d): (String, DatasetBuilder)) -> H5 {
    datasets.insert(name, d);
    datasets
}

// ---------------------------------------------------------------------------------------------
// Files that must load

#[test]
fn npz_stored_and_compressed_give_the_written_values() {
    let t = table(10);
    for compressed in [false, true] {
        let path = write_npz(&format!("good-{compressed}.npz"), &t.members(), compressed);
        let d = load(&path).unwrap();
        assert_eq!(d.format, Format::Npz);
        assert_eq!((d.len(), d.obs_dim, d.act_dim), (10, 3, 2));
        assert_eq!(d.observations, t.obs);
        assert_eq!(d.next_observations, t.next);
        assert_eq!(d.actions, t.act);
        assert_eq!(d.rewards, t.rew);
        assert_eq!(d.timeouts, t.timeout);
        assert_eq!(d.episodes(), vec![0..10]);
        assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    }
}

#[test]
fn hdf5_writer_output_reads_back() {
    let t = table(9);
    let path = write_h5("good-d4rl.hdf5", d4rl_h5(&t));
    let d = load(&path).unwrap();
    assert_eq!(d.format, Format::D4rlHdf5);
    assert_eq!((d.len(), d.obs_dim, d.act_dim), (9, 3, 2));
    assert_eq!(
        (d.observations.clone(), d.next_observations.clone(), d.actions.clone(), d.rewards.clone()),
        (t.obs, t.next, t.act, t.rew)
    );
    assert_eq!(d.timeouts, t.timeout);
    let (nq, qpos) = d.qpos.unwrap();
    assert_eq!((nq, qpos[5]), (4, 2.5));
    assert!(d.qvel.is_none());
}

#[test]
fn without_next_observations_no_row_is_rebuilt_across_an_episode_end() {
    let mut t = table(10);
    t.term[3] = true; // episode 0..=3 terminates
    t.timeout[6] = true; // episode 4..=6 times out; 7..=9 times out at the end
    let mut m = t.members();
    m.remove("next_observations");
    let path = write_npz("no-next.npz", &m, false);
    let d = load(&path).unwrap();
    // Rows 3 (terminal), 6 (timeout) and 9 (last) have no known s'.
    let kept = [0, 1, 2, 4, 5, 7, 8];
    assert_eq!(d.len(), kept.len());
    for (row, &orig) in kept.iter().enumerate() {
        assert_eq!(d.obs(row), &t.obs[orig * 3..orig * 3 + 3]);
        assert_eq!(d.next_obs(row), &t.obs[(orig + 1) * 3..(orig + 2) * 3], "row {row}");
    }
    // Never across an end: no s' is the reset state of the next episode (rows 4 and 7).
    for i in 0..d.len() {
        assert_ne!(d.next_obs(i), &t.obs[12..15]);
        assert_ne!(d.next_obs(i), &t.obs[21..24]);
    }
    // The rows before the dropped ones now close their (shortened) episodes.
    assert_eq!(d.episodes(), vec![0..3, 3..5, 5..7]);
    assert!(d.terminals.iter().all(|&x| !x), "the terminal transition itself was dropped");
    let w = d.warnings.join("\n");
    assert!(
        w.contains("dropped 3 rows whose s' is unknown (2 episode ends, and the last row)"),
        "{w}"
    );
    assert!(w.contains("3 episodes end early"), "{w}");
}

#[test]
fn without_timeouts_next_observations_show_the_episode_ends() {
    let mut t = table(10);
    // Episode 0..=4 is cut by a time limit: its s' is not the next row's s.
    t.next[4 * 3..5 * 3].copy_from_slice(&[-1.0, -1.0, -1.0]);
    let mut m = t.members();
    m.remove("timeouts");
    let d = load(&write_npz("no-timeouts.npz", &m, false)).unwrap();
    assert_eq!(d.len(), 10);
    assert_eq!(d.episodes(), vec![0..5, 5..10]);
    assert!(d.timeouts[4] && !d.timeouts[9]);
    assert!(d.warnings.join("\n").contains("1 episode ends inferred"), "{:?}", d.warnings);
}

#[test]
fn unmarked_discontinuities_are_reported_not_repaired() {
    let mut t = table(10);
    t.next[2 * 3] = 42.0;
    let d = load(&write_npz("unmarked.npz", &t.members(), false)).unwrap();
    assert_eq!(d.episodes(), vec![0..10]);
    assert!(
        d.warnings
            .join("\n")
            .contains("1 rows have next_observations != observations of the next row"),
        "{:?}",
        d.warnings
    );
}

// ---------------------------------------------------------------------------------------------
// Files that must be refused

#[test]
fn missing_key() {
    let mut m = table(10).members();
    m.remove("actions");
    let path = write_npz("missing-actions.npz", &m, false);
    let err = load(&path).unwrap_err();
    assert!(matches!(&err, DatasetError::MissingKey { key, .. } if key == "actions"), "{err:?}");
    assert!(message(&err, &path).contains("missing key 'actions'"));
}

#[test]
fn lengths_that_disagree() {
    let t = table(10);
    let mut m = t.members();
    m.insert("rewards".into(), f32s(&[9], &t.rew[..9]));
    let path = write_npz("short-rewards.npz", &m, false);
    let err = load(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Length { key, expected: 10, found: 9, .. } if key == "rewards"),
        "{err:?}"
    );
    assert!(message(&err, &path).contains("'rewards' has 9 rows, expected 10 (from observations)"));

    // The same in HDF5, and simulator state with the wrong number of rows.
    let path =
        write_h5("short-actions.hdf5", with(d4rl_h5(&t), h5_f32("actions", &[8, 2], &t.act[..16])));
    let err = load(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Length { key, expected: 10, found: 8, .. } if key == "actions"),
        "{err:?}"
    );
    message(&err, &path);
    let path =
        write_h5("short-qpos.hdf5", with(d4rl_h5(&t), h5_f64("infos/qpos", &[7, 4], &[0.0; 28])));
    let err = load(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Length { key, found: 7, .. } if key == "infos/qpos"),
        "{err:?}"
    );
}

#[test]
fn wrong_dimensions() {
    let t = table(10);
    let cases: [(&str, Vec<u8>, &str); 4] = [
        (
            "observations",
            f32s(&[30], &t.obs),
            "'observations' has shape [30], expected a 2-D array",
        ),
        (
            "next_observations",
            f32s(&[10, 2], &t.next[..20]),
            "'next_observations' has shape [10, 2], expected [N, 3] (the width of observations)",
        ),
        ("actions", f32s(&[10, 2, 1], &t.act), "'actions' has shape [10, 2, 1]"),
        ("rewards", f32s(&[5, 2], &t.rew), "'rewards' has shape [5, 2], expected [N] or [N, 1]"),
    ];
    for (key, bytes, text) in cases {
        let mut m = t.members();
        m.insert(key.into(), bytes);
        let path = write_npz(&format!("bad-shape-{key}.npz"), &m, false);
        let err = load(&path).unwrap_err();
        assert!(matches!(&err, DatasetError::Shape { key: k, .. } if k == key), "{err:?}");
        let msg = message(&err, &path);
        assert!(msg.contains(text), "{msg}");
    }
}

#[test]
fn wrong_element_type() {
    let t = table(10);
    let mut m = t.members();
    let ints: Vec<u8> = (0..30i32).flat_map(|x| x.to_le_bytes()).collect();
    m.insert("observations".into(), npy("<i4", &[10, 3], &ints));
    let path = write_npz("int-obs.npz", &m, false);
    let err = load(&path).unwrap_err();
    assert!(matches!(&err, DatasetError::Dtype { key, .. } if key == "observations"), "{err:?}");
    assert!(message(&err, &path).contains("holds signed integers, expected float32 or float64"));
}

#[test]
fn empty_dataset() {
    let mut m = table(10).members();
    m.insert("observations".into(), f32s(&[0, 3], &[]));
    let path = write_npz("empty.npz", &m, false);
    let err = load(&path).unwrap_err();
    assert!(matches!(err, DatasetError::Empty { .. }), "{err:?}");
    message(&err, &path);
}

#[test]
fn non_finite_values_are_refused_with_count_and_rows() {
    let mut t = table(10);
    t.obs[3 * 3 + 1] = f32::NAN;
    t.rew[7] = f32::INFINITY;
    let path = write_npz("nan.npz", &t.members(), false);
    let err = load(&path).unwrap_err();
    match &err {
        DatasetError::NonFinite { count, first_rows, key, key_row, .. } => {
            assert_eq!(
                (*count, first_rows.as_slice(), key.as_str(), *key_row),
                (2, &[3, 7][..], "observations", 3)
            );
        }
        other => panic!("{other:?}"),
    }
    let msg = message(&err, &path);
    assert!(
        msg.contains(
            "2 rows hold non-finite values (first rows [3, 7]; the first is in 'observations' at row 3)"
        ),
        "{msg}"
    );

    // Many bad rows: all counted, the first few listed.
    let mut t = table(20);
    for i in (0..20).step_by(2) {
        t.next[i * 3] = f32::NEG_INFINITY;
    }
    let path = write_npz("many-inf.npz", &t.members(), false);
    match load(&path).unwrap_err() {
        DatasetError::NonFinite { count, first_rows, key, key_row, .. } => {
            assert_eq!(count, 10);
            assert_eq!(first_rows, vec![0, 2, 4, 6, 8]);
            assert_eq!((key.as_str(), key_row), ("next_observations", 0));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn non_finite_rows_are_dropped_on_request() {
    let mut t = table(10);
    t.obs[3 * 3 + 1] = f32::NAN;
    t.rew[7] = f32::INFINITY;
    let d = dropping(&write_npz("nan-drop.npz", &t.members(), false)).unwrap();
    assert_eq!(d.len(), 8);
    assert!(d
        .observations
        .iter()
        .chain(&d.next_observations)
        .chain(&d.rewards)
        .all(|x| x.is_finite()));
    let w = d.warnings.join("\n");
    assert!(w.contains("dropped 2 rows holding NaN or infinity (first rows [3, 7])"), "{w}");
    // The rows before the gaps (2 and 6 in the file) end their pieces of the episode.
    assert_eq!(d.episodes(), vec![0..3, 3..6, 6..8]);
    assert_eq!(d.obs(3), &t.obs[4 * 3..5 * 3]);

    // Nothing left is still an error.
    let mut t = table(3);
    t.act = vec![f32::NAN; 6];
    let path = write_npz("all-nan.npz", &t.members(), false);
    let err = dropping(&path).unwrap_err();
    assert!(matches!(err, DatasetError::Empty { .. }), "{err:?}");
    assert!(message(&err, &path).contains("none of its 3 rows is usable"));
}

#[test]
fn not_a_dataset_file() {
    let path = temp_path("notes.npz");
    std::fs::write(&path, "just text").unwrap();
    let err = load(&path).unwrap_err();
    assert!(matches!(err, DatasetError::UnknownFormat { .. }), "{err:?}");
    assert!(
        message(&err, &path).contains("the extension says NPZ but the file is not a ZIP archive")
    );
}

#[test]
fn truncated_and_corrupt_fixture_copies() {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data");

    // An HDF5 file cut short: the decoder runs off the end of the data.
    let bytes = std::fs::read(shared.join("hopper-random-5k.hdf5")).unwrap();
    let path = temp_path("hopper-truncated.hdf5");
    std::fs::write(&path, &bytes[..bytes.len() / 3]).unwrap();
    let err = load(&path).unwrap_err();
    assert!(matches!(err, DatasetError::Hdf5 { .. }), "{err:?}");
    message(&err, &path);

    // An NPZ cut short has lost its ZIP central directory.
    let bytes = std::fs::read(shared.join("halfcheetah-random-4k.npz")).unwrap();
    let path = temp_path("halfcheetah-truncated.npz");
    std::fs::write(&path, &bytes[..bytes.len() - 100]).unwrap();
    let err = load(&path).unwrap_err();
    assert!(matches!(err, DatasetError::Zip { .. }), "{err:?}");
    message(&err, &path);

    // An NPZ member that is not NPY.
    let mut m = table(4).members();
    m.insert("terminals".into(), b"definitely not npy".to_vec());
    let path = write_npz("bad-member.npz", &m, false);
    let err = load(&path).unwrap_err();
    assert!(matches!(&err, DatasetError::Npy { key, .. } if key == "terminals"), "{err:?}");
    message(&err, &path);
}

#[test]
fn minari_files_built_here() {
    // Episode ids 0, 1, 2 and 10: 10 must come last though its name sorts before 2.
    let mut datasets = H5::new();
    for (id, steps) in [(10, 2), (0, 3), (2, 4), (1, 5)] {
        datasets.extend(minari_episode(id, steps, id != 10));
    }
    let path = write_h5("minari.hdf5", datasets.clone());
    let d = load(&path).unwrap();
    assert_eq!(d.format, Format::MinariHdf5);
    assert_eq!((d.len(), d.obs_dim, d.act_dim), (14, 3, 2));
    assert_eq!(d.episodes(), vec![0..3, 3..8, 8..12, 12..14]);
    // Row 12 is episode_10, t = 0; its s' is observations[1] = (1001, 0.5, -1).
    assert_eq!(d.obs(12), &[1000.0, 0.0, 0.0]);
    assert_eq!(d.next_obs(12), &[1001.0, 0.5, -1.0]);
    assert!(d.timeouts[13] && !d.terminals[13] && d.terminals[11]);

    // A NaN in episode_1's observations at t = 2: s of row 3 + 2 and s' of row 3 + 1.
    let mut obs: Vec<f64> =
        (0..=5).flat_map(|t| [100.0 + t as f64, t as f64 * 0.5, -(t as f64)]).collect();
    obs[2 * 3] = f64::NAN;
    let path = write_h5(
        "minari-nan.hdf5",
        with(datasets.clone(), h5_f64("episode_1/observations", &[6, 3], &obs)),
    );
    let err = load(&path).unwrap_err();
    match &err {
        DatasetError::NonFinite { count, first_rows, key, key_row, .. } => {
            assert_eq!(
                (*count, first_rows.as_slice(), key.as_str(), *key_row),
                (2, &[4, 5][..], "episode_1/observations", 2)
            );
        }
        other => panic!("{other:?}"),
    }
    message(&err, &path);

    // Actions of another width than the first episode's.
    let path = write_h5(
        "minari-act-width.hdf5",
        with(datasets.clone(), h5_f32("episode_2/actions", &[4, 3], &[0.0; 12])),
    );
    let err = load(&path).unwrap_err();
    let DatasetError::Shape { key, found, .. } = &err else { panic!("{err:?}") };
    assert_eq!((key.as_str(), found.as_slice()), ("episode_2/actions", &[4, 3][..]));
    assert!(message(&err, &path).contains("expected [N, 2] (the width of episode_0/actions)"));

    // observations with T rows instead of T + 1.
    let path = write_h5(
        "minari-short-obs.hdf5",
        with(datasets.clone(), h5_f64("episode_0/observations", &[3, 3], &[0.0; 9])),
    );
    let err = load(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Length { key, expected: 2, found: 3, .. } if key == "episode_0/actions"),
        "{err:?}"
    );
    assert!(message(&err, &path).contains("(from episode_0/observations minus one)"));

    // Dictionary observations (a group) are not read.
    let mut dict = minari_episode(0, 2, true);
    dict.remove("episode_0/observations");
    dict = with(dict, h5_f64("episode_0/observations/joint", &[3, 3], &[0.0; 9]));
    let path = write_h5("minari-dict.hdf5", dict);
    let err = load(&path).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Unsupported { key, .. } if key == "episode_0/observations"),
        "{err:?}"
    );
    message(&err, &path);
}

#[test]
fn minari_episode_without_an_end_flag_is_truncated() {
    let mut datasets = minari_episode(0, 3, true);
    datasets.extend(with(
        minari_episode(1, 2, false),
        h5_bool("episode_1/truncations", &[false, false]),
    ));
    let d = load(&write_h5("minari-unended.hdf5", datasets)).unwrap();
    assert_eq!(d.episodes(), vec![0..3, 3..5]);
    assert!(d.timeouts[4]);
    assert!(
        d.warnings.join("\n").contains("1 episodes end with neither terminations nor truncations"),
        "{:?}",
        d.warnings
    );
}

// ---------------------------------------------------------------------------------------------
// Decompression bombs: a small archive whose member inflates far beyond what it stores

/// An NPZ whose `observations.npy` declares `rows x 17` float32 and inflates to that many zero
/// bytes (deflate stores long runs of zeros about 1000 to 1), with small valid other members.
fn bomb_npz(name: &str, rows: usize) -> PathBuf {
    use zip::write::SimpleFileOptions;
    let opts = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .large_file(rows * 17 * 4 > u32::MAX as usize);
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    zip.start_file("observations.npy", opts).unwrap();
    let header = npy("<f4", &[rows, 17], &[]);
    zip.write_all(&header).unwrap();
    let zeros = vec![0u8; 1 << 20];
    let mut left = rows * 17 * 4;
    while left > 0 {
        let n = left.min(zeros.len());
        zip.write_all(&zeros[..n]).unwrap();
        left -= n;
    }
    for (key, bytes) in [
        ("actions", f32s(&[2, 2], &[0.0; 4])),
        ("rewards", f32s(&[2], &[0.0; 2])),
        ("terminals", bools(&[false, false])),
    ] {
        zip.start_file(format!("{key}.npy"), opts).unwrap();
        zip.write_all(&bytes).unwrap();
    }
    let path = temp_path(name);
    std::fs::write(&path, zip.finish().unwrap().into_inner()).unwrap();
    path
}

#[test]
fn an_npz_member_that_inflates_past_the_memory_budget_is_refused_before_it_is_read() {
    // 4 MB of observations from an archive of a few KB, against a 1 MB budget.
    let path = bomb_npz("bomb-small.npz", 60_000);
    assert!(std::fs::metadata(&path).unwrap().len() < 64 * 1024);
    let options = LoadOptions { max_memory: Some(1 << 20), ..LoadOptions::default() };
    let e = Dataset::load(&path, &options).unwrap_err();
    assert!(matches!(e, DatasetError::TooLarge { ref key, .. } if key == "observations"), "{e}");
    assert!(e.to_string().contains("bomb-small.npz"), "{e}");
    // With room for it, the same file reads (it is a valid file, only large).
    let roomy = LoadOptions { max_memory: Some(1 << 30), ..LoadOptions::default() };
    let e = Dataset::load(&path, &roomy).unwrap_err().to_string();
    assert!(e.contains("rows"), "only the row counts disagree now: {e}");
}

#[test]
fn a_gigabyte_bomb_under_a_memory_limit_is_a_typed_error_not_an_abort() {
    // The case at a smaller scale: an archive of about 1 MB whose observations inflate to
    // 1 GiB, read by `emo-train dataset-info` with its address space limited to 768 MB (a
    // limit the reader finds in /proc/self/limits). Before the budget the read grew a buffer
    // until the allocator failed and the process aborted.
    let path = bomb_npz("bomb-1g.npz", (1 << 30) / 68);
    assert!(std::fs::metadata(&path).unwrap().len() < 4 << 20);
    let out = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!(
            "ulimit -v 786432 && exec '{}' dataset-info '{}'",
            env!("CARGO_BIN_EXE_emo-train"),
            path.display()
        ))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "a clean error exit, not a signal: {err}");
    assert!(err.contains("'observations' holds") && err.contains("bomb-1g.npz"), "{err}");
}

#[test]
fn an_hdf5_dataset_past_the_memory_budget_is_refused_by_its_declared_size() {
    // HDF5 datasets declare their shape; a gzip-chunked one can inflate as an NPZ member can,
    // so the declared size is claimed before the chunks are read.
    let shared =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/hopper-random-5k.hdf5");
    let options = LoadOptions { max_memory: Some(100_000), ..LoadOptions::default() };
    let e = Dataset::load(&shared, &options).unwrap_err();
    assert!(matches!(e, DatasetError::TooLarge { .. }), "{e}");
    assert!(Dataset::load(&shared, &LoadOptions::default()).is_ok());
}

// ---------------------------------------------------------------------------------------------
// Values a key cannot mean

#[test]
fn flags_other_than_0_or_1_are_refused_with_their_row() {
    let t = table(10);
    // float flags of 0.0 / 1.0 (some D4RL v0 files) load as flags.
    let mut m = t.members();
    let as_f32 = |v: &[bool]| v.iter().map(|&b| f32::from(u8::from(b))).collect::<Vec<_>>();
    m.insert("terminals".into(), f32s(&[10], &as_f32(&t.term)));
    let d = load(&write_npz("float-flags.npz", &m, false)).unwrap();
    assert_eq!(d.episodes(), vec![0..10]);

    // 0.5 was read as true, ending an episode at row 3.
    let mut term = as_f32(&t.term);
    term[3] = 0.5;
    m.insert("terminals".into(), f32s(&[10], &term));
    let path = write_npz("half-flag.npz", &m, false);
    let err = load(&path).unwrap_err();
    let DatasetError::Value { key, row, value, .. } = &err else { panic!("{err:?}") };
    assert_eq!((key.as_str(), *row, value.as_str()), ("terminals", 3, "0.5"));
    let msg = message(&err, &path);
    assert!(msg.contains("'terminals' holds 0.5 at row 3 (element 3), expected a flag, 0 or 1"));

    // An integer 2, and NaN, likewise.
    let mut m = t.members();
    let ints: Vec<u8> =
        (0..10i64).map(|i| i64::from(i == 5) * 2).flat_map(i64::to_le_bytes).collect();
    m.insert("timeouts".into(), npy("<i8", &[10], &ints));
    let err = load(&write_npz("int-flag.npz", &m, false)).unwrap_err();
    assert!(
        matches!(&err, DatasetError::Value { key, row: 5, .. } if key == "timeouts"),
        "{err:?}"
    );
    let mut m = t.members();
    let mut nan = as_f32(&t.timeout);
    nan[0] = f32::NAN;
    m.insert("timeouts".into(), f32s(&[10], &nan));
    let err = load(&write_npz("nan-flag.npz", &m, false)).unwrap_err();
    assert!(matches!(&err, DatasetError::Value { row: 0, value, .. } if value == "NaN"), "{err:?}");
}

#[test]
fn a_float64_past_float32s_range_is_refused_not_read_as_infinity() {
    let t = table(10);
    let mut obs: Vec<f64> = t.obs.iter().map(|&x| f64::from(x)).collect();
    obs[2 * 3 + 1] = 1e39;
    let mut m = t.members();
    let bytes: Vec<u8> = obs.iter().flat_map(|x| x.to_le_bytes()).collect();
    m.insert("observations".into(), npy("<f8", &[10, 3], &bytes));
    let path = write_npz("f64-overflow.npz", &m, false);
    // Refused even where non-finite rows may be dropped: the file holds no infinity.
    let err = dropping(&path).unwrap_err();
    let DatasetError::Value { key, row, index, .. } = &err else { panic!("{err:?}") };
    assert_eq!((key.as_str(), *row, *index), ("observations", 2, 7));
    assert!(message(&err, &path).contains("within float32's range"));
}

#[test]
fn non_finite_simulator_state_is_refused_or_dropped_with_its_row() {
    let t = table(10);
    let mut qpos: Vec<f64> = (0..40).map(|i| i as f64 * 0.5).collect();
    qpos[4 * 4 + 2] = f64::NAN;
    let path = write_h5("qpos-nan.hdf5", with(d4rl_h5(&t), h5_f64("infos/qpos", &[10, 4], &qpos)));
    let err = load(&path).unwrap_err();
    match &err {
        DatasetError::NonFinite { count: 1, key, key_row: 4, .. } => assert_eq!(key, "infos/qpos"),
        other => panic!("{other:?}"),
    }
    message(&err, &path);
    let d = dropping(&path).unwrap();
    assert_eq!(d.len(), 9);
    assert!(d.qpos.unwrap().1.iter().all(|x| x.is_finite()));
}

#[test]
fn without_next_observations_an_episode_past_the_time_limit_is_cut_where_the_file_missed_it() {
    // 2,500 rows, timeouts given but none marked (D4RL's hopper-medium-v1 has none in 1M rows):
    // the resets at rows 1000 and 2000 are unmarked.
    let mut t = table(2500);
    t.timeout = vec![false; 2500];
    let mut m = t.members();
    m.remove("next_observations");
    let d = load(&write_npz("unmarked-resets.npz", &m, false)).unwrap();
    // Rows 999 and 1999 end their episodes (their s' unknown, so dropped), and the last row.
    assert_eq!(d.len(), 2497);
    assert_eq!(d.episodes(), vec![0..999, 999..1998, 1998..2497]);
    for i in 0..d.len() {
        assert_ne!(d.next_obs(i), &t.obs[1000 * 3..1001 * 3], "row {i}'s s' is a reset state");
    }
    let w = d.warnings.join("\n");
    assert!(w.contains("2 episodes run past 1000 steps with no terminal or timeout"), "{w}");

    // Episodes within the limit are left as the file marks them, with no such warning.
    let mut t = table(1500);
    t.timeout[700] = true;
    let mut m = t.members();
    m.remove("next_observations");
    let d = load(&write_npz("marked-resets.npz", &m, false)).unwrap();
    assert_eq!(d.episodes(), vec![0..700, 700..1498]);
    assert!(!d.warnings.join("\n").contains("run past"), "{:?}", d.warnings);
}

#[test]
fn a_minari_file_of_empty_episodes_says_so() {
    let empty = |g: &str| {
        H5::from([
            h5_f64(&format!("{g}/observations"), &[1, 3], &[0.0; 3]),
            h5_f32(&format!("{g}/actions"), &[0, 2], &[]),
            h5_f64(&format!("{g}/rewards"), &[0], &[]),
            h5_bool(&format!("{g}/terminations"), &[]),
            h5_bool(&format!("{g}/truncations"), &[]),
        ])
    };
    let mut datasets = empty("episode_0");
    datasets.extend(empty("episode_1"));
    let path = write_h5("minari-empty-episodes.hdf5", datasets);
    let err = load(&path).unwrap_err();
    assert!(matches!(err, DatasetError::Empty { .. }), "{err:?}");
    assert!(message(&err, &path).contains("2 episodes with no steps skipped"));
}

#[test]
fn float16_and_a_cut_npy_header_are_named_for_what_they_are() {
    let mut m = table(10).members();
    m.insert("observations".into(), npy("<f2", &[10, 3], &[0; 60]));
    let path = write_npz("f16.npz", &m, false);
    let err = load(&path).unwrap_err();
    assert!(matches!(&err, DatasetError::Dtype { key, .. } if key == "observations"), "{err:?}");
    assert!(message(&err, &path).contains("float16 is not read"));

    let mut m = table(10).members();
    m.insert("rewards".into(), b"\x93NUMPY\x02\x00\x10\x00".to_vec());
    let path = write_npz("npy-v2-cut.npz", &m, false);
    let err = load(&path).unwrap_err();
    assert!(matches!(&err, DatasetError::Npy { key, .. } if key == "rewards"), "{err:?}");
    assert!(message(&err, &path).contains("truncated"), "{err}");
}
