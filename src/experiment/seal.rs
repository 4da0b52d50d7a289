//! Checksums that let a checkpoint or a resumable state prove it is what was written: a
//! CRC-32 over its tensors (names, shapes and bytes, in name order) and over the JSON it
//! carries, and the hash of the configuration it was trained under. They are kept in the
//! safetensors file's own metadata, so a seal travels with the file it vouches for.
//!
//! CRC-32 (`crc32fast`, already built for the figures' PNG encoder) detects every error of up
//! to 32 bits in a row and any odd number of flipped bits: it is a guard against damage and
//! stray edits, not against someone forging a file (size bounds stop that from costing more
//! than an error message).

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use super::config::TrainConfig;
use super::user_error;

/// The metadata key of a resumable state's checksum (of its tensors and JSON).
pub const CHECKSUM_KEY: &str = "metaprl.crc32";
/// The metadata key of a resumable state's configuration hash.
pub const CONFIG_KEY: &str = "metaprl.config_crc32";

/// Tensors as (name, shape, little-endian bytes), every one f32.
pub type Tensors<'a> = Vec<(&'a str, &'a [usize], &'a [u8])>;

/// The checksum of `tensors` (in name order, whatever order they come in) and of `extra`.
pub fn digest(mut tensors: Tensors, extra: &[&[u8]]) -> String {
    tensors.sort_by(|a, b| a.0.cmp(b.0));
    let mut h = crc32fast::Hasher::new();
    for (name, shape, bytes) in tensors {
        h.update(name.as_bytes());
        h.update(&[0]);
        h.update(&(shape.len() as u64).to_le_bytes());
        for &d in shape {
            h.update(&(d as u64).to_le_bytes());
        }
        h.update(&(bytes.len() as u64).to_le_bytes());
        h.update(bytes);
    }
    for e in extra {
        h.update(&(e.len() as u64).to_le_bytes());
        h.update(e);
    }
    format!("{:08x}", h.finalize())
}

/// The checksum of the tensors of a parsed file (each f32: another dtype is refused by the
/// readers, and changes the checksum too), and of `extra`.
pub fn digest_file(file: &SafeTensors, extra: &[&[u8]]) -> String {
    let views: Vec<(String, Vec<usize>, &[u8])> = file
        .tensors()
        .into_iter()
        .map(|(name, t)| {
            // Another dtype is folded into the name, so it cannot pass as F32.
            let name = if t.dtype() == Dtype::F32 {
                name
            } else {
                format!("{name}\0{:?}", t.dtype())
            };
            (name, t.shape().to_vec(), t.data())
        })
        .collect();
    digest(
        views.iter().map(|(n, s, d)| (n.as_str(), s.as_slice(), *d)).collect(),
        extra,
    )
}

/// The checksum of some bytes (a sidecar).
pub fn digest_bytes(bytes: &[u8]) -> String {
    format!("{:08x}", crc32fast::hash(bytes))
}

/// The hash of a configuration: of its canonical TOML (what `train` writes as config.toml), so
/// that comments or spacing added to the file do not count as a change, any value does.
pub fn config_hash(cfg: &TrainConfig) -> String {
    digest_bytes(toml::to_string(cfg).expect("a config serialises").as_bytes())
}

/// The hash of the configuration in `dir/config.toml`, if there is one: `Err` if it is there
/// but is no run configuration.
pub fn config_hash_in(dir: &Path) -> Result<Option<String>, String> {
    let path = dir.join("config.toml");
    let text = match std::fs::read_to_string(&path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let cfg: TrainConfig =
        toml::from_str(&text).map_err(|e| format!("{}: not a run configuration: {e}", path.display()))?;
    Ok(Some(config_hash(&cfg)))
}

/// The metadata key of a checkpoint's seal: one key, so the weights file's header is the same
/// bytes in every process (safetensors writes its metadata map in the map's own order).
pub const CHECKPOINT_KEY: &str = "metaprl.seal";

/// What a checkpoint's seal holds.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckpointSeal {
    /// Of the tensors.
    weights_crc32: String,
    /// Of `policy.json`'s bytes.
    sidecar_crc32: String,
    /// Of the run's configuration, when the checkpoint was saved beside one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    config_crc32: Option<String>,
}

/// The metadata of a checkpoint's weights file: the checksum of its tensors and of the
/// sidecar `sidecar`, and the hash of `dir/config.toml` when it holds a run configuration.
pub fn checkpoint_seal(dir: &Path, tensors: Tensors, sidecar: &[u8]) -> HashMap<String, String> {
    sealed(dir, digest(tensors, &[]), sidecar)
}

