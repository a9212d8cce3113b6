//! The state each label point of an online batch reads, gathered by one op.
//!
//! [`LabelPoints::gather_states`] is the taped reference: it puts a zero initial state in
//! front of the states (a copy of them), gathers rows, and its backward is a scatter-add
//! into a zero tensor of that size followed by the copy back out of it, each pass as large
//! as the states. On f32 CPU tensors [`gather_label_states`] reads the rows in place and
//! scatter-adds the gradient straight into the states' shape, in the same order, so the
//! values and gradients are the same bits.

use candle_core::{CpuStorage, CustomOp1, DType, Layout, Result, Shape, Tensor};

use super::fused_host::{f32_operand, tensor_f32, with_host_f32};
use crate::data::batch::LabelPoints;

/// (R, H): the state after step `seen - 1` of each point's sequence, or 0 where the point
/// has seen no step, from `states` (T, B, H) (the states after every step).
pub fn gather_label_states(points: &LabelPoints, states: &Tensor) -> Result<Tensor> {
    if !(states.dtype() == DType::F32 && states.device().is_cpu()) {
        return points.gather_states(states);
    }
    let (steps, size, hidden) = states.dims3()?;
    let rows = points.rows.iter().zip(&points.seen).map(|(&b, &s)| (s.min(steps) > 0).then(|| (s.min(steps) - 1) * size + b)).collect();
    states.contiguous()?.apply_op1(GatherRows { rows, shape: (steps, size, hidden) })
}

/// Rows of a (T, B, H) tensor seen as (T B, H): `rows[r]`, or zeros where `None`.
struct GatherRows {
    rows: Vec<Option<usize>>,
    shape: (usize, usize, usize),
}

impl CustomOp1 for GatherRows {
    fn name(&self) -> &'static str {
        "gather-label-states"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let (steps, size, hidden) = self.shape;
        let states = f32_operand(self.name(), "the states", storage, layout, steps * size * hidden)?;
        let mut out = vec![0f32; self.rows.len() * hidden];
        for (dst, row) in out.chunks_exact_mut(hidden).zip(&self.rows) {
            if let Some(i) = row {
                dst.copy_from_slice(&states[i * hidden..(i + 1) * hidden]);
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((self.rows.len(), hidden))))
    }

    /// The gradient of each row added into the state it was read from, in row order (as
    /// the reference's scatter-add); rows that read the initial state pass nothing on.
    fn bwd(&self, _states: &Tensor, _out: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let (steps, size, hidden) = self.shape;
        let mut sum = vec![0f32; steps * size * hidden];
        with_host_f32(grad, |g| {
            for (src, row) in g.chunks_exact(hidden).zip(&self.rows) {
                if let Some(i) = row {
                    for (d, s) in sum[i * hidden..(i + 1) * hidden].iter_mut().zip(src) {
                        *d += s;
                    }
                }
            }
        })?;
        Ok(Some(tensor_f32(sum, &[steps, size, hidden])?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::util::rng::Rng;
    use candle_core::{Device, Var};

    /// Against the taped gather: the same values and gradient bits, for points that read
    /// no step, points past the last step and several points reading one state.
    #[test]
    fn the_gather_is_the_taped_gather_bit_for_bit() {
        let (steps, size, hidden) = (6, 3, 5);
        let mut rng = Rng::new(5);
        let values: Vec<f32> = (0..steps * size * hidden).map(|_| rng.normal() as f32).collect();
        let states = Var::from_vec(values, (steps, size, hidden), &Device::Cpu).unwrap();
        let rows = vec![0, 0, 0, 1, 1, 2, 2, 2, 2];
        let seen = vec![0, 2, 2, 6, 9, 1, 3, 3, 0];
        let n = rows.len();
        let points = LabelPoints { rows, seen, times: vec![0.0; n], hours_since_seen: vec![0.0; n] };
        let fused = gather_label_states(&points, states.as_tensor()).unwrap();
        let taped = points.gather_states(states.as_tensor()).unwrap();
        let bits = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|v| v.to_bits()).collect::<Vec<u32>>();
        assert_eq!(bits(&fused), bits(&taped), "gathered values");
        assert!(bits(&fused)[..hidden].iter().all(|&b| b == 0), "a point that has seen no step reads 0");
        let weights: Vec<f32> = (0..n * hidden).map(|i| ((i * 7) % 11) as f32 * 0.37 - 1.5).collect();
        let weights = Tensor::from_vec(weights, (n, hidden), &Device::Cpu).unwrap();
        let grad_of = |y: &Tensor| {
            let g = (y * &weights).unwrap().sum_all().unwrap().backward().unwrap();
            g.get(states.as_tensor()).unwrap().clone()
        };
        assert_eq!(bits(&grad_of(&fused)), bits(&grad_of(&taped)), "gradients");
    }
}
