//! Bilevel training of a programmatic policy's search graph (SPEC §2.2, the paper's §1): per
//! rollout buffer, one PPO update of the cells φ with the architecture weights W frozen, then one
//! of W with φ frozen. Policies with a single parameter group (the MLP, an extracted program)
//! take a plain update.

use anyhow::Result;

use super::{Ppo, UpdateStats};
use crate::policy::Actor;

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
