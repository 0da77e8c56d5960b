//! The recurrent network both baselines use: candle-nn's GRU over the input sequence, then a
//! linear head on each hidden state; and its seeded initialisation.
//!
//! Guarantees: [`RecurrentNet::forward_seq`] over a sequence gives, at every time index, the
//! same output as [`RecurrentNet::step`] fed the sequence one input at a time from the zero
//! state; [`seed_params`] sets every parameter of a [`VarMap`] from one seed, visiting them in
//! name order, so two maps built the same way from the same seed are equal.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::rnn::{GRU, GRUConfig, GRUState, RNN};
use candle_nn::{Linear, Module, VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::BaselineError;

/// A GRU of `hidden` units over the inputs, then a linear map of each hidden state to
/// `outputs` values.
#[derive(Clone, Debug)]
pub struct RecurrentNet {
    gru: GRU,
    head: Linear,
    hidden: usize,
}

impl RecurrentNet {
    /// A network whose parameters live under `vb` (`gru.*`, `head.*`).
    pub fn new(
        vb: VarBuilder<'_>,
        inputs: usize,
        hidden: usize,
        outputs: usize,
    ) -> Result<Self, BaselineError> {
        let gru = candle_nn::rnn::gru(inputs, hidden, GRUConfig::default(), vb.pp("gru"))?;
        let head = candle_nn::linear(hidden, outputs, vb.pp("head"))?;
        Ok(Self { gru, head, hidden })
    }

    /// Hidden units.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// The zero state of `batch` sequences.
    pub fn zero_state(&self, batch: usize) -> Result<GRUState, BaselineError> {
        Ok(self.gru.zero_state(batch)?)
    }

    /// One step: the outputs `[batch, outputs]` after input `x` `[batch, inputs]`, and the
    /// new state.
    pub fn step(&self, x: &Tensor, state: &GRUState) -> Result<(Tensor, GRUState), BaselineError> {
        let next = self.gru.step(x, state)?;
        let out = self.head.forward(next.h())?;
        Ok((out, next))
    }

    /// The outputs `[batch, time, outputs]` over inputs `[batch, time, inputs]` from the zero
    /// state.
    pub fn forward_seq(&self, x: &Tensor) -> Result<Tensor, BaselineError> {
        let (batch, time, _) = x.dims3()?;
        let mut state = self.zero_state(batch)?;
        let mut hidden = Vec::with_capacity(time);
        for t in 0..time {
            state = self.gru.step(&x.narrow(1, t, 1)?.squeeze(1)?, &state)?;
            hidden.push(state.h().clone());
        }
        let hidden = Tensor::stack(&hidden, 1)?.reshape((batch * time, self.hidden))?;
        let out = self.head.forward(&hidden)?;
        let outputs = out.dim(1)?;
        Ok(out.reshape((batch, time, outputs))?)
    }
}

/// A fresh map of f32 parameters on the CPU and a builder that creates them in it.
pub fn new_params() -> (VarMap, Device) {
    (VarMap::new(), Device::Cpu)
}

/// The builder of parameters stored in `map`.
pub fn builder<'a>(map: &'a VarMap, device: &'a Device) -> VarBuilder<'a> {
    VarBuilder::from_varmap(map, DType::F32, device)
}

/// Sets every parameter of `map` uniform in `+-bound`, drawn from `seed` in the parameters'
/// name order (PyTorch's default for a GRU of `h` units and a linear layer on its output is
/// `bound = 1/sqrt(h)`).
pub fn seed_params(map: &VarMap, seed: u64, bound: f64) -> Result<(), BaselineError> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let vars = map
        .data()
        .lock()
        .expect("no thread panicked holding the parameters");
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    let bound = bound as f32;
    for name in names {
        let var = &vars[name];
        let shape = var.shape().clone();
        let values: Vec<f32> = (0..shape.elem_count())
            .map(|_| rng.random_range(-bound..bound))
            .collect();
        var.set(&Tensor::from_vec(values, shape, var.device())?)?;
    }
    Ok(())
}

