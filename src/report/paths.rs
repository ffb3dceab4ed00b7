//! `paths-<splits>.csv`: the point robot's trial paths ([`crate::eval::paths`]), one row per
//! position — its variant, split, goal, whether it is the probe's or the episode's, the step.

use std::path::Path;

use super::results::EvalInfo;
use super::table::{num, strings, write_csv};
use crate::error::Result;
use crate::eval::TrialPath;

pub fn write_paths_csv(path: &Path, info: &EvalInfo, paths: &[TrialPath]) -> Result<()> {
    let header = strings(&[
        "run",
        "train_seed",
        "eval_seed",
        "variant",
        "split",
        "goal_x",
        "goal_y",
        "goal_radius",
        "return",
        "part",
        "step",
        "x",
        "y",
    ]);
    let mut rows = Vec::new();
    for p in paths {
        for (part, points) in [("probe", &p.probe), ("episode", &p.episode)] {
            for (step, xy) in points.iter().enumerate() {
                rows.push(vec![
                    info.run.display().to_string(),
                    info.train_seed.to_string(),
                    info.settings.seed.to_string(),
                    p.variant.clone(),
                    p.split.as_str().to_string(),
                    num(p.goal[0]),
                    num(p.goal[1]),
                    num(p.goal_radius),
                    num(p.ret),
                    part.to_string(),
                    step.to_string(),
                    num(xy[0]),
                    num(xy[1]),
                ]);
            }
        }
    }
    write_csv(path, &header, &rows)
}
