//! The `.emo` file, format versions 1 and 2: its types, and encode/decode with postcard.
//!
//! Layout on disk:
//!
//! ```text
//! MAGIC (8 bytes) | version (u16, little-endian) | postcard(EmoFile body) | CRC-32 (u32, LE)
//! ```
//!
//! The magic and version come first and outside postcard so that a reader can refuse another
//! version before trying to parse a body it does not understand. The CRC-32 (IEEE) covers every
//! byte before it: a bit flipped in flash or in transit is caught at load instead of turning into
//! a model that answers wrongly.
//!
//! Weights are stored as little-endian byte strings and *borrowed* from the input slice
//! ([`F32s`], [`Weights`]): loading copies nothing, so a model can live in an `include_bytes!`
//! in flash. The two versions have one body layout and differ in one thing: in version 1 every
//! value is `f32`; in version 2 the dense layers' weight matrices are bfloat16 (the upper half
//! of an `f32`, rounded to nearest even), everything else (biases, statistics, bounds) still
//! `f32`. Half the bytes of a network's weights is half the memory a query streams through,
//! which is what bounds a batch-1 query's time; the answers move by bf16's rounding (at most
//! 2^-8 relative per weight; docs/format.md states the measured effect).
//! Dense layers store their weight row-major as `[fan_in][fan_out]` (`y = x W + b`): the layout
//! the forward kernels stream through, one input at a time, with the outputs in registers.
//!
//! Decoding here only parses; [`crate::validate`] checks that the parts fit together, and
//! [`crate::Model::load`] does both.

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::error::{Error, Part};
use crate::limits::{MAX_FILE_LEN, MAX_LAYERS};
use crate::task::Task;

/// Refuses a length no valid file has (more than [`MAX_FILE_LEN`] bytes): what
/// [`EmoFile::decode`] checks before the checksum, for callers that can check a length before
/// they hold (or copy) the bytes.
pub fn check_file_len(len: usize) -> Result<(), Error> {
    if len > MAX_FILE_LEN {
        return Err(Error::TooLarge {
            part: Part::File,
            what: "length in bytes",
            max: MAX_FILE_LEN,
            found: len,
        });
    }
    Ok(())
}

/// The first eight bytes of every `.emo` file (PNG-style: non-ASCII first byte, CR-LF, EOF).
pub const MAGIC: [u8; 8] = *b"\x89EMO\r\n\x1a\n";
/// The format version of a file whose values are all `f32` (the only kind before version 2).
pub const FORMAT_VERSION: u16 = 1;
/// The format version of a file whose dense-layer weights are bfloat16; the newest this
/// library reads.
pub const FORMAT_VERSION_BF16: u16 = 2;
/// Bytes before the postcard body: magic and version.
pub const HEADER_LEN: usize = MAGIC.len() + 2;
/// Bytes after the postcard body: the CRC-32.
pub const CHECKSUM_LEN: usize = 4;

/// A borrowed array of little-endian `f32`, straight from the file bytes.
///
/// The bytes need not be aligned; the length in bytes is checked against the shape the rest of
/// the file implies by validation (a length that is not a multiple of 4 never validates).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct F32s<'a> {
    bytes: &'a [u8],
}

impl<'a> F32s<'a> {
    /// Wraps little-endian `f32` bytes (as written by [`f32::to_le_bytes`]).
    pub const fn from_le_bytes(bytes: &'a [u8]) -> Self {
        F32s { bytes }
    }

    /// The raw bytes.
    pub const fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Number of whole `f32` values.
    pub const fn len(&self) -> usize {
        self.bytes.len() / 4
    }

