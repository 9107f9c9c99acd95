//! The autograd tape. Every op run through a `Tape` records its inputs and a boxed backward
//! step that owns what it saved; `backward` runs the steps in reverse from a scalar loss and
//! adds up the gradient of every variable used more than once (the two branches of a
//! Siamese network each add their share to the one set of weights).
//!
//! An inference tape (`Tape::inference`) records nothing, so activations are freed as soon
//! as the next layer has used them.

mod functions;

use crate::error::{Error, Result};
use crate::ops::elementwise;
use crate::tensor::Tensor;
use std::collections::{HashMap, HashSet};

pub type VarId = usize;

/// A tensor known to a tape.
#[derive(Clone, Debug)]
pub struct Var {
    id: VarId,
    value: Tensor,
}

impl Var {
    pub fn id(&self) -> VarId {
        self.id
    }
    pub fn value(&self) -> &Tensor {
        &self.value
    }
    pub fn shape(&self) -> &[usize] {
        self.value.shape()
    }
}

/// Given the output gradient and which inputs want a gradient, the input gradients.
type BackwardFn = Box<dyn FnOnce(&Tensor, &[bool]) -> Result<Vec<Option<Tensor>>>>;

struct Node {
    op: &'static str,
    kind: String,
    scope: String,
    inputs: Vec<VarId>,
    output: VarId,
    backward: BackwardFn,
}

pub struct Tape {
    next_id: VarId,
    nodes: Vec<Node>,
    needs_grad: HashSet<VarId>,
    recording: bool,
    profile: Option<Profiler>,
    scope: String,
}

/// Where a step's time goes, by op kind and pass ("fwd" / "bwd"): seconds and calls.
/// Profiling waits for the device after every op, so it slows the step a little; it is for
/// attribution, not for the headline figure.
#[derive(Debug, Clone, Default)]
pub struct Profile {
    /// By op kind (convolutions by kernel size).
    pub entries: std::collections::BTreeMap<(String, &'static str), (f64, usize)>,
    /// By the layer (scope) the model was in when the op ran, in first-seen order.
    pub layers: Vec<(String, f64, f64)>,
}

impl Profile {
    fn add(&mut self, kind: String, pass: &'static str, seconds: f64) {
        let e = self.entries.entry((kind, pass)).or_insert((0.0, 0));
        e.0 += seconds;
        e.1 += 1;
    }

    fn add_layer(&mut self, layer: &str, pass: &'static str, seconds: f64) {
        let i = match self.layers.iter().position(|(l, _, _)| l == layer) {
            Some(i) => i,
            None => {
                self.layers.push((layer.to_string(), 0.0, 0.0));
                self.layers.len() - 1
            }
        };
        if pass == "fwd" {
            self.layers[i].1 += seconds;
        } else {
            self.layers[i].2 += seconds;
        }
    }

}

struct Profiler {
    last: std::time::Instant,
    profile: Profile,
}

/// Gradients by variable, as left by `Tape::backward`.
#[derive(Debug)]
pub struct Grads {
    grads: HashMap<VarId, Tensor>,
}

impl Grads {
    pub fn get(&self, v: &Var) -> Option<&Tensor> {
        self.grads.get(&v.id)
    }

    /// The gradient of `v`, or an error naming what is missing.
    pub fn of(&self, v: &Var) -> Result<&Tensor> {
        self.get(v).ok_or_else(|| Error::Tape(format!("no gradient reached variable {} {:?}", v.id, v.shape())))
    }
}

/// The profile label of an op: convolutions by kernel size, everything else by name.
fn op_kind(op: &'static str, inputs: &[&Var]) -> String {
    match (op, inputs.get(1)) {
        ("conv2d", Some(w)) if w.shape().len() == 4 => format!("conv {}x{}", w.shape()[2], w.shape()[3]),
        _ => op.to_string(),
    }
}

impl Default for Tape {
    fn default() -> Self {
        Tape::new()
    }
}

impl Tape {
    /// A tape that records for training.
    pub fn new() -> Tape {
        Tape { next_id: 0, nodes: Vec::new(), needs_grad: HashSet::new(), recording: true, profile: None, scope: String::new() }
    }

    /// A tape that records nothing: forward only.
    pub fn inference() -> Tape {
        Tape { recording: false, ..Tape::new() }
    }

    /// Times every op from now on (see `Profile`).
    pub fn enable_profile(&mut self) {
        self.profile = Some(Profiler { last: std::time::Instant::now(), profile: Profile::default() });
    }

