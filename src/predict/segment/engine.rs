//! Runs a graph with several named float inputs and outputs on either backend. tract needs
//! concrete shapes, so it keeps one optimised plan per set of input shapes (the decoder's point
//! count varies by prompt; the in-graph-preprocessing encoder's image size by dataset), keeping
//! only the outputs asked for so that nothing else (the decoder's `masks`) is computed.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use tract_onnx::prelude::*;

use crate::predict::network::runtime::{self, Backend};
use crate::predict::network::{LoadOptions, use_threads};

/// One input: name, shape, values.
pub type Feed<'a> = (&'a str, Vec<usize>, &'a [f32]);

/// One output: shape, values.
pub type Output = (Vec<usize>, Vec<f32>);

type Plans = HashMap<Vec<Vec<usize>>, Arc<TypedRunnableModel>>;

enum Inner {
    Tract { proto: Box<tract_onnx::pb::ModelProto>, inputs: Vec<String>, plans: Mutex<Plans> },
    Ort(Mutex<ort::session::Session>),
}

/// A loaded graph and the outputs read from it.
pub struct Engine {
    inner: Inner,
    outputs: Vec<String>,
    /// Which backend runs it.
    pub backend: Backend,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine").field("backend", &self.backend).field("outputs", &self.outputs).finish()
    }
}

/// Most tract plans kept per graph (one per distinct point count or image size seen).
const MAX_PLANS: usize = 16;

impl Engine {
    /// Prepares a graph; `inputs` are its feed names in graph order, `outputs` the ones to read.
    pub fn new(
        proto: tract_onnx::pb::ModelProto,
        inputs: Vec<String>,
        outputs: Vec<String>,
        options: &LoadOptions,
    ) -> Result<Self, String> {
        let threads = options.thread_count();
        let backend = options.resolve_backend();
        let inner = match backend {
            Backend::Tract => {
                use_threads(threads);
                Inner::Tract { proto: Box::new(proto), inputs, plans: Mutex::new(HashMap::new()) }
            }
            Backend::Ort => {
                let env = runtime::ort_environment(options.ort_library.as_deref())?;
                let bytes = prost::Message::encode_to_vec(&proto);
                Inner::Ort(Mutex::new(runtime::ort_session(env, &bytes, threads)?))
            }
        };
        Ok(Self { inner, outputs, backend })
    }

    /// Runs the graph; returns the asked-for outputs in order, each as (shape, values).
    pub fn run(&self, feeds: &[Feed<'_>]) -> Result<Vec<Output>, String> {
        for (name, shape, data) in feeds {
            if shape.iter().product::<usize>() != data.len() {
                return Err(format!("{name}: {} values for shape {shape:?}", data.len()));
            }
        }
        match &self.inner {
            Inner::Tract { proto, inputs, plans } => {
                let ordered: Vec<&Feed<'_>> = inputs
                    .iter()
                    .map(|n| feeds.iter().find(|f| f.0 == n).ok_or_else(|| format!("no value for input {n}")))
                    .collect::<Result<_, _>>()?;
                let key: Vec<Vec<usize>> = ordered.iter().map(|f| f.1.clone()).collect();
                let plan = {
                    let mut plans = plans.lock().map_err(|_| "a run panicked".to_string())?;
                    match plans.get(&key) {
                        Some(p) => p.clone(),
                        None => {
                            let plan = tract_plan(proto, &key, &self.outputs)?;
                            if plans.len() >= MAX_PLANS {
                                plans.clear();
                            }
                            plans.insert(key, plan.clone());
                            plan
                        }
                    }
                };
                let failed = |e: TractError| format!("{e:#}");
                let tensors: TVec<TValue> = ordered
                    .iter()
                    .map(|(_, shape, data)| Tensor::from_shape(shape, data).map(TValue::from).map_err(failed))
                    .collect::<Result<_, _>>()?;
                let out = plan.run(tensors).map_err(failed)?;
                out.iter()
                    .map(|t| {
                        let view = t.to_plain_array_view::<f32>().map_err(failed)?;
                        Ok((view.shape().to_vec(), view.iter().copied().collect()))
                    })
                    .collect()
            }
            Inner::Ort(session) => {
                let mut session = session.lock().map_err(|_| "a run panicked".to_string())?;
                let mut values = Vec::with_capacity(feeds.len());
                for (name, shape, data) in feeds {
                    let dims: Vec<i64> = shape.iter().map(|&d| d as i64).collect();
                    let tensor = ort::value::TensorRef::from_array_view((dims, *data)).map_err(|e| e.to_string())?;
                    values.push((std::borrow::Cow::Borrowed(*name), ort::session::SessionInputValue::from(tensor)));
                }
                let mut selector = ort::session::OutputSelector::no_default();
                for name in &self.outputs {
                    selector = selector.with(name.clone());
                }
                let options = ort::session::RunOptions::new().map_err(|e| e.to_string())?.with_outputs(selector);
                let outputs = session.run_with_options(values, &options).map_err(|e| e.to_string())?;
                self.outputs
                    .iter()
                    .map(|name| {
                        let value = outputs.get(name.as_str()).ok_or_else(|| format!("no output {name}"))?;
                        let (shape, data) = value.try_extract_tensor::<f32>().map_err(|e| e.to_string())?;
                        let shape: Vec<usize> = shape.iter().map(|&d| d.max(0) as usize).collect();
                        Ok((shape, data.to_vec()))
                    })
                    .collect()
            }
        }
    }
}

fn tract_plan(
    proto: &tract_onnx::pb::ModelProto,
    shapes: &[Vec<usize>],
    outputs: &[String],
) -> Result<Arc<TypedRunnableModel>, String> {
    let failed = |e: TractError| format!("tract: {e:#}");
    // tract's loader can panic on a hostile graph; what it built is dropped, so a panic is only an error.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut model = tract_onnx::onnx().model_for_proto_model(proto).map_err(failed)?;
        for (i, shape) in shapes.iter().enumerate() {
            model = model.with_input_fact(i, f32::fact(shape).into()).map_err(failed)?;
        }
        model.select_outputs_by_name(outputs.iter().map(String::as_str)).map_err(failed)?;
        model.into_optimized().map_err(failed)?.into_runnable().map_err(failed)
    }))
    .unwrap_or_else(|_| Err("tract cannot load this graph (it panicked while reading it)".into()))
}