    /// Whether there are no whole values.
    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i`, or `None` past the end.
    #[inline]
    pub fn get(&self, i: usize) -> Option<f32> {
        let chunk = self.bytes.get(4 * i..4 * i + 4)?;
        let mut b = [0u8; 4];
        b.copy_from_slice(chunk);
        Some(f32::from_le_bytes(b))
    }

    /// Iterates over the whole values.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = f32> + 'a {
        self.bytes.as_chunks::<4>().0.iter().map(|b| f32::from_le_bytes(*b))
    }

    /// Index of the first NaN or infinite value.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.iter().position(|v| !v.is_finite())
    }
}

impl core::fmt::Debug for F32s<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "F32s[{}]", self.len())
    }
}

impl Serialize for F32s<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.bytes)
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for F32s<'a> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // Borrowed bytes only: that is what makes loading copy-free.
        let bytes: &'de [u8] = Deserialize::deserialize(d)?;
        Ok(F32s { bytes })
    }
}

/// How a dense layer's weight values are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightType {
    /// Little-endian `f32`, 4 bytes a value (format version 1).
    F32,
    /// Little-endian bfloat16, 2 bytes a value: the upper 16 bits of the `f32` (format
    /// version 2).
    Bf16,
}

impl WeightType {
    /// Bytes a value.
    pub const fn size(self) -> usize {
        match self {
            WeightType::F32 => 4,
            WeightType::Bf16 => 2,
        }
    }

    /// The `f32` that the [`WeightType::size`] little-endian bytes in `c` stand for.
    #[inline]
    fn value(self, c: &[u8]) -> f32 {
        match self {
            WeightType::F32 => f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            WeightType::Bf16 => bf16_to_f32(u16::from_le_bytes([c[0], c[1]])),
        }
    }

    /// `x` as this type's little-endian bytes (bf16: nearest, ties to even), into `c`.
    #[inline]
    fn store(self, x: f32, c: &mut [u8]) {
        match self {
            WeightType::F32 => c.copy_from_slice(&x.to_le_bytes()),
            WeightType::Bf16 => c.copy_from_slice(&f32_to_bf16(x).to_le_bytes()),
        }
    }
}

/// A borrowed dense-layer weight matrix, straight from the file bytes, in the file's
/// [`WeightType`]. A body parses every weight as `f32`; [`EmoFile::decode`] marks them bf16
/// when the file's version says so, so a `Weights` never exists in a type its file did not
/// declare.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Weights<'a> {
    bytes: &'a [u8],
    kind: WeightType,
}

impl<'a> Weights<'a> {
    /// Wraps little-endian values of `kind`.
    pub const fn from_le_bytes(bytes: &'a [u8], kind: WeightType) -> Self {
        Weights { bytes, kind }
    }

    /// The raw bytes.
    pub const fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// How the values are stored.
    pub const fn kind(&self) -> WeightType {
        self.kind
    }

    /// Number of whole values.
    pub const fn len(&self) -> usize {
        self.bytes.len() / self.kind.size()
    }

    /// Whether there are no whole values.
    pub const fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `i` as `f32` (a bf16 value widens exactly), or `None` past the end.
    #[inline]
    pub fn get(&self, i: usize) -> Option<f32> {
        let n = self.kind.size();
        Some(self.kind.value(self.bytes.get(n * i..n * i + n)?))
    }

    /// Iterates over the whole values, as `f32`.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = f32> + 'a {
        let kind = self.kind;
        self.bytes.chunks_exact(kind.size()).map(move |c| kind.value(c))
    }

    /// Index of the first NaN or infinite value.
    pub fn first_non_finite(&self) -> Option<usize> {
        self.iter().position(|v| !v.is_finite())
    }
}

impl<'a> From<F32s<'a>> for Weights<'a> {
    /// `f32` weights (format version 1).
    fn from(v: F32s<'a>) -> Self {
        Weights { bytes: v.as_bytes(), kind: WeightType::F32 }
    }
}

impl core::fmt::Debug for Weights<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "Weights<{:?}>[{}]", self.kind, self.len())
    }
}

impl Serialize for Weights<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.bytes)
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for Weights<'a> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let bytes: &'de [u8] = Deserialize::deserialize(d)?;
        Ok(Weights { bytes, kind: WeightType::F32 })
    }
}

/// The bfloat16 nearest to `x` (ties to even), as its bits: what a version 2 file stores.
pub fn f32_to_bf16(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        return ((bits >> 16) as u16) | 0x40; // a quiet NaN stays a NaN
    }
    let round = 0x7fff + ((bits >> 16) & 1);
    (bits.wrapping_add(round) >> 16) as u16
}

/// The `f32` a bfloat16 stands for (exact).
#[inline]
pub fn bf16_to_f32(b: u16) -> f32 {
    f32::from_bits(u32::from(b) << 16)
}

/// The nonlinearity between hidden layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Activation {
    /// `x * sigmoid(x)`, the MOPO-family dynamics network's choice.
    Swish,
    /// `max(x, 0)`, the SAC networks' choice.
    Relu,
}

/// A dense layer `y = x W + b`, `W` row-major `[fan_in][fan_out]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Layer<'a> {
    /// Inputs.
    pub fan_in: u32,
    /// Outputs.
    pub fan_out: u32,
    /// `fan_in * fan_out` values, row-major `[fan_in][fan_out]`.
    #[serde(borrow)]
    pub weight: Weights<'a>,
    /// `fan_out` values.
    #[serde(borrow)]
    pub bias: F32s<'a>,
}

