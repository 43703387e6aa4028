//! Helpers shared by the fuzz targets: resealing checksums so that mutations get past them, and
//! the invariants every successfully loaded dataset must satisfy.

use std::io::Read;

use emo_core::format::crc32;

/// Whether `EMO_FUZZ_VERBOSE` is set: the targets then print what each input did (loaded or the
/// error), e.g. to check that the seeds load: `EMO_FUZZ_VERBOSE=1 ./target -runs=0 seeds/...`.
pub fn verbose() -> bool {
    static VERBOSE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *VERBOSE.get_or_init(|| std::env::var_os("EMO_FUZZ_VERBOSE").is_some())
}

/// Rewrites the last 4 bytes of a `.emo` file with the CRC-32 of everything before them (what
/// `EmoFile::encode` writes); shorter inputs are left alone.
pub fn reseal_emo(bytes: &mut [u8]) {
    if let Some(body_len) = bytes.len().checked_sub(4) {
        let crc = crc32(&bytes[..body_len]);
        bytes[body_len..].copy_from_slice(&crc.to_le_bytes());
    }
}

/// Most bytes a resealed deflate member is inflated to (longer ones keep their CRC).
const MAX_INFLATE: u64 = 16 << 20;

/// Recomputes the CRC-32 of every member of a ZIP archive (stored or deflated) and writes it
/// into the member's central-directory entry and local header, so that mutations of the `.npy`
/// members reach the NPY parser instead of stopping at the zip crate's CRC check.
///
/// Lenient by design: every central-directory signature (`PK\x01\x02`) in the buffer is tried,
/// ZIP64 sizes and offsets are followed, and anything that does not parse is skipped.
pub fn reseal_zip(bytes: &mut [u8]) {
    let mut at = 0;
    while let Some(pos) = find(&bytes[at..], b"PK\x01\x02") {
        let cd = at + pos;
        if let Some((crc_fields, crc)) = member_crc(bytes, cd) {
            for f in crc_fields {
                bytes[f..f + 4].copy_from_slice(&crc.to_le_bytes());
            }
        }
        at = cd + 4;
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

fn u16_at(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(b.get(at..at.checked_add(2)?)?.try_into().ok()?))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(at..at.checked_add(4)?)?.try_into().ok()?))
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(b.get(at..at.checked_add(8)?)?.try_into().ok()?))
}

/// The CRC fields (central and local) of the member whose central-directory entry is at `cd`,
/// and the CRC its data should have.
fn member_crc(b: &[u8], cd: usize) -> Option<([usize; 2], u32)> {
    let method = u16_at(b, cd + 10)?;
    let mut csize = u64::from(u32_at(b, cd + 20)?);
    let mut uncompressed = u64::from(u32_at(b, cd + 24)?);
    let name_len = usize::from(u16_at(b, cd + 28)?);
    let extra_len = usize::from(u16_at(b, cd + 30)?);
    let mut local = u64::from(u32_at(b, cd + 42)?);
    // ZIP64 extended information (0x0001): the 8-byte values of the fields set to 0xFFFFFFFF,
    // in the order uncompressed size, compressed size, local header offset.
    let extra_start = cd + 46 + name_len;
    let extra = b.get(extra_start..extra_start.checked_add(extra_len)?)?;
    let mut i = 0;
    while i + 4 <= extra.len() {
        let (id, len) = (u16_at(extra, i)?, usize::from(u16_at(extra, i + 2)?));
        if id == 1 {
            let mut f = i + 4;
            for field in [&mut uncompressed, &mut csize, &mut local] {
                if *field == 0xFFFF_FFFF && f + 8 <= i + 4 + len {
                    *field = u64_at(extra, f)?;
                    f += 8;
                }
            }
        }
        i += 4 + len;
    }
    let local = usize::try_from(local).ok()?;
    if b.get(local..local + 4)? != b"PK\x03\x04" {
        return None;
    }
    let data =
        local + 30 + usize::from(u16_at(b, local + 26)?) + usize::from(u16_at(b, local + 28)?);
    let data = b.get(data..data.checked_add(usize::try_from(csize).ok()?)?)?;
    let crc = match method {
        0 => crc32(data),
        8 => {
            let mut out = Vec::new();
            flate2::read::DeflateDecoder::new(data).take(MAX_INFLATE).read_to_end(&mut out).ok()?;
            crc32(&out)
        }
        _ => return None,
    };
    Some(([cd + 16, local + 14], crc))
}

