//! Helpers shared by the model tests: tiny hand-made sequences and batches,
//! and a central-difference gradient check.
#![allow(dead_code)]

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor};
use odegrud::data::batch::{Batch, ChannelView};
use odegrud::data::{Normalizer, Sequence};
use odegrud::models::{Classifier, ForwardCtx, Instance};
use odegrud::train::loss::bce_with_logits;
use odegrud::util::rng::Rng;

pub mod seta;

/// The pid of a process that has ended (a reaped child), for stale locks and temporary files.
pub fn dead_pid() -> u32 {
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    pid
}

/// The YAML of a tiny GRU-D run named `r` in `run_parent` (the command-line tests' run):
/// `epochs` epochs, early stopping after `patience` epochs without a better validation AUROC.
pub fn tiny_grud_config_text(run_parent: &std::path::Path, epochs: usize, patience: usize) -> String {
    format!(
        "data:\n  set: x\n  problem: mortality\nmodel:\n  kind: grud\n  hidden: 8\n  dropout: 0.2\n\
         optimizer:\n  lr: 0.01\ntraining:\n  epochs: {epochs}\n  batch_size: 16\n  patience: {patience}\n  seed: 3\n\
         output:\n  dir: {}\n  run_name: r\n",
        run_parent.display()
    )
}

/// A sequence from rows of (time, values) where `None` is unobserved. Its delta and
/// x_last, computed here independently by GRU-D eq. 4 (delta_1 = 0; x_last NaN before the
/// first observation), must be what [`Sequence::carried`] derives, bit for bit.
pub fn sequence(id: u32, rows: &[(f32, Vec<Option<f32>>)]) -> Sequence {
    let d = rows[0].1.len();
    let mut seq = Sequence::empty(id, d);
    let (mut want_delta, mut want_last) = (Vec::new(), Vec::new());
    let mut last = vec![f32::NAN; d];
    let mut delta = vec![0f32; d];
    let mut prev_m = vec![false; d];
    for (t, (time, vals)) in rows.iter().enumerate() {
        for j in 0..d {
            if t > 0 {
                let gap = time - rows[t - 1].0;
                delta[j] = if prev_m[j] { gap } else { gap + delta[j] };
            }
            let obs = vals[j];
            if let Some(v) = obs {
                last[j] = v;
            }
            want_delta.push(delta[j]);
            want_last.push(last[j]);
            prev_m[j] = obs.is_some();
        }
        seq.push_step(*time, vals.iter().enumerate().filter_map(|(j, v)| v.map(|v| (j, v))));
    }
    let carried = seq.carried();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&carried.delta), bits(&want_delta), "Sequence::carried's delta of record {id}");
    assert_eq!(bits(&carried.x_last), bits(&want_last), "Sequence::carried's x_last of record {id}");
    seq
}

/// Two short sequences over two channels (lengths 3 and 2), identity normalisation.
pub fn tiny_sequences() -> Vec<Sequence> {
    vec![
        sequence(1, &[(0.0, vec![Some(0.5), None]), (1.0, vec![None, Some(-1.0)]), (3.0, vec![Some(1.5), None])]),
        sequence(2, &[(0.0, vec![None, Some(0.2)]), (2.0, vec![Some(-0.7), Some(0.4)])]),
    ]
}

pub fn identity_view(d: usize) -> ChannelView {
    ChannelView::new((0..d).collect(), &Normalizer { mean: vec![0.0; d], std: vec![1.0; d] })
}

/// A batch of `seqs` with labels `[i % 2]` in `dtype`.
pub fn batch_of(seqs: &[Sequence], tasks: usize, dtype: DType) -> Batch {
    batch_built(seqs, tasks, dtype, Batch::new)
}

/// As [`batch_of`], built [`Batch::without_carried`] (no delta, no x_last_missing).
pub fn batch_without_carried_of(seqs: &[Sequence], tasks: usize, dtype: DType) -> Batch {
    batch_built(seqs, tasks, dtype, Batch::without_carried)
}

type BatchBuilder = fn(&[&Sequence], &[Vec<f32>], &ChannelView, &Device) -> candle_core::Result<Batch>;

fn batch_built(seqs: &[Sequence], tasks: usize, dtype: DType, build: BatchBuilder) -> Batch {
    let refs: Vec<&Sequence> = seqs.iter().collect();
    let labels: Vec<Vec<f32>> = (0..seqs.len()).map(|i| vec![(i % 2) as f32; tasks]).collect();
    let d = seqs[0].num_channels();
    build(&refs, &labels, &identity_view(d), &Device::Cpu).unwrap().to_dtype(dtype).unwrap()
}