impl Layer<'_> {
    /// Weights and biases.
    pub fn parameter_count(&self) -> usize {
        self.weight.len() + self.bias.len()
    }
}

/// Per-input z-scoring `(x - mean) / std`, with statistics of the training split.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalisation<'a> {
    /// One value per input.
    #[serde(borrow)]
    pub mean: F32s<'a>,
    /// One positive value per input.
    #[serde(borrow)]
    pub std: F32s<'a>,
}

/// The Gaussian dynamics network: `[s, a] -> (mu, log Sigma)` of `[delta s, y]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dynamics<'a> {
    /// State dimension `d`.
    pub obs_dim: u16,
    /// Action dimension.
    pub act_dim: u16,
    /// Between trunk layers.
    pub activation: Activation,
    /// On the input `[s, a]` (length `obs_dim + act_dim`).
    #[serde(borrow)]
    pub input_norm: Normalisation<'a>,
    /// The shared hidden layers; the activation follows each.
    #[serde(borrow)]
    pub trunk: heapless::Vec<Layer<'a>, MAX_LAYERS>,
    /// `mu`: `d + 1` outputs, `[delta s, y]`.
    #[serde(borrow)]
    pub mean_head: Layer<'a>,
    /// Raw log-variance, `d + 1` outputs, soft-clamped into the bounds below.
    #[serde(borrow)]
    pub log_var_head: Layer<'a>,
    /// Lower soft bound of the log-variance, one per output.
    #[serde(borrow)]
    pub log_var_min: F32s<'a>,
    /// Upper soft bound, `ln(Sigma_max)`, one per output.
    #[serde(borrow)]
    pub log_var_max: F32s<'a>,
}

impl Dynamics<'_> {
    /// Outputs of each head: `d + 1`.
    pub fn out_dim(&self) -> usize {
        usize::from(self.obs_dim) + 1
    }

    /// Weights and biases of the whole network.
    pub fn parameter_count(&self) -> usize {
        self.trunk.iter().map(Layer::parameter_count).sum::<usize>()
            + self.mean_head.parameter_count()
            + self.log_var_head.parameter_count()
    }
}

/// How `u(s, a)` is computed from the predicted diagonal covariance.
///
/// The serde names (`trace`, `det`) are what the trainer's TOML configs say; the `.emo` body
/// (postcard) stores the variant's index, so they do not touch the format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PenaltyKind {
    /// `sqrt(tr Sigma)`: section 3.3 and algorithm 1; the default.
    Trace,
    /// `sqrt(det Sigma)`: algorithm 3 and appendix A.1, computed in log space.
    Det,
}

/// The reward penalty `r~ = r - lambda * u(s, a)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Penalty {
    /// Trace or determinant.
    pub kind: PenaltyKind,
    /// `lambda >= 0`.
    pub lambda: f32,
}

/// What the last output `y` of the mean head means, and how the reward follows from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum RewardRule {
    /// `y` is the reward itself (the generic mode).
    Learned,
    /// `y` is the task's forward velocity; the reward is the task's formula (the paper's choice
    /// for MuJoCo, see [`Task::reward`]).
    Velocity(Task),
}

/// When a predicted step ends the episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum TerminationRule {
    /// The task's termination function on the predicted next observation ([`Task::terminated`]).
    Task(Task),
    /// Never, except when some `|s'_i| >= max_abs` or `s'` is not finite.
    Generic {
        /// A state this large is treated as a model blow-up.
        max_abs: f32,
    },
}

/// The semantics of the pessimistic MDP that the network alone does not give.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rules {
    /// `u(s, a)` and lambda.
    pub penalty: Penalty,
    /// From `y` to reward.
    pub reward: RewardRule,
    /// From `s'` to done.
    pub termination: TerminationRule,
}

