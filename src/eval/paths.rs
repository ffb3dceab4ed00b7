//! Where a trial went: the positions of one trial's probe and of its episode, per variant —
//! what a point-robot figure draws to show how the probe explores and where the policy goes.
//! The trial is the first of `eval`'s own (the same stream), so its return is one of the
//! returns `eval` averages.

use crate::agent::Agent;
use crate::config::{ResolvedVariant, Split};
use crate::env::EnvParams;
use crate::error::Error;

use super::trials::{probe_and_encode, EvalSettings, EvalWorkspace};

/// One trial's positions (the first two numbers of each observation).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrialPath {
    pub variant: String,
    pub split: Split,
    /// The goal and the radius within which the sparse reward pays (the point robot's).
    pub goal: [f64; 2],
    pub goal_radius: f64,
    /// The probe's positions: its first state, then the state after every step.
    pub probe: Vec<[f64; 2]>,
    /// The episode's positions, from its reset.
    pub episode: Vec<[f64; 2]>,
    /// The episode's return.
    pub ret: f64,
}

/// Trial 0 of every variant (point-robot variants only: a path is a position on its plane),
/// with `settings`' seed, action mode and probe policy, one probe and no re-encoding.
pub fn trial_paths(
    agent: &Agent,
    variants: &[ResolvedVariant],
    settings: &EvalSettings,
) -> Result<Vec<TrialPath>, Error> {
    let mut ws = EvalWorkspace::new(agent);
    let mut out = Vec::with_capacity(variants.len());
    for v in variants {
        settings.check_stop()?;
        let EnvParams::PointRobot(p) = v.params else {
            return Err(Error::Usage(format!(
                "variant `{}`: paths are drawn for the point robot only",
                v.name
            )));
        };
        let mut spec = settings.spec(v);
        spec.trials = 1;
        spec.shots = 1;
        probe_and_encode(agent, &spec, v, spec.key, &mut ws.batch, &mut ws.cache)?;
        ws.batch.history = Some(vec![Vec::new()]);
        ws.batch
            .run_reencoding(agent, &mut ws.cache, settings.mode, false, 0);
        let steps = ws.batch.history.take().unwrap_or_default().remove(0);
        let probe = &ws.batch.probes()[0];
        let xy = |o: &crate::env::Obs| [o[0], o[1]];
        let ts = probe.transitions();
        let mut probe_path: Vec<[f64; 2]> = ts.first().map(|t| xy(&t.state)).into_iter().collect();
        probe_path.extend(ts.iter().map(|t| xy(&t.next_state)));
        let mut episode: Vec<[f64; 2]> = steps.first().map(|t| xy(&t.state)).into_iter().collect();
        episode.extend(steps.iter().map(|t| xy(&t.next_state)));
        out.push(TrialPath {
            variant: v.name.clone(),
            split: v.split,
            goal: p.goal(),
            goal_radius: p.goal_radius,
            probe: probe_path,
            episode,
            ret: ws.batch.returns[0],
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::ActionMode;
    use crate::config::{Config, ProbePolicy};
    use crate::eval::{evaluate, ContextMode};

    /// A path's episode is `eval`'s first trial (its return is the first of eval's returns;
    /// 20 steps after the reset), its probe the probe's 15 steps from the origin, its goal
    /// the variant's.
    #[test]
    fn a_path_is_evals_first_trial() {
        let mut c = Config::from_json(
            r#"{"env": {"kind": "point-robot", "reward": "dense"},
                "train_variants": [{"name": "east", "params": {"goal_angle": 0.2}},
                                   {"name": "north", "params": {"goal_angle": 1.5}}],
                "agent": {"probe_features": "plain-reward"},
                "eval": {"threshold": -1}}"#,
        )
        .unwrap();
        c.name = "t".into();
        c.validate().unwrap();
        let agent = Agent::new(&c, 0);
        let vs = c.variants(true, false);
        let s = EvalSettings {
            trials: 3,
            seed: 4,
            mode: ActionMode::Greedy,
            probe_policy: ProbePolicy::Random,
            shots: 1,
            reencode_every: 0,
            stop: None,
        };
        let paths = trial_paths(&agent, &vs, &s).unwrap();
        let results = evaluate(&agent, &vs, &[], &[ContextMode::Learned], &s).unwrap();
        for (p, r) in paths.iter().zip(&results) {
            assert_eq!(p.ret, r.returns[0], "{}", p.variant);
            assert_eq!((p.probe.len(), p.episode.len()), (16, 21));
            assert_eq!((p.probe[0], p.episode[0]), ([0.0, 0.0], [0.0, 0.0]));
            assert!(p
                .probe
                .windows(2)
                .all(|w| (w[1][0] - w[0][0]).abs() <= 0.1 + 1e-12));
        }
        assert_eq!(paths[1].goal, [1.5f64.cos(), 1.5f64.sin()]);
    }
}
