//! The [`Params`] trait: every network is visited as `(parameters, gradients)` pairs in a
//! fixed order, which flat parameter vectors, clipping and the optimizer all rely on.

/// Anything with parameters and matching gradient buffers, visited in a fixed order.
pub trait Params {
    /// Visit every `(parameters, gradients)` tensor pair, mutably.
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut [f64], &mut [f64]));
    /// Visit every `(parameters, gradients)` tensor pair.
    fn visit(&self, f: &mut dyn FnMut(&[f64], &[f64]));

    fn zero_grad(&mut self) {
        self.visit_mut(&mut |_, g| g.fill(0.0));
    }

    fn num_params(&self) -> usize {
        let mut n = 0;
        self.visit(&mut |p, _| n += p.len());
        n
    }

    /// All parameters, concatenated in visiting order.
    fn flat_params(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.num_params());
        self.visit(&mut |p, _| out.extend_from_slice(p));
        out
    }

    /// All gradients, concatenated in visiting order.
    fn flat_grads(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.num_params());
        self.visit(&mut |_, g| out.extend_from_slice(g));
        out
    }

    /// Restore parameters from [`Params::flat_params`]'s layout; `Err` names both lengths.
    fn set_flat_params(&mut self, values: &[f64]) -> Result<(), String> {
        let expected = self.num_params();
        if values.len() != expected {
            return Err(format!(
                "expected {expected} parameters, found {}",
                values.len()
            ));
        }
        let mut offset = 0;
        self.visit_mut(&mut |p, _| {
            p.copy_from_slice(&values[offset..offset + p.len()]);
            offset += p.len();
        });
        Ok(())
    }

    /// Sum of squared gradients (for the global norm).
    fn grad_sq_norm(&self) -> f64 {
        let mut s = 0.0;
        self.visit(&mut |_, g| s += g.iter().map(|v| v * v).sum::<f64>());
        s
    }

    /// Multiply every gradient by `factor`.
    fn scale_grads(&mut self, factor: f64) {
        self.visit_mut(&mut |_, g| g.iter_mut().for_each(|v| *v *= factor));
    }

    /// True when every parameter and gradient is finite.
    fn all_finite(&self) -> bool {
        let mut ok = true;
        self.visit(&mut |p, g| ok &= p.iter().chain(g).all(|v| v.is_finite()));
        ok
    }
}
