//! What reading one dataset may allocate. A container says how large an array is before the
//! array is read (an NPY header's shape, an HDF5 dataspace); that size is claimed here first,
//! so a small file that declares or inflates to a huge array (a decompression bomb: a few MB of
//! deflated zeros can stand for gigabytes) is refused with a typed error instead of exhausting
//! memory. Buffers whose size comes from a file are reserved fallibly as well, so an allocator
//! that says no is an error too, never an abort.

use std::path::Path;

use super::DatasetError;

/// Bytes an array costs at the peak of reading, per stored byte: the inflated bytes, the
/// decoded elements and the packed `f32` tables, about four copies. The budget is about
/// refusing what cannot fit, not about accounting to the byte.
const DECODED_PER_STORED: u64 = 4;

/// The share of the memory this process may use that one dataset may take (all of it: the
/// point is to refuse before an allocation fails or the machine starts swapping).
const SHARE: u64 = 1;

/// The bytes left for the arrays of one dataset.
#[derive(Debug, Clone, Copy)]
pub(super) struct Budget {
    limit: u64,
    left: u64,
}

impl Budget {
    /// A budget of `limit` bytes, or, with none, what this process may use (the smaller of the
    /// memory the system has available and the address-space limit).
    pub fn new(limit: Option<u64>) -> Budget {
        let limit = limit.unwrap_or_else(|| usable_memory().map_or(u64::MAX, |m| m / SHARE));
        Budget { limit, left: limit }
    }

    /// Claims what an array of `stored` bytes costs once decoded, or refuses it naming `key`.
    pub fn claim(&mut self, file: &Path, key: &str, stored: u64) -> Result<(), DatasetError> {
        let cost = stored.saturating_mul(DECODED_PER_STORED);
        if cost > self.left {
            return Err(DatasetError::TooLarge {
                file: file.into(),
                key: key.into(),
                bytes: stored,
                limit: self.limit / DECODED_PER_STORED,
            });
        }
        self.left -= cost;
        Ok(())
    }
}

/// A byte buffer of `capacity` reserved fallibly: `Err` where the allocator refuses.
pub(super) fn buffer(file: &Path, key: &str, capacity: usize) -> Result<Vec<u8>, DatasetError> {
    let mut v = Vec::new();
    v.try_reserve_exact(capacity).map_err(|_| DatasetError::TooLarge {
        file: file.into(),
        key: key.into(),
        bytes: capacity as u64,
        limit: 0,
    })?;
    Ok(v)
}

/// The memory this process may use: `MemAvailable` and the soft address-space limit (Linux's
/// `/proc`; `None` elsewhere, where only the fallible reservations guard).
fn usable_memory() -> Option<u64> {
    let available = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        let line = t.lines().find(|l| l.starts_with("MemAvailable:"))?;
        let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb.saturating_mul(1024))
    });
    let address_space = std::fs::read_to_string("/proc/self/limits").ok().and_then(|t| {
        let line = t.lines().find(|l| l.starts_with("Max address space"))?;
        line.split_whitespace().nth(3)?.parse::<u64>().ok()
    });
    match (available, address_space) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn claims_add_up_and_the_refusal_names_the_key() {
        let mut b = Budget::new(Some(400));
        b.claim(Path::new("f.npz"), "actions", 50).unwrap();
        b.claim(Path::new("f.npz"), "rewards", 40).unwrap();
        let e = b.claim(Path::new("f.npz"), "observations", 20).unwrap_err().to_string();
        assert!(e.contains("f.npz") && e.contains("observations") && e.contains("20 bytes"), "{e}");
        assert!(Budget::new(None).limit > 1 << 20, "this machine has more than a MB to give");
    }
}