fn sealed(dir: &Path, weights_crc32: String, sidecar: &[u8]) -> HashMap<String, String> {
    let seal = CheckpointSeal {
        weights_crc32,
        sidecar_crc32: digest_bytes(sidecar),
        config_crc32: config_hash_in(dir).ok().flatten(),
    };
    let json = serde_json::to_string(&seal).expect("a seal serialises");
    HashMap::from([(CHECKPOINT_KEY.to_string(), json)])
}

/// Verify the seal of the checkpoint in `dir` (weights file `bytes`, parsed as `file`, sidecar
/// `sidecar`). A weights file without any metadata is from before seals and is taken as it is.
pub fn verify_checkpoint(dir: &Path, bytes: &[u8], file: &SafeTensors, sidecar: &[u8]) -> anyhow::Result<()> {
    use super::checkpoint::{SIDECAR, WEIGHTS};
    let weights = dir.join(WEIGHTS);
    let damaged = |why: String| user_error(format!("{}: {why}", weights.display()));
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| damaged(e.to_string()))?;
    let Some(meta) = header.metadata() else {
        return Ok(());
    };
    let seal: CheckpointSeal = serde_json::from_str(get(meta, CHECKPOINT_KEY).map_err(&damaged)?)
        .map_err(|e| damaged(format!("its seal is damaged: {e}")))?;
    let have = digest_file(file, &[]);
    if have != seal.weights_crc32 {
        return Err(damaged(format!(
            "checksum {have}, saved as {}: the weights are damaged or were edited",
            seal.weights_crc32
        )));
    }
    let have = digest_bytes(sidecar);
    if have != seal.sidecar_crc32 {
        return Err(user_error(format!(
            "{}: checksum {have}, the checkpoint saved it as {}: the sidecar is damaged or was edited",
            dir.join(SIDECAR).display(),
            seal.sidecar_crc32
        )));
    }
    if let Some(saved) = &seal.config_crc32 {
        let config = dir.join("config.toml");
        match config_hash_in(dir).map_err(user_error)? {
            Some(now) if &now != saved => {
                return Err(user_error(format!(
                    "{}: changed since the policy in {} was trained (its settings hash to {now}, the \
                     policy's to {saved}): restore the file, or copy {SIDECAR} and {WEIGHTS} to a \
                     directory of their own to use the policy alone",
                    config.display(),
                    dir.display()
                )));
            }
            _ => {}
        }
    }
    Ok(())
}

/// Seal again the checkpoint in `dir` after its files were edited on purpose (tests of the
/// checks behind the seal, the fuzz targets): the same tensors, a seal of what the files hold now.
pub fn reseal_checkpoint(dir: &Path) -> anyhow::Result<()> {
    use super::checkpoint::{SIDECAR, WEIGHTS, write_atomically};
    let bytes = std::fs::read(dir.join(WEIGHTS))?;
    let sidecar = std::fs::read(dir.join(SIDECAR))?;
    let file = SafeTensors::deserialize(&bytes)?;
    let tensors = file.tensors();
    let views: Vec<(String, Vec<usize>, Vec<u8>, Dtype)> = tensors
        .iter()
        .map(|(n, t)| (n.clone(), t.shape().to_vec(), t.data().to_vec(), t.dtype()))
        .collect();
    let meta = sealed(dir, digest_file(&file, &[]), &sidecar);
    let out = views
        .iter()
        .map(|(n, s, b, d)| Ok((n.as_str(), safetensors::tensor::TensorView::new(*d, s.clone(), b)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    write_atomically(&dir.join(WEIGHTS), |p| {
        Ok(safetensors::serialize_to_file(out, Some(meta), p)?)
    })
}

/// A metadata map's value, or the reason it cannot be trusted.
pub fn get<'a>(meta: &'a HashMap<String, String>, key: &str) -> Result<&'a str, String> {
    meta.get(key)
        .map(String::as_str)
        .ok_or_else(|| format!("no '{key}' in its metadata: damaged, or not written by metaprl"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_digest_sees_every_part_and_not_the_order() {
        let (a, b) = ([1u8, 2, 3, 4], [5u8, 6, 7, 8]);
        let base = digest(vec![("a", &[1], &a), ("b", &[1], &b)], &[b"json"]);
        assert_eq!(base, digest(vec![("b", &[1], &b), ("a", &[1], &a)], &[b"json"]));
        let flipped = [1u8, 2, 3, 5];
        for other in [
            digest(vec![("a", &[1], &flipped), ("b", &[1], &b)], &[b"json"]),
            digest(vec![("a", &[1, 1], &a), ("b", &[1], &b)], &[b"json"]),
            digest(vec![("c", &[1], &a), ("b", &[1], &b)], &[b"json"]),
            digest(vec![("a", &[1], &a), ("b", &[1], &b)], &[b"jsoN"]),
        ] {
            assert_ne!(base, other);
        }
        assert_eq!(base.len(), 8);
    }
}