/// A deterministic SAC actor: `a = low + (tanh(mu(s)) + 1) / 2 * (high - low)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Policy<'a> {
    /// Between trunk layers.
    pub activation: Activation,
    /// Optional z-scoring of the observation before the trunk.
    #[serde(borrow)]
    pub obs_norm: Option<Normalisation<'a>>,
    /// Hidden layers; the activation follows each.
    #[serde(borrow)]
    pub trunk: heapless::Vec<Layer<'a>, MAX_LAYERS>,
    /// The mean of the tanh-Gaussian, `act_dim` outputs.
    #[serde(borrow)]
    pub mean_head: Layer<'a>,
    /// Lower action bound per dimension.
    #[serde(borrow)]
    pub action_low: F32s<'a>,
    /// Upper action bound per dimension.
    #[serde(borrow)]
    pub action_high: F32s<'a>,
}

impl Policy<'_> {
    /// Weights and biases of the actor.
    pub fn parameter_count(&self) -> usize {
        self.trunk.iter().map(Layer::parameter_count).sum::<usize>()
            + self.mean_head.parameter_count()
    }
}

/// Where a file came from, so that a deployed model can be traced to its run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Provenance<'a> {
    /// The program and version that wrote the file (`"emo-train 0.1.0"`).
    pub trainer: &'a str,
    /// The dataset's file name.
    pub dataset: &'a str,
    /// The dataset's SHA-256, hex.
    pub dataset_sha256: &'a str,
    /// The run's seed.
    pub seed: u64,
    /// The full resolved training configuration (TOML).
    pub config: &'a str,
}

/// Everything a `.emo` file holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmoFile<'a> {
    /// The Gaussian dynamics network.
    #[serde(borrow)]
    pub dynamics: Dynamics<'a>,
    /// Penalty, reward and termination.
    pub rules: Rules,
    /// The policy, once one is trained.
    #[serde(borrow)]
    pub policy: Option<Policy<'a>>,
    /// Where it came from.
    #[serde(borrow)]
    pub provenance: Provenance<'a>,
}

