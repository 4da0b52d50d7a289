//! Checkpoints: `policy.safetensors` (every actor and critic variable, by name) and a JSON
//! sidecar `policy.json` naming the env, method, sizes, step count and how to rebuild the policy.
//! Files are written to a temporary name and renamed, so an interrupted save never leaves a
//! half-written checkpoint in place of a good one. The weights file's metadata seals both files
//! and the run's configuration ([`seal`]); loading verifies the seal and refuses non-finite
//! weights.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};

pub use super::simplify::SimplifyRecord;
use super::{seal, user_error};
use crate::env::{Env, EnvSpec};
use crate::nn::ParamSet;
pub use crate::policy::program::InputClip;
pub use crate::policy::program::ir::Reading;
use crate::policy::spec::{AnyActor, PolicySpec, build, check_hidden};
use crate::policy::{Actor, Critic};

pub const WEIGHTS: &str = "policy.safetensors";
/// The actor's weights as trained, beside a program the simplification after training changed
/// (`metaprl eval --trained` plays them).
pub const TRAINED: &str = "trained.safetensors";
pub const SIDECAR: &str = "policy.json";
const FORMAT: u32 = 1;

/// What a checkpoint says about itself.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    /// Version of this layout.
    pub format: u32,
    pub method: String,
    /// The variant(s) trained on.
    pub env: String,
    pub obs_dim: usize,
    pub n_actions: usize,
    /// Environment steps trained.
    pub steps: u64,
    pub seed: u64,
    pub policy: PolicySpec,
    pub critic_hidden: Vec<usize>,
    /// For an extracted program: the architecture distribution v over depths 1… at extraction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub search_distribution: Option<Vec<f32>>,
    /// For a program: the features that never varied over the states it was trained on, with
    /// their one value (`eval --fold-unseen` folds them into the biases).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub constant_features: Vec<(usize, f32)>,
    /// For a program trained with `program.clip_to_seen`: the range of every feature over
    /// the states seen in training, to which it clips its inputs when it plays.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_clip: Option<InputClip>,
    /// For a program: the reading it plays, soft (the trained chain, every leaf weighted) or
    /// crisp (the first condition that holds acts alone).
    #[serde(default, skip_serializing_if = "Reading::is_soft")]
    pub reading: Reading,
    /// For a program simplified after training: what the simplification did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simplification: Option<SimplifyRecord>,
}

impl CheckpointMeta {
    /// `env_text` names the training variant(s), `env` one of them (for the sizes).
    pub fn new(
        method: &str,
        env_text: &str,
        env: &EnvSpec,
        steps: u64,
        seed: u64,
        policy: PolicySpec,
        critic_hidden: &[usize],
    ) -> Self {
        let e = env.make();
        Self {
            format: FORMAT,
            method: method.to_string(),
            env: env_text.to_string(),
            obs_dim: e.obs_dim(),
            n_actions: e.n_actions(),
            steps,
            seed,
            policy,
            critic_hidden: critic_hidden.to_vec(),
            search_distribution: None,
            constant_features: Vec::new(),
            input_clip: None,
            reading: Reading::Soft,
            simplification: None,
        }
    }

    /// An error unless `env` has this checkpoint's observation and action sizes.
    pub fn check_env(&self, env: &EnvSpec, dir: &Path) -> Result<()> {
        let e = env.make();
        if (e.obs_dim(), e.n_actions()) != (self.obs_dim, self.n_actions) {
            return Err(user_error(format!(
                "{}: the policy was trained on {} (observation {}, {} actions) and cannot act in {env} \
                 (observation {}, {} actions)",
                dir.join(SIDECAR).display(),
                self.env,
                self.obs_dim,
                self.n_actions,
                e.obs_dim(),
                e.n_actions()
            )));
        }
        Ok(())
    }
}

/// Every tensor of `params` as (`prefix.name`, shape, little-endian f32 bytes).
fn tensors(prefix: &str, params: &ParamSet, out: &mut Vec<(String, Vec<usize>, Vec<u8>)>) {
    for view in params.views() {
        let bytes = params.values()[view.range()]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        out.push((format!("{prefix}.{}", view.name), view.shape.clone(), bytes));
    }
}