/// Training-mode loss (BCE plus any auxiliary loss) with a fixed noise seed.
pub fn loss_of(model: &dyn Classifier, batch: &Batch) -> Tensor {
    let mut rng = Rng::new(11);
    let mut ctx = ForwardCtx { train: true, rng: &mut rng, epoch: 3 };
    let out = model.forward(batch, &mut ctx).unwrap();
    let mut loss = bce_with_logits(&out.logits, &batch.labels).unwrap();
    if let Some(aux) = out.aux_loss {
        loss = (loss + aux).unwrap();
    }
    loss
}

/// Compares autograd with central differences (step `h`) on up to `per_var`
/// entries of every parameter; returns the worst relative error.
pub fn gradient_check(inst: &Instance, batch: &Batch, h: f64, per_var: usize) -> f64 {
    let loss = loss_of(inst.model.as_ref(), batch);
    let grads = loss.backward().unwrap();
    let mut worst = 0f64;
    let mut nonzero = 0usize;
    for (name, var) in inst.named_vars() {
        let base = var.as_tensor().flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let analytic = match grads.get(var.as_tensor()) {
            Some(g) => g.flatten_all().unwrap().to_vec1::<f64>().unwrap(),
            None => vec![0.0; base.len()],
        };
        let stride = (base.len() / per_var).max(1);
        for i in (0..base.len()).step_by(stride).take(per_var) {
            let eval = |delta: f64| {
                let mut v = base.clone();
                v[i] += delta;
                var.set(&Tensor::from_vec(v, var.shape(), &Device::Cpu).unwrap()).unwrap();
                loss_of(inst.model.as_ref(), batch).to_scalar::<f64>().unwrap()
            };
            let numeric = (eval(h) - eval(-h)) / (2.0 * h);
            if numeric.abs() > 1e-8 {
                nonzero += 1;
            }
            var.set(&Tensor::from_vec(base.clone(), var.shape(), &Device::Cpu).unwrap()).unwrap();
            let err = (numeric - analytic[i]).abs() / (numeric.abs().max(analytic[i].abs()).max(1e-4));
            assert!(err.is_finite(), "{name}[{i}]: non-finite gradient");
            if err > worst {
                worst = err;
            }
            if err > 1e-4 {
                eprintln!("{name}[{i}]: numeric {numeric:e} analytic {:e}", analytic[i]);
            }
        }
    }
    assert!(nonzero > 0, "every checked gradient is zero: the check would be vacuous");
    worst
}

/// Copies the weights of `from` into a map, renaming keys with `rename`.
pub fn renamed(from: &Instance, rename: impl Fn(&str) -> String) -> HashMap<String, Tensor> {
    from.snapshot().unwrap().into_iter().map(|(k, v)| (rename(&k), v)).collect()
}

/// Sets one named parameter of `inst` to `values`.
pub fn set_param(inst: &Instance, name: &str, values: Vec<f64>) {
    let (_, var) = inst.named_vars().into_iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("no parameter {name}"));
    let t = Tensor::from_vec(values, var.shape(), &Device::Cpu).unwrap().to_dtype(var.dtype()).unwrap();
    var.set(&t).unwrap();
}

/// The (B, K) logits of a model in evaluation mode, as f64 rows.
pub fn eval_logits(model: &dyn Classifier, batch: &Batch) -> Vec<Vec<f64>> {
    let mut rng = Rng::new(0);
    let mut ctx = ForwardCtx { train: false, rng: &mut rng, epoch: 0 };
    model.forward(batch, &mut ctx).unwrap().logits.to_dtype(DType::F64).unwrap().to_vec2::<f64>().unwrap()
}