impl<'a> EmoFile<'a> {
    /// Every dense layer: the dynamics' trunk and heads, then the policy's.
    pub fn layers(&self) -> impl Iterator<Item = &Layer<'a>> {
        let d = &self.dynamics;
        let policy = self.policy.iter().flat_map(|p| p.trunk.iter().chain([&p.mean_head]));
        d.trunk.iter().chain([&d.mean_head, &d.log_var_head]).chain(policy)
    }

    fn layers_mut(&mut self) -> impl Iterator<Item = &mut Layer<'a>> {
        let d = &mut self.dynamics;
        let policy =
            self.policy.iter_mut().flat_map(|p| p.trunk.iter_mut().chain([&mut p.mean_head]));
        d.trunk.iter_mut().chain([&mut d.mean_head, &mut d.log_var_head]).chain(policy)
    }

    /// The format version this file is written as: [`FORMAT_VERSION`] when every weight is
    /// `f32`, [`FORMAT_VERSION_BF16`] when every weight is bf16. A file mixing the two has no
    /// version (the header says how all of a file's weights are stored).
    pub fn format_version(&self) -> Result<u16, Error> {
        let mut kinds = self.layers().map(|l| l.weight.kind());
        let first = kinds.next().unwrap_or(WeightType::F32);
        if kinds.any(|k| k != first) {
            return Err(Error::InvalidValue {
                part: Part::File,
                reason: "mixes f32 and bf16 weights (a file's weights are all one type)",
            });
        }
        Ok(match first {
            WeightType::F32 => FORMAT_VERSION,
            WeightType::Bf16 => FORMAT_VERSION_BF16,
        })
    }

    /// Bytes of scratch [`EmoFile::with_weight_type`] needs for `kind`: its size a weight.
    pub fn weights_scratch_len(&self, kind: WeightType) -> usize {
        self.layers().map(|l| kind.size() * l.weight.len()).sum()
    }

    /// This file with every dense layer's weights stored as `kind`, written into `scratch`, at
    /// least [`EmoFile::weights_scratch_len`] bytes: bf16 rounds each weight to nearest, ties to
    /// even ([`f32_to_bf16`]), what format version 2 stores; `f32` widens exactly, so a bf16
    /// file comes back as the version 1 file of the same values. Biases, statistics and bounds
    /// stay `f32`. No allocation, so a device can narrow a file it received.
    pub fn with_weight_type<'c>(
        &self,
        kind: WeightType,
        scratch: &'c mut [u8],
    ) -> Result<EmoFile<'c>, Error>
    where
        'a: 'c,
    {
        let needed = self.weights_scratch_len(kind);
        if scratch.len() < needed {
            return Err(Error::BufferTooSmall { needed, found: scratch.len() });
        }
        let mut out: EmoFile<'c> = self.clone();
        let mut rest = scratch;
        for layer in out.layers_mut() {
            let (chunk, tail) =
                core::mem::take(&mut rest).split_at_mut(kind.size() * layer.weight.len());
            for (c, v) in chunk.chunks_exact_mut(kind.size()).zip(layer.weight.iter()) {
                kind.store(v, c);
            }
            layer.weight = Weights::from_le_bytes(chunk, kind);
            rest = tail;
        }
        Ok(out)
    }

    /// [`EmoFile::weights_scratch_len`] for bf16.
    pub fn bf16_scratch_len(&self) -> usize {
        self.weights_scratch_len(WeightType::Bf16)
    }

    /// [`EmoFile::with_weight_type`] to bf16: the file as format version 2 stores it.
    pub fn to_bf16<'c>(&self, scratch: &'c mut [u8]) -> Result<EmoFile<'c>, Error>
    where
        'a: 'c,
    {
        self.with_weight_type(WeightType::Bf16, scratch)
    }

    /// Bytes [`EmoFile::encode`] writes.
    pub fn encoded_len(&self) -> Result<usize, Error> {
        let body = postcard::serialize_with_flavor(self, postcard::ser_flavors::Size::default())?;
        Ok(HEADER_LEN + body + CHECKSUM_LEN)
    }

    /// Encodes into the caller's buffer (no allocation) and returns the written prefix.
    pub fn encode<'b>(&self, buf: &'b mut [u8]) -> Result<&'b mut [u8], Error> {
        let needed = self.encoded_len()?;
        if buf.len() < needed {
            return Err(Error::BufferTooSmall { needed, found: buf.len() });
        }
        let version = self.format_version()?;
        let (header, rest) = buf.split_at_mut(HEADER_LEN);
        header[..MAGIC.len()].copy_from_slice(&MAGIC);
        header[MAGIC.len()..].copy_from_slice(&version.to_le_bytes());
        let body_len = postcard::to_slice(self, rest)?.len();
        let end = HEADER_LEN + body_len;
        let crc = crc32(&buf[..end]);
        buf[end..end + CHECKSUM_LEN].copy_from_slice(&crc.to_le_bytes());
        Ok(&mut buf[..end + CHECKSUM_LEN])
    }

    /// Parses a file, borrowing its weights from `bytes`. Checks magic, version, length (at most
    /// [`MAX_FILE_LEN`]), checksum and the encoding, not whether the parts fit together: use
    /// [`crate::Model::load`] for that.
    pub fn decode(bytes: &'a [u8]) -> Result<Self, Error> {
        let min = HEADER_LEN + CHECKSUM_LEN;
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            let mut found = [0u8; 8];
            let n = bytes.len().min(8);
            found[..n].copy_from_slice(&bytes[..n]);
            if n < 8 && MAGIC.starts_with(&bytes[..n]) {
                return Err(Error::Truncated { needed: min, found: bytes.len() });
            }
            return Err(Error::BadMagic { found });
        }
        if bytes.len() < min {
            return Err(Error::Truncated { needed: min, found: bytes.len() });
        }
        let version = u16::from_le_bytes([bytes[MAGIC.len()], bytes[MAGIC.len() + 1]]);
        if version != FORMAT_VERSION && version != FORMAT_VERSION_BF16 {
            return Err(Error::UnsupportedVersion {
                found: version,
                supported: FORMAT_VERSION_BF16,
            });
        }
        // No valid file is longer: refuse before the checksum walks over gigabytes.
        check_file_len(bytes.len())?;
        let (covered, stored) = bytes.split_at(bytes.len() - CHECKSUM_LEN);
        let stored = u32::from_le_bytes([stored[0], stored[1], stored[2], stored[3]]);
        let computed = crc32(covered);
        if stored != computed {
            return Err(Error::Checksum { stored, computed });
        }
        let (mut file, rest) = postcard::take_from_bytes::<EmoFile<'a>>(&covered[HEADER_LEN..])?;
        if !rest.is_empty() {
            return Err(Error::TrailingBytes { count: rest.len() });
        }
        if version == FORMAT_VERSION_BF16 {
            for layer in file.layers_mut() {
                layer.weight.kind = WeightType::Bf16;
            }
        }
        Ok(file)
    }
}

/// CRC-32 (IEEE 802.3, reflected, as zlib and PNG), table-driven.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc = CRC_TABLE[((crc ^ u32::from(b)) & 0xff) as usize] ^ (crc >> 8);
    }
    !crc
}

const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};