/// Write `path` through `write` into a temporary name, then rename it into place.
pub(crate) fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = path.with_extension("tmp");
    write(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

/// Save actor, critic and sidecar into `dir`.
pub fn save(dir: &Path, meta: &CheckpointMeta, actor: &impl Actor, critic: &Critic) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut all = Vec::new();
    tensors("actor", actor.params(), &mut all);
    tensors("critic", critic.params(), &mut all);
    let views = all
        .iter()
        .map(|(name, shape, bytes)| Ok((name.as_str(), TensorView::new(Dtype::F32, shape.clone(), bytes)?)))
        .collect::<Result<Vec<_>>>()?;
    let json = serde_json::to_string_pretty(meta)? + "\n";
    let tensors = all
        .iter()
        .map(|(n, s, b)| (n.as_str(), s.as_slice(), b.as_slice()))
        .collect();
    let sealed = seal::checkpoint_seal(dir, tensors, json.as_bytes());
    write_atomically(&dir.join(WEIGHTS), |p| {
        Ok(safetensors::serialize_to_file(views, Some(sealed), p)?)
    })?;
    write_atomically(&dir.join(SIDECAR), |p| Ok(std::fs::write(p, json)?))
}

/// Whether `dir` holds a checkpoint.
pub fn exists(dir: &Path) -> bool {
    dir.join(SIDECAR).exists() || dir.join(WEIGHTS).exists()
}

fn load_into(params: &mut ParamSet, prefix: &str, file: &SafeTensors, path: &Path) -> Result<()> {
    let views = params.views().to_vec();
    for view in views {
        let key = format!("{prefix}.{}", view.name);
        let t = file
            .tensor(&key)
            .map_err(|_| user_error(format!("{}: no tensor '{key}'", path.display())))?;
        if t.shape() != view.shape.as_slice() {
            return Err(user_error(format!(
                "{}: tensor '{key}' has shape {:?}, the policy described in {SIDECAR} needs {:?}",
                path.display(),
                t.shape(),
                view.shape
            )));
        }
        if t.dtype() != Dtype::F32 {
            return Err(user_error(format!(
                "{}: tensor '{key}' is {:?}, metaprl reads F32 checkpoints",
                path.display(),
                t.dtype()
            )));
        }
        let dst = &mut params.values_mut()[view.range()];
        for (d, b) in dst.iter_mut().zip(t.data().chunks_exact(4)) {
            *d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        if let Some(i) = dst.iter().position(|x| !x.is_finite()) {
            return Err(user_error(format!(
                "{}: tensor '{key}' holds {} at index {i}: a policy with a non-finite weight cannot act \
                 (did its training diverge?)",
                path.display(),
                dst[i]
            )));
        }
    }
    Ok(())
}

/// Read the sidecar of the checkpoint in `dir`.
pub fn read_meta(dir: &Path) -> Result<CheckpointMeta> {
    read_meta_text(dir).map(|(meta, _)| meta)
}

/// The sidecar of the checkpoint in `dir`, and its text.
fn read_meta_text(dir: &Path) -> Result<(CheckpointMeta, String)> {
    let path: PathBuf = dir.join(SIDECAR);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| user_error(format!("{}: cannot read the checkpoint sidecar: {e}", path.display())))?;
    let meta: CheckpointMeta = serde_json::from_str(&text)
        .map_err(|e| user_error(format!("{}: not a valid checkpoint sidecar: {e}", path.display())))?;
    if meta.format != FORMAT {
        return Err(user_error(format!(
            "{}: checkpoint format {} (this metaprl reads {FORMAT})",
            path.display(),
            meta.format
        )));
    }
    Ok((meta, text))
}

/// The program of a checkpoint as readable text: the distribution it was extracted from, then
/// the program, every weight exact, in the reading it plays (SPEC §2.2's printing).
pub fn program_text(meta: &CheckpointMeta, program: &crate::policy::program::ProgramActor) -> Result<String> {
    use crate::policy::program::print;
    let env = crate::env::parse_variants(&meta.env).map_err(|e| user_error(e.to_string()))?[0].make();
    let v = meta
        .search_distribution
        .as_deref()
        .map(print::distribution_line)
        .unwrap_or_default();
    Ok(v + &print::text(program, &env.feature_names(), env.action_names())?)
}

/// The program `program_text` prints, read back from the text and built into the actor that
/// plays it (`metaprl eval --as-printed`): the text is the program.
pub fn printed_program(
    meta: &CheckpointMeta,
    program: &crate::policy::program::ProgramActor,
) -> Result<crate::policy::program::ProgramActor> {
    use crate::policy::program::parse;
    if program.shape().depths.len() > 1 {
        return Err(user_error(
            "the run stopped before extraction: a search graph plays every depth at once, its printout shows only the most likely program",
        ));
    }
    let env = crate::env::parse_variants(&meta.env).map_err(|e| user_error(e.to_string()))?[0].make();
    let text = program_text(meta, program)?;
    let parsed =
        parse::program(&text, &env.feature_names(), env.action_names()).context("reading back the printed program")?;
    parsed.to_actor()
}