/// max |a - b| / max |b|.
pub fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0f64, |m, v| m.max(v.abs())).max(1e-30);
    a.iter().zip(b).fold(0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// A model built from `fused` and from `taped` (the same config with `model.fused: false`)
/// with the same seed gives the same training loss and evaluation logits (relative error
/// under 1e-4) and the same gradient of every parameter (under `grad_tol`) on `batch`.
pub fn assert_fused_matches_taped(fused: &odegrud::models::ModelConfig, taped: &odegrud::models::ModelConfig, batch: &Batch, name: &str, grad_tol: f64) {
    let host = |t: &Tensor| -> Vec<f64> { t.to_dtype(DType::F64).unwrap().flatten_all().unwrap().to_vec1().unwrap() };
    let dims = odegrud::models::Dims { channels: batch.channels(), tasks: batch.labels.dim(1).unwrap() };
    let fused = Instance::new(fused, &dims, 5, &Device::Cpu).unwrap();
    let taped = Instance::new(taped, &dims, 5, &Device::Cpu).unwrap();
    let (lf, lt) = (loss_of(fused.model.as_ref(), batch), loss_of(taped.model.as_ref(), batch));
    let err = rel_err(&host(&lf), &host(&lt));
    assert!(err < 1e-4, "{name}: loss {} fused vs {} taped", host(&lf)[0], host(&lt)[0]);
    let (ef, et) = (eval_logits(fused.model.as_ref(), batch), eval_logits(taped.model.as_ref(), batch));
    let err = rel_err(&ef.concat(), &et.concat());
    assert!(err < 1e-4, "{name}: logits differ by {err:e}");
    let (gf, gt) = (lf.backward().unwrap(), lt.backward().unwrap());
    for ((n, vf), (_, vt)) in fused.named_vars().iter().zip(taped.named_vars().iter()) {
        let want = host(gt.get(vt.as_tensor()).unwrap_or_else(|| panic!("{name}: no taped gradient for {n}")));
        let got = host(gf.get(vf.as_tensor()).unwrap_or_else(|| panic!("{name}: no fused gradient for {n}")));
        let err = rel_err(&got, &want);
        assert!(err < grad_tol, "{name}: gradient of {n} differs by {err:e}");
    }
    eprintln!("{name}: fused = taped");
}

/// Writes `n` synthetic PhysioNet-format records into `dir/set-x/` and
/// `dir/Outcomes-x.txt`: deaths have a higher heart rate and lower GCS, so a model
/// can learn something in a few epochs. Returns (records folder, outcomes file).
pub fn write_synthetic_set(dir: &std::path::Path, n: usize, seed: u64) -> (std::path::PathBuf, std::path::PathBuf) {
    write_synthetic_set_from(dir, n, seed, 200_000)
}

/// As [`write_synthetic_set`] with record ids from `first_id` (another cohort, whose ids
/// are not those of a set written with the default ids).
pub fn write_synthetic_set_from(dir: &std::path::Path, n: usize, seed: u64, first_id: u32) -> (std::path::PathBuf, std::path::PathBuf) {
    let mut rng = Rng::new(seed);
    let records = dir.join("set-x");
    std::fs::create_dir_all(&records).unwrap();
    let mut outcomes = String::from("RecordID,SAPS-I,SOFA,Length_of_stay,Survival,In-hospital_death\n");
    for i in 0..n {
        let id = first_id + i as u32;
        let death = rng.uniform() < 0.3;
        let icu = 1 + rng.below(4);
        let mut text = format!(
            "Time,Parameter,Value\n00:00,RecordID,{id}\n00:00,Age,{}\n00:00,Gender,{}\n00:00,Height,-1\n00:00,ICUType,{icu}\n00:00,Weight,{:.1}\n",
            40 + rng.below(50),
            rng.below(2),
            60.0 + 30.0 * rng.uniform()
        );
        let hours = 6 + rng.below(18);
        for h in 0..hours {
            let minute = rng.below(60);
            if rng.uniform() < 0.8 {
                let hr = 75.0 + if death { 25.0 } else { 0.0 } + 10.0 * rng.normal();
                text.push_str(&format!("{h:02}:{minute:02},HR,{hr:.0}\n"));
            }
            if rng.uniform() < 0.3 {
                let gcs = if death { 8 + rng.below(4) } else { 12 + rng.below(4) };
                text.push_str(&format!("{h:02}:{minute:02},GCS,{gcs}\n"));
            }
        }
        std::fs::write(records.join(format!("{id}.txt")), text).unwrap();
        let los = 1 + rng.below(10);
        outcomes.push_str(&format!("{id},10,3,{los},-1,{}\n", death as u8));
    }
    let out_path = dir.join("Outcomes-x.txt");
    std::fs::write(&out_path, outcomes).unwrap();
    (records, out_path)
}

/// The shipped synthetic configs (configs/synthetic/*.yaml): the folder and the file names,
/// sorted (one per model: the 10 neural models, the trees and the stack).
pub fn synthetic_configs() -> (std::path::PathBuf, Vec<String>) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/synthetic");
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".yaml"))
        .collect();
    names.sort();
    (dir, names)
}

/// Waits for `child` at most `secs` seconds; a child still running then is killed and
/// `None` returned, so that a test fails rather than hangs.
pub fn wait_at_most(child: &mut std::process::Child, secs: u64) -> Option<std::process::ExitStatus> {
    let waited = std::time::Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return Some(st);
        }
        if waited.elapsed().as_secs() > secs {
            child.kill().unwrap();
            child.wait().unwrap();
            return None;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// The stdout of a command that must have succeeded (its stderr in the failure message).
pub fn ok(o: &std::process::Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The stderr of a command that must have failed (its stdout in the failure message).
pub fn failed(o: &std::process::Output) -> String {
    assert!(!o.status.success(), "expected a failure, got: {}", String::from_utf8_lossy(&o.stdout));
    String::from_utf8_lossy(&o.stderr).into_owned()
}
