//! The meta-update of `agent.method = "maml"` ([`crate::algo::maml`]): per update every
//! training variant is one task; for each, the inner loop from the meta-parameters `θ`, then
//! fresh episodes at the adapted `θ'` and their REINFORCE gradient; the mean of those
//! gradients (first-order MAML) takes one clipped Adam step on `θ`. The batch returns
//! reported per variant are those of the post-adaptation episodes.

use rand::RngCore;

use super::{Trainer, UpdateRecord};
use crate::algo::clip_and_step;
use crate::algo::maml::{set_flat_grads, Budget};
use crate::error::{Error, Result};
use crate::nn::Params;
use crate::rng::{self, Purpose};

impl Trainer {
    /// One meta-update (module docs), then the same book-keeping as [`Trainer::update`].
    pub(super) fn meta_update(&mut self) -> Result<UpdateRecord> {
        let inner = self
            .agent
            .adaptation
            .ok_or_else(|| Error::Internal("a MAML update of an agent without one".into()))?;
        let nv = self.variants.len();
        let outer = self.config.train.episodes_per_update / nv;
        let update = self.state.updates + 1;
        let theta = self.agent.flat_params();
        let mut meta_grad = vec![0.0; theta.len()];
        let mut returns = vec![0.0; nv];
        let mut spent = Budget::default();
        let (mut loss, mut entropy) = (0.0, 0.0);
        for (v, variant) in self.variants.iter().enumerate() {
            // A task's draws come from a stream of its own, seeded from the training stream.
            let mut task = rng::derive(self.state.rng.next_u64(), Purpose::Train, 0, 0);
            self.agent
                .set_flat_params(&theta)
                .map_err(Error::Internal)?;
            spent.add(
                self.maml
                    .adapt(&mut self.agent, variant, &mut task, &inner, update)?,
            );
            spent.env_steps += self.maml.rollout(&self.agent, variant, &mut task, outer)?;
            spent.episodes += outer;
            let stats = self.maml.gradient(&mut self.agent, &inner);
            if !stats.loss.is_finite() {
                return Err(Error::Diverged(format!(
                    "update {update}: the loss is {}",
                    stats.loss
                )));
            }
            loss += stats.loss / nv as f64;
            entropy += stats.entropy / nv as f64;
            for (m, g) in meta_grad.iter_mut().zip(self.agent.flat_grads()) {
                *m += g / nv as f64;
            }
            returns[v] = self.maml.batch.returns.iter().sum::<f64>() / outer as f64;
        }
        self.agent
            .set_flat_params(&theta)
            .map_err(Error::Internal)?;
        set_flat_grads(&mut self.agent, &meta_grad);
        let grad_norm = clip_and_step(
            &mut [&mut self.agent],
            &mut self.state.adam,
            self.config.train.grad_clip,
            update,
        )?;

        self.state.updates = update;
        self.state.episodes += spent.episodes;
        self.state.env_steps += spent.env_steps;
        let eval = self.maybe_evaluate(&returns)?;
        let record = UpdateRecord {
            update,
            episodes: self.state.episodes,
            env_steps: self.state.env_steps,
            returns,
            loss,
            grad_norm,
            entropy,
            eval,
        };
        self.state.history.push(record.clone());
        let wall = self.wall_s();
        self.timings.update_wall_s.push(wall);
        Ok(record)
    }
}
