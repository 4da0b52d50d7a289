//! Bilevel training of a programmatic policy's search graph (SPEC §2.2, the paper's §1): per
//! rollout buffer, one PPO update of the cells φ with the architecture weights W frozen, then one
//! of W with φ frozen. Policies with a single parameter group (the MLP, an extracted program)
//! take a plain update. After the search, [`extract`] takes the chosen program out.

use anyhow::Result;
use rand::Rng;

use super::{Ppo, UpdateStats};
use crate::policy::Actor;
use crate::policy::spec::AnyActor;

/// Whether `actor` is a search graph: more than one non-empty optimiser group.
pub fn searching(actor: &impl Actor) -> bool {
    actor.groups().iter().filter(|g| !g.is_empty()).count() > 1
}

/// The update of one rollout buffer; reports the cells' update while searching.
pub fn bilevel_update<A: Actor>(ppo: &mut Ppo<A>) -> Result<UpdateStats> {
    if !searching(&ppo.actor) {
        return ppo.update();
    }
    ppo.actor.set_active_group(0);
    let cells = ppo.update()?;
    ppo.actor.set_active_group(1);
    ppo.update()?;
    ppo.actor.set_active_group(0);
    Ok(cells)
}

/// A program extracted from a search graph.
pub struct Extracted {
    pub program: AnyActor,
    /// Its depth d*.
    pub depth: usize,
    /// The architecture distribution v it was chosen from.
    pub v: Vec<f32>,
}

impl Extracted {
    /// The line that tells the user, e.g. `search done after 40960 steps: v = …; extracted the
    /// depth-3 program`.
    pub fn describe(&self, after: &str) -> String {
        let v: Vec<String> = self.v.iter().map(|x| format!("{x:.4}")).collect();
        format!(
            "search done after {after}: v = {}; extracted the depth-{} program",
            v.join(" "),
            self.depth
        )
    }
}

/// After the search (SPEC §2.2): the program of the most likely depth d* = argmax v, taken out
/// of the search graph `actor` with its trained cells; `rng` draws what the graph does not hold.
/// Every procedure that searches (single-task PPO, Reptile, imitation) extracts here.
pub fn extract(actor: &AnyActor, rng: &mut impl Rng) -> Result<Extracted> {
    let graph = actor
        .program()
        .filter(|_| searching(actor))
        .ok_or_else(|| anyhow::anyhow!("only a search graph has a program to extract"))?;
    let program = graph.extract(None, rng)?;
    Ok(Extracted {
        depth: program.shape().depths[0],
        v: graph.depth_distribution(),
        program: AnyActor::Program(program),
    })
}