/// An MLP's tensors in the weights file have the shapes its sizes give (checked before the
/// network is built, so a sidecar cannot make us allocate for sizes the file does not hold).
fn check_mlp_tensors(prefix: &str, sizes: &[usize], file: &SafeTensors) -> std::result::Result<(), String> {
    for (i, pair) in sizes.windows(2).enumerate() {
        for (name, shape) in [("weight", vec![pair[1], pair[0]]), ("bias", vec![1, pair[1]])] {
            check_tensor(&format!("{prefix}.l{i}.{name}"), &shape, file)?;
        }
    }
    Ok(())
}

/// A GRU's tensors (`recurrent-ppo`) likewise: `units` over `inputs` features.
fn check_gru_tensors(prefix: &str, inputs: usize, units: usize, file: &SafeTensors) -> std::result::Result<(), String> {
    let h = 3 * units;
    for (name, shape) in [
        ("w_ih", [h, inputs]),
        ("b_ih", [1, h]),
        ("w_hh", [h, units]),
        ("b_hh", [1, h]),
    ] {
        check_tensor(&format!("{prefix}.gru.{name}"), &shape, file)?;
    }
    Ok(())
}

fn check_tensor(key: &str, shape: &[usize], file: &SafeTensors) -> std::result::Result<(), String> {
    match file.tensor(key) {
        Ok(t) if t.shape() == shape => Ok(()),
        Ok(t) => Err(format!(
            "tensor '{key}' has shape {:?}, the sidecar says {shape:?}",
            t.shape()
        )),
        Err(_) => Err(format!("no tensor '{key}'")),
    }
}

/// Everything the sidecar says about the policy, checked against the environment, the bounds
/// training accepts, and the weights file, before anything is built from it.
fn validate(meta: &CheckpointMeta, env: &EnvSpec, file: &SafeTensors) -> std::result::Result<(), String> {
    let e = env.make();
    if (meta.obs_dim, meta.n_actions) != (e.obs_dim(), e.n_actions()) {
        return Err(format!(
            "obs_dim {} and n_actions {} do not match {env} (observation {}, {} actions)",
            meta.obs_dim,
            meta.n_actions,
            e.obs_dim(),
            e.n_actions()
        ));
    }
    check_hidden(&meta.critic_hidden, "critic_hidden")?;
    let program = matches!(meta.policy, PolicySpec::Program(_));
    if !program && (meta.reading != Reading::Soft || meta.simplification.is_some()) {
        return Err("reading and simplification are for a program policy only".into());
    }
    if let Some(InputClip { lo, hi }) = &meta.input_clip {
        if !matches!(meta.policy, PolicySpec::Program(_)) {
            return Err("input_clip is for a program policy only".into());
        }
        if lo.len() != meta.obs_dim || hi.len() != meta.obs_dim {
            return Err(format!(
                "input_clip: {} features, one (lo, hi) per feature",
                meta.obs_dim
            ));
        }
        if let Some(i) = (0..lo.len()).find(|&i| !(lo[i].is_finite() && hi[i].is_finite() && lo[i] <= hi[i])) {
            return Err(format!(
                "input_clip: feature {i} has lo {} > hi {} or not finite",
                lo[i], hi[i]
            ));
        }
    }
    // What the networks read: the observation, and the previous action for a policy that reads it.
    let input = meta.policy.input_width(meta.obs_dim, meta.n_actions);
    let with_ends = |first: usize, hidden: &[usize], out: usize| -> Vec<usize> {
        std::iter::once(first)
            .chain(hidden.iter().copied())
            .chain([out])
            .collect()
    };
    meta.policy.check_bounds()?;
    match &meta.policy {
        PolicySpec::Recurrent { gru, .. } => {
            check_gru_tensors("critic", input, *gru, file)?;
            check_mlp_tensors("critic", &with_ends(*gru, &meta.critic_hidden, 1), file)?;
        }
        _ => check_mlp_tensors("critic", &with_ends(input, &meta.critic_hidden, 1), file)?,
    }
    match &meta.policy {
        PolicySpec::Mlp { hidden, .. } => {
            check_mlp_tensors("actor", &with_ends(input, hidden, meta.n_actions), file)?;
        }
        PolicySpec::Recurrent { gru, hidden } => {
            check_gru_tensors("actor", input, *gru, file)?;
            check_mlp_tensors("actor", &with_ends(*gru, hidden, meta.n_actions), file)?;
        }
        PolicySpec::Program(_) => {}
    }
    if let Some(v) = &meta.search_distribution
        && v.iter().any(|p| !(p.is_finite() && (0.0..=1.0).contains(p)))
    {
        return Err(format!("search_distribution {v:?}: probabilities, each in [0, 1]"));
    }
    if let Some((i, x)) = meta
        .constant_features
        .iter()
        .find(|(i, x)| *i >= meta.obs_dim || !x.is_finite())
    {
        return Err(format!(
            "constant_features: feature {i} of value {x}: features below {}, finite values",
            meta.obs_dim
        ));
    }
    Ok(())
}

