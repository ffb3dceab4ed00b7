//! The run's hidden parameters — the fields of the environment's table that differ across the
//! training variants — standardised over the training variants: the targets of context
//! objectives and the inputs of an oracle context.

use crate::env::{EnvParams, ParamRef};
use crate::nn::Mat;

/// Which parameters are hidden and how each is standardised.
#[derive(Debug, Clone)]
pub struct HiddenParams {
    pub specs: Vec<ParamRef>,
    /// Mean and standard deviation over the training variants (1 where constant).
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

impl HiddenParams {
    /// Standardise `specs` over `train` (population statistics, one value per variant).
    pub fn new(specs: Vec<ParamRef>, train: &[EnvParams]) -> HiddenParams {
        let n = train.len().max(1) as f64;
        let mut mean = Vec::new();
        let mut std = Vec::new();
        for spec in &specs {
            let m = train.iter().map(|p| spec.get(p)).sum::<f64>() / n;
            let s = (train.iter().map(|p| (spec.get(p) - m).powi(2)).sum::<f64>() / n).sqrt();
            mean.push(m);
            std.push(if s > 0.0 { s } else { 1.0 });
        }
        HiddenParams { specs, mean, std }
    }

    pub fn len(&self) -> usize {
        self.specs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// The standardised hidden parameters of `p` into `out`.
    pub fn write(&self, p: &EnvParams, out: &mut [f64]) {
        for (j, spec) in self.specs.iter().enumerate() {
            out[j] = (spec.get(p) - self.mean[j]) / self.std[j];
        }
    }

    /// One standardised row per variant, `(variants, len)`.
    pub fn table(&self, variants: &[EnvParams]) -> Mat {
        let mut out = Mat::zeros(variants.len(), self.len());
        for (i, p) in variants.iter().enumerate() {
            self.write(p, out.row_mut(i));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardised_over_training_variants() {
        let mk = |m: f64| {
            EnvParams::from(crate::env::CartPoleParams {
                masspole: m,
                ..Default::default()
            })
        };
        let masspole = crate::env::EnvKind::CartPole.param("masspole").unwrap();
        let h = HiddenParams::new(vec![masspole], &[mk(0.1), mk(0.3)]);
        let t = h.table(&[mk(0.1), mk(0.3), mk(0.5)]);
        for (got, want) in t.as_slice().iter().zip([-1.0, 1.0, 3.0]) {
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }
}