/// Copies every parameter of `from` into the parameter of the same name in `to` (a target
/// network's update).
pub fn copy_params(from: &VarMap, to: &VarMap) -> Result<(), BaselineError> {
    let from = from
        .data()
        .lock()
        .expect("no thread panicked holding the parameters");
    let to = to
        .data()
        .lock()
        .expect("no thread panicked holding the parameters");
    for (name, var) in to.iter() {
        if let Some(source) = from.get(name) {
            var.set(&source.as_tensor().copy()?)?;
        }
    }
    Ok(())
}

/// The parameters of `map`, in name order.
pub fn sorted_vars(map: &VarMap) -> Vec<Var> {
    let vars = map
        .data()
        .lock()
        .expect("no thread panicked holding the parameters");
    let mut named: Vec<(&String, &Var)> = vars.iter().collect();
    named.sort_by(|a, b| a.0.cmp(b.0));
    named.into_iter().map(|(_, v)| v.clone()).collect()
}

/// Scales the gradients of `vars` in `grads` so their joint L2 norm is at most `max_norm`;
/// returns the norm before scaling.
pub fn clip_grad_norm(
    grads: &mut candle_core::backprop::GradStore,
    vars: &[Var],
    max_norm: f64,
) -> Result<f64, BaselineError> {
    let mut sum = 0.0f64;
    for var in vars {
        if let Some(g) = grads.get(var.as_tensor()) {
            sum += f64::from(g.sqr()?.sum_all()?.to_scalar::<f32>()?);
        }
    }
    let norm = sum.sqrt();
    if norm > max_norm {
        let factor = max_norm / (norm + 1e-6);
        for var in vars {
            if let Some(g) = grads.remove(var.as_tensor()) {
                grads.insert(var.as_tensor(), g.affine(factor, 0.0)?);
            }
        }
    }
    Ok(norm)
}

/// The index of the largest value, the lowest index on ties.
pub fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sequence_forward_matches_stepping_and_seeding_is_reproducible() {
        let (map, device) = new_params();
        let net = RecurrentNet::new(builder(&map, &device), 3, 5, 2).unwrap();
        seed_params(&map, 7, 0.4).unwrap();
        let x: Vec<f32> = (0..12).map(|i| (i as f32 * 0.37).sin()).collect();
        let seq = Tensor::from_vec(x.clone(), (1, 4, 3), &device).unwrap();
        let all: Vec<Vec<f32>> = net
            .forward_seq(&seq)
            .unwrap()
            .squeeze(0)
            .unwrap()
            .to_vec2()
            .unwrap();
        let mut state = net.zero_state(1).unwrap();
        for t in 0..4 {
            let xt = Tensor::from_vec(x[3 * t..3 * t + 3].to_vec(), (1, 3), &device).unwrap();
            let (out, next) = net.step(&xt, &state).unwrap();
            state = next;
            let out: Vec<f32> = out.squeeze(0).unwrap().to_vec1().unwrap();
            for (a, b) in out.iter().zip(&all[t]) {
                assert!((a - b).abs() < 1e-6, "step {t}: {a} vs {b}");
            }
        }
        let (other, _) = new_params();
        let _ = RecurrentNet::new(builder(&other, &device), 3, 5, 2).unwrap();
        seed_params(&other, 7, 0.4).unwrap();
        let a: Vec<Vec<f32>> = sorted_vars(&map)
            .iter()
            .map(|v| v.flatten_all().unwrap().to_vec1().unwrap())
            .collect();
        let b: Vec<Vec<f32>> = sorted_vars(&other)
            .iter()
            .map(|v| v.flatten_all().unwrap().to_vec1().unwrap())
            .collect();
        assert_eq!(a, b);
        seed_params(&other, 8, 0.4).unwrap();
        let c: Vec<Vec<f32>> = sorted_vars(&other)
            .iter()
            .map(|v| v.flatten_all().unwrap().to_vec1().unwrap())
            .collect();
        assert_ne!(a, c);
    }

    #[test]
    fn argmax_takes_the_lowest_index_on_ties() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 0.0]), 1);
        assert_eq!(argmax(&[2.0]), 0);
    }
}