/// Load the checkpoint in `dir`: its sidecar, and actor and critic with their weights.
pub fn load(dir: &Path) -> Result<(CheckpointMeta, AnyActor, Critic)> {
    let (meta, text) = read_meta_text(dir)?;
    let sidecar = dir.join(SIDECAR);
    let env = crate::env::parse_variants(&meta.env).map_err(|e| user_error(format!("{}: {e}", sidecar.display())))?;
    let file = dir.join(WEIGHTS);
    let unreadable = |e: &dyn std::fmt::Display| {
        user_error(format!(
            "{}: cannot read the weights (missing, truncated or corrupted): {e}",
            file.display()
        ))
    };
    let bytes = std::fs::read(&file).map_err(|e| unreadable(&e))?;
    let tensors = SafeTensors::deserialize(&bytes).map_err(|e| unreadable(&e))?;
    seal::verify_checkpoint(dir, &bytes, &tensors, text.as_bytes())?;
    validate(&meta, &env[0], &tensors).map_err(|e| {
        user_error(format!(
            "{}: does not describe the policy in {WEIGHTS}: {e}",
            sidecar.display()
        ))
    })?;
    let (mut actor, mut critic) = build(&meta.policy, &env[0].make(), &meta.critic_hidden, 0)?;
    load_into(actor.params_mut(), "actor", &tensors, &file)?;
    load_into(critic.params_mut(), "critic", &tensors, &file)?;
    if let Some(program) = actor.program_mut() {
        program.set_input_clip(meta.input_clip.clone());
        program.set_crisp(meta.reading == Reading::Crisp);
    }
    Ok((meta, actor, critic))
}

/// Save `actor`'s weights as trained into `dir`/[`TRAINED`], before the simplification after
/// training changes the checkpoint's.
pub fn save_trained(dir: &Path, actor: &impl Actor) -> Result<()> {
    let mut all = Vec::new();
    tensors("actor", actor.params(), &mut all);
    write_tensors(&dir.join(TRAINED), &all)
}

/// A safetensors file of `tensors` (name, shape, bytes), written atomically.
fn write_tensors(path: &Path, tensors: &[(String, Vec<usize>, Vec<u8>)]) -> Result<()> {
    let views = tensors
        .iter()
        .map(|(name, shape, bytes)| Ok((name.as_str(), TensorView::new(Dtype::F32, shape.clone(), bytes)?)))
        .collect::<Result<Vec<_>>>()?;
    write_atomically(path, |p| Ok(safetensors::serialize_to_file(views, None, p)?))
}

/// The checkpoint in `dir` with its actor as trained (`metaprl eval --trained`): the weights of
/// [`TRAINED`] in the soft reading, where the simplification after training left them; the
/// checkpoint itself where it did not change the program.
pub fn load_trained(dir: &Path) -> Result<(CheckpointMeta, AnyActor)> {
    let (meta, actor, _) = load(dir)?;
    let Some(record) = &meta.simplification else {
        let mut actor = actor;
        actor.set_crisp(false);
        return Ok((meta, actor));
    };
    let file = dir.join(TRAINED);
    let bytes = std::fs::read(&file)
        .map_err(|e| user_error(format!("{}: cannot read the weights as trained: {e}", file.display())))?;
    let tensors = SafeTensors::deserialize(&bytes)
        .map_err(|e| user_error(format!("{}: not a weights file: {e}", file.display())))?;
    let env = crate::env::parse_variants(&meta.env).map_err(|e| user_error(e.to_string()))?;
    let (mut trained, _) = build(&record.trained, &env[0].make(), &meta.critic_hidden, 0)?;
    load_into(trained.params_mut(), "actor", &tensors, &file)?;
    if let Some(program) = trained.program_mut() {
        program.set_input_clip(meta.input_clip.clone());
    }
    Ok((meta, trained))
}
