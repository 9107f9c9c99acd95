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
    inputs: Vec<VarId>,
    output: VarId,
    backward: BackwardFn,
}

pub struct Tape {
    next_id: VarId,
    nodes: Vec<Node>,
    needs_grad: HashSet<VarId>,
    recording: bool,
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

impl Default for Tape {
    fn default() -> Self {
        Tape::new()
    }
}

impl Tape {
    /// A tape that records for training.
    pub fn new() -> Tape {
        Tape { next_id: 0, nodes: Vec::new(), needs_grad: HashSet::new(), recording: true }
    }

    /// A tape that records nothing: forward only.
    pub fn inference() -> Tape {
        Tape { recording: false, ..Tape::new() }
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
        let out = self.fresh(value);
        if self.recording && inputs.iter().any(|v| self.needs_grad.contains(&v.id)) {
            self.needs_grad.insert(out.id);
            self.nodes.push(Node { op, inputs: inputs.iter().map(|v| v.id).collect(), output: out.id, backward: Box::new(backward) });
        }
        out
    }

    /// Runs backward from a one-element `loss`, consuming the tape.
    pub fn backward(self, loss: &Var) -> Result<Grads> {
        if !self.recording {
            return Err(Error::Tape("backward on an inference tape (it recorded nothing)".into()));
        }
        if loss.value.numel() != 1 {
            return Err(Error::Tape(format!("backward needs a scalar loss, got {:?}", loss.shape())));
        }
        let mut grads: HashMap<VarId, Tensor> = HashMap::new();
        if !self.needs_grad.contains(&loss.id) {
            return Ok(Grads { grads });
        }
        grads.insert(loss.id, elementwise::full(loss.value.gpu(), loss.shape(), 1.0)?);
        let needs_grad = self.needs_grad;
        for node in self.nodes.into_iter().rev() {
            let Some(g) = grads.get(&node.output).cloned() else { continue };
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
        }
        Ok(Grads { grads })
    }
}