    /// Names the layer the following ops belong to (for the profile's per-layer view).
    pub fn set_scope(&mut self, scope: &str) {
        if self.profile.is_some() && self.scope != scope {
            self.scope = scope.to_string();
        }
    }

    /// The profile gathered so far (forward ops; backward ones once `backward` ran).
    pub fn profile(&self) -> Option<&Profile> {
        self.profile.as_ref().map(|p| &p.profile)
    }

    pub fn is_recording(&self) -> bool {
        self.recording
    }

    /// Ops recorded so far.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    fn fresh(&mut self, value: Tensor) -> Var {
        let id = self.next_id;
        self.next_id += 1;
        Var { id, value }
    }

    /// A leaf whose gradient `backward` reports (a parameter).
    pub fn param(&mut self, value: Tensor) -> Var {
        let v = self.fresh(value);
        if self.recording {
            self.needs_grad.insert(v.id);
        }
        v
    }

    /// A leaf without gradient (an input image, a target).
    pub fn constant(&mut self, value: Tensor) -> Var {
        self.fresh(value)
    }

    /// Records the result of an op. `backward` runs only if some input needs a gradient.
    pub(crate) fn record(
        &mut self,
        op: &'static str,
        inputs: &[&Var],
        value: Tensor,
        backward: impl FnOnce(&Tensor, &[bool]) -> Result<Vec<Option<Tensor>>> + 'static,
    ) -> Var {
        let kind = op_kind(op, inputs);
        if let Some(p) = &mut self.profile {
            // The op's forward kernels were recorded since the last op: wait for them.
            let _ = value.gpu().sync();
            let now = std::time::Instant::now();
            let seconds = (now - p.last).as_secs_f64();
            p.profile.add(kind.clone(), "fwd", seconds);
            p.profile.add_layer(&self.scope, "fwd", seconds);
            p.last = now;
        }
        let out = self.fresh(value);
        if self.recording && inputs.iter().any(|v| self.needs_grad.contains(&v.id)) {
            self.needs_grad.insert(out.id);
            self.nodes.push(Node { op, kind, scope: self.scope.clone(), inputs: inputs.iter().map(|v| v.id).collect(), output: out.id, backward: Box::new(backward) });
        }
        out
    }

    /// Runs backward from a one-element `loss`, consuming the tape.
    pub fn backward(self, loss: &Var) -> Result<Grads> {
        self.backward_profiled(loss).map(|(g, _)| g)
    }

    /// As `backward`, also returning the profile when profiling was enabled.
    pub fn backward_profiled(mut self, loss: &Var) -> Result<(Grads, Option<Profile>)> {
        let mut profiler = self.profile.take();
        if !self.recording {
            return Err(Error::Tape("backward on an inference tape (it recorded nothing)".into()));
        }
        if loss.value.numel() != 1 {
            return Err(Error::Tape(format!("backward needs a scalar loss, got {:?}", loss.shape())));
        }
        let mut grads: HashMap<VarId, Tensor> = HashMap::new();
        if !self.needs_grad.contains(&loss.id) {
            return Ok((Grads { grads }, profiler.map(|p| p.profile)));
        }
        let gpu = loss.value.gpu().clone();
        grads.insert(loss.id, elementwise::full(loss.value.gpu(), loss.shape(), 1.0)?);
        let needs_grad = self.needs_grad;
        for node in self.nodes.into_iter().rev() {
            let Some(g) = grads.get(&node.output).cloned() else { continue };
            let started = std::time::Instant::now();
            let wanted: Vec<bool> = node.inputs.iter().map(|id| needs_grad.contains(id)).collect();
            let input_grads = (node.backward)(&g, &wanted)?;
            if input_grads.len() != node.inputs.len() {
                return Err(Error::Tape(format!("{}: backward gave {} gradients for {} inputs", node.op, input_grads.len(), node.inputs.len())));
            }
            for ((id, want), grad) in node.inputs.iter().zip(wanted).zip(input_grads) {
                let Some(grad) = grad.filter(|_| want) else { continue };
                let sum = match grads.remove(id) {
                    Some(prev) => elementwise::add(&prev, &grad)?,
                    None => grad,
                };
                grads.insert(*id, sum);
            }
            // Intermediate gradients are dropped as soon as their node has run.
            grads.remove(&node.output);
            if let Some(p) = &mut profiler {
                let _ = gpu.sync();
                let seconds = started.elapsed().as_secs_f64();
                p.profile.add(node.kind, "bwd", seconds);
                p.profile.add_layer(&node.scope, "bwd", seconds);
            }
        }
        Ok((Grads { grads }, profiler.map(|p| p.profile)))
    }
}