/// The memory budget the dataset targets give the readers ([`LoadOptions::max_memory`]): with
/// it, no array a reader accepts can need a single allocation near libFuzzer's
/// `-malloc_limit_mb=1024`, so one over that is a finding (the budget missed a path), not a
/// large but legitimate file. (`None`, the default, is the machine's available memory.)
///
/// [`LoadOptions::max_memory`]: emo_train::dataset::LoadOptions
#[cfg(feature = "train")]
pub const MAX_MEMORY: u64 = 512 << 20;

/// Load options for a fuzz input: chosen from a hash of its bytes, so that each input always
/// gets the same ones (a crash reproduces) while the corpus covers all of them.
#[cfg(feature = "train")]
pub fn load_options(data: &[u8]) -> emo_train::dataset::LoadOptions {
    let h = crc32(data);
    emo_train::dataset::LoadOptions {
        drop_nonfinite: h & 1 == 1,
        max_episode_steps: match (h >> 1) & 3 {
            0 => Some(((h >> 3) % 8) as usize),
            1 => Some(1 + ((h >> 3) % 1000) as usize),
            _ => None,
        },
        max_memory: Some(MAX_MEMORY),
        ..Default::default()
    }
}

/// Loads `bytes` as `file_name` with [`Dataset::from_bytes`](emo_train::dataset::Dataset) and,
/// when it loads, checks the invariants the type documents and queries every accessor. Errors
/// are fine; panics (here or in the reader) are findings.
#[cfg(feature = "train")]
pub fn load_and_check(file_name: &str, bytes: Vec<u8>, options: &emo_train::dataset::LoadOptions) {
    use emo_train::dataset::Dataset;

    let ds = match Dataset::from_bytes(file_name, bytes, options) {
        Ok(ds) => ds,
        Err(e) => {
            if verbose() {
                eprintln!("refused: {e}");
            }
            return;
        }
    };
    let n = ds.len();
    assert!(n > 0, "a loaded dataset is never empty");
    assert_eq!(ds.observations.len(), n * ds.obs_dim, "observations length");
    assert_eq!(ds.next_observations.len(), n * ds.obs_dim, "next_observations length");
    assert_eq!(ds.actions.len(), n * ds.act_dim, "actions length");
    assert_eq!(ds.terminals.len(), n, "terminals length");
    assert_eq!(ds.timeouts.len(), n, "timeouts length");
    for (name, state) in [("qpos", &ds.qpos), ("qvel", &ds.qvel)] {
        if let Some((dim, values)) = state {
            assert_eq!(values.len(), n * dim, "{name} length");
            assert!(values.iter().all(|v| v.is_finite()), "non-finite {name} in a loaded dataset");
        }
    }
    for (name, values) in [
        ("observations", &ds.observations),
        ("actions", &ds.actions),
        ("rewards", &ds.rewards),
        ("next_observations", &ds.next_observations),
    ] {
        assert!(values.iter().all(|v| v.is_finite()), "non-finite {name} in a loaded dataset");
    }
    let episodes = ds.episodes();
    assert_eq!(episodes.iter().map(|r| r.len()).sum::<usize>(), n, "episodes cover every row");
    let _ = (ds.obs(n - 1), ds.act(n - 1), ds.next_obs(n - 1));
    let _ = ds.summary();
    let _ = emo_train::dataset::describe(&ds);
    if verbose() {
        eprintln!("loaded: {}", ds.summary());
    }
}
