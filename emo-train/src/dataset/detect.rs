//! Which container a file is, from its first bytes (the extension only explains a refusal):
//! HDF5 has an 8-byte signature at offset 0 or, after a user block, at 512, 1024, 2048, ...;
//! an NPZ is a ZIP archive (`PK\x03\x04`, or `PK\x05\x06` when empty).

use std::path::Path;

use super::DatasetError;

const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

/// The two containers this module reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Container {
    Hdf5,
    Zip,
}

pub(super) fn sniff(file: &Path, bytes: &[u8]) -> Result<Container, DatasetError> {
    if hdf5_signature_at(bytes, 0) {
        return Ok(Container::Hdf5);
    }
    if bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(b"PK\x05\x06") {
        return Ok(Container::Zip);
    }
    let mut offset = 512;
    while offset + HDF5_SIGNATURE.len() <= bytes.len() {
        if hdf5_signature_at(bytes, offset) {
            return Ok(Container::Hdf5);
        }
        offset *= 2;
    }
    let ext = file.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    let claimed = match ext.as_str() {
        "hdf5" | "h5" | "he5" => "the extension says HDF5 but the file has no HDF5 signature",
        "npz" => "the extension says NPZ but the file is not a ZIP archive",
        _ => "neither an HDF5 signature nor a ZIP header",
    };
    let head: Vec<String> = bytes.iter().take(8).map(|b| format!("{b:02x}")).collect();
    Err(DatasetError::UnknownFormat {
        file: file.into(),
        reason: format!("{claimed} ({} bytes, starting {})", bytes.len(), head.join(" ")),
    })
}

fn hdf5_signature_at(bytes: &[u8], offset: usize) -> bool {
    bytes.get(offset..offset + HDF5_SIGNATURE.len()) == Some(HDF5_SIGNATURE.as_slice())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signatures() {
        let p = Path::new("x.hdf5");
        assert_eq!(sniff(p, b"\x89HDF\r\n\x1a\n....").unwrap(), Container::Hdf5);
        let mut user_block = vec![0u8; 512];
        user_block.extend_from_slice(HDF5_SIGNATURE);
        assert_eq!(sniff(p, &user_block).unwrap(), Container::Hdf5);
        assert_eq!(sniff(Path::new("x.npz"), b"PK\x03\x04rest").unwrap(), Container::Zip);
        let err = sniff(p, b"not a dataset").unwrap_err();
        assert!(err.to_string().contains("the extension says HDF5"), "{err}");
    }
}
