//! A detector behind an Open Inference Protocol (KServe v2) server: Triton, KServe, Seldon
//! MLServer, OpenVINO Model Server and others speak it over REST.
//!
//! ```text
//! GET  {url}/v2/health/ready                                      → 200 when ready
//! GET  {url}/v2/models/{model}[/versions/{version}]               → name, inputs, outputs
//! POST {url}/v2/models/{model}[/versions/{version}]/infer
//! {"inputs": [{"name": "image",   "datatype": "UINT8", "shape": [H, W, 3], "data": [...]},
//!             {"name": "prompts", "datatype": "BYTES", "shape": [N],       "data": ["red block", ...]}],
//!  "parameters": {"box_threshold": 0.35}}
//! → {"outputs": [{"name": "boxes",  "datatype": "FP32",  "shape": [M, 4], "data": [x0, y0, x1, y1, ...]},
//!                {"name": "scores", "datatype": "FP32",  "shape": [M],    "data": [...]},
//!                {"name": "labels", "datatype": "BYTES", "shape": [M],    "data": ["red block", ...]}]}
//! ```
//!
//! That is trex's detector contract on OIP: the image is the request's search region, row-major
//! RGB; boxes are corners in pixels of the image sent; a label is the prompt it answers (BYTES)
//! or its index in `prompts` (an integer datatype). A model whose outputs come with an extra
//! unit dimension (`[M, 1]`, as MLServer's codecs write them) is read the same. The model's
//! metadata is read before the first inference, so that a model without these inputs is named
//! as such; once it has answered, its verdict is kept (a wrong model fails every call with the
//! same message, without asking again; a server that was down is asked again).

use crate::http::{Connection, Http};
use crate::server::{Detection, ResponseError, ServerError, excerpt};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::sync::OnceLock;
use std::time::Duration;
use trex_plugin_api::{Request, Roi};

/// Which model, on which server.
#[derive(Clone, Debug, PartialEq)]
pub struct OipModel {
    /// The model's name, as the server lists it.
    pub name: String,
    /// A version, when the server keeps several (`None`: the server's default).
    pub version: Option<String>,
}

/// A client of one model on one OIP server.
#[derive(Debug)]
pub struct OipClient {
    base: String,
    model: OipModel,
    http: Http,
    /// What the metadata said, once it answered: `Ok` when the model takes the contract's
    /// inputs, else why not.
    checked: OnceLock<Result<(), String>>,
}

/// What the server says about a model (the parts the client reads).
#[derive(Debug, Deserialize)]
pub struct ModelMetadata {
    /// The model's name.
    pub name: String,
    /// Its inputs (may be empty: not every server declares them).
    #[serde(default)]
    pub inputs: Vec<TensorMetadata>,
    /// Its outputs (may be empty).
    #[serde(default)]
    pub outputs: Vec<TensorMetadata>,
}

/// One declared tensor.
#[derive(Debug, Deserialize)]
pub struct TensorMetadata {
    /// Its name.
    pub name: String,
    /// Its datatype (`UINT8`, `FP32`, `BYTES`, …).
    pub datatype: String,
}

/// One output tensor of an answer.
#[derive(Debug, Deserialize)]
struct OutputTensor {
    name: String,
    datatype: String,
    shape: Vec<i64>,
    /// Row-major; flat or nested (the protocol allows both).
    data: Vec<Value>,
}

#[derive(Debug, Deserialize)]
struct InferResponse {
    outputs: Vec<OutputTensor>,
}

impl OipClient {
    /// A client of `model` at the server `url` (`http://` or `https://`, no path). No request is
    /// made until one is asked for.
    pub fn new(
        url: &str,
        model: OipModel,
        connection: &Connection,
        timeout: Duration,
    ) -> Result<OipClient, ServerError> {
        crate::server::check_url(url)?;
        Ok(OipClient {
            base: url.trim().trim_end_matches('/').to_string(),
            http: Http::new(url, connection, timeout),
            model,
            checked: OnceLock::new(),
        })
    }

    /// `{url}/v2/models/{model}[/versions/{version}]`.
    pub fn model_url(&self) -> String {
        let mut url = format!("{}/v2/models/{}", self.base, self.model.name);
        if let Some(version) = &self.model.version {
            url.push_str("/versions/");
            url.push_str(version);
        }
        url
    }

    /// Whether the server says it is ready (`GET /v2/health/ready` answers 200).
    pub fn ready(&self) -> Result<bool, ServerError> {
        let url = format!("{}/v2/health/ready", self.base);
        Ok(self.http.get(&url)?.status == 200)
    }

    /// The model's metadata. A 404 is [`ServerError::Model`], naming the model; any other
    /// failure status (a refused token, a server error) is [`ServerError::Status`].
    pub fn metadata(&self) -> Result<ModelMetadata, ServerError> {
        let url = self.model_url();
        let reply = self.http.get(&url)?;
        if reply.status == 404 {
            return Err(ServerError::Model {
                url,
                reason: format!(
                    "no model '{}' there (HTTP 404: {})",
                    self.model.name,
                    excerpt(&reply.body, 200)
                ),
            });
        }
        let text = reply.ok_or_status(&url)?;
        serde_json::from_str(&text).map_err(|source| ServerError::BadResponse {
            url,
            source: ResponseError::Json {
                source,
                body: excerpt(&text, 200),
            },
        })
    }

    /// Boxes for every prompt in the request's search region, in one inference, at or above
    /// `box_threshold`, in full-image pixels.
    pub fn detect(
        &self,
        request: &Request<'_>,
        prompts: &[&str],
        box_threshold: f64,
    ) -> Result<Vec<Detection>, ServerError> {
        self.check_model()?;
        let region = request.search_region();
        let url = format!("{}/infer", self.model_url());
        let body = infer_body(request, region, prompts, box_threshold);
        let text = self.http.post_json(&url, &body)?.ok_or_status(&url)?;
        let detections = parse_detections(&text, prompts)
            .map_err(|source| ServerError::BadResponse { url, source })?;
        Ok(crate::server::in_full_image(
            detections,
            region,
            box_threshold,
        ))
    }

    /// Reads the metadata until it answers, and keeps its verdict: the model takes `image`
    /// (UINT8) and `prompts` (BYTES), or declares no inputs at all.
    fn check_model(&self) -> Result<(), ServerError> {
        let verdict = match self.checked.get() {
            Some(verdict) => verdict,
            None => {
                // A failure to ask (down, refused, a 404) is not kept: it may pass.
                let metadata = self.metadata()?;
                self.checked.get_or_init(|| takes_the_contract(&metadata))
            }
        };
        verdict.clone().map_err(|reason| ServerError::Model {
            url: self.model_url(),
            reason,
        })
    }
}

/// `Ok` when the declared inputs include `image` (UINT8) and `prompts` (BYTES), or none are
/// declared (not every server declares them); else why not, naming what it takes.
fn takes_the_contract(metadata: &ModelMetadata) -> Result<(), String> {
    if metadata.inputs.is_empty() {
        return Ok(());
    }
    for (name, datatype) in [("image", "UINT8"), ("prompts", "BYTES")] {
        let declared = metadata.inputs.iter().find(|t| t.name == name);
        if declared.is_none_or(|t| !t.datatype.eq_ignore_ascii_case(datatype)) {
            let has: Vec<String> = metadata
                .inputs
                .iter()
                .map(|t| format!("{} ({})", t.name, t.datatype))
                .collect();
            return Err(format!(
                "model '{}' does not take trex's detector inputs: it needs '{name}' \
                 ({datatype}), and declares {}",
                metadata.name,
                has.join(", ")
            ));
        }
    }
    Ok(())
}

/// The inference request's JSON: the region's RGB as a UINT8 `[H, W, 3]` tensor and the
/// prompts as a BYTES `[N]` tensor. Serialised straight from the pixels (a `serde_json::Value`
/// of a 640×480 frame would be 921 600 boxed numbers).
fn infer_body(request: &Request<'_>, region: Roi, prompts: &[&str], box_threshold: f64) -> Vec<u8> {
    #[derive(Serialize)]
    struct Body<'a> {
        inputs: [Input<'a>; 2],
        parameters: Parameters,
    }
    #[derive(Serialize)]
    struct Input<'a> {
        name: &'static str,
        datatype: &'static str,
        shape: Vec<usize>,
        data: Data<'a>,
    }
    #[derive(Serialize)]
    #[serde(untagged)]
    enum Data<'a> {
        Uint8(&'a [u8]),
        Bytes(&'a [&'a str]),
    }
    #[derive(Serialize)]
    struct Parameters {
        box_threshold: f64,
    }
    let rgb = crate::server::region_rgb(request, region);
    let body = Body {
        inputs: [
            Input {
                name: "image",
                datatype: "UINT8",
                shape: vec![region.height as usize, region.width as usize, 3],
                data: Data::Uint8(&rgb),
            },
            Input {
                name: "prompts",
                datatype: "BYTES",
                shape: vec![prompts.len()],
                data: Data::Bytes(prompts),
            },
        ],
        parameters: Parameters { box_threshold },
    };
    // Plain data with string keys: serialising it cannot fail.
    serde_json::to_vec(&body).unwrap_or_default()
}

/// The answer's boxes, scores and labels as detections (box centres and sizes).
fn parse_detections(text: &str, prompts: &[&str]) -> Result<Vec<Detection>, ResponseError> {
    let response: InferResponse =
        serde_json::from_str(text).map_err(|source| ResponseError::Json {
            source,
            body: excerpt(text, 200),
        })?;
    let output = |name: &str| {
        response
            .outputs
            .iter()
            .find(|o| o.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = response.outputs.iter().map(|o| o.name.as_str()).collect();
                tensor_error(format!(
                    "no output '{name}' (the answer has {})",
                    names.join(", ")
                ))
            })
    };
    let boxes = numbers(output("boxes")?)?;
    let scores = numbers(output("scores")?)?;
    let labels = labels(output("labels")?, prompts)?;
    if boxes.len() % 4 != 0 || boxes.len() / 4 != scores.len() || scores.len() != labels.len() {
        return Err(tensor_error(format!(
            "{} box numbers (4 per box), {} scores and {} labels do not agree",
            boxes.len(),
            scores.len(),
            labels.len()
        )));
    }
    boxes
        .chunks_exact(4)
        .zip(scores)
        .zip(labels)
        .enumerate()
        .map(|(index, ((corners, confidence), class))| {
            let [x0, y0, x1, y1] = [corners[0], corners[1], corners[2], corners[3]];
            let sane =
                [x0, y0, x1, y1, confidence].iter().all(|v| v.is_finite()) && x1 >= x0 && y1 >= y0;
            if !sane {
                return Err(ResponseError::BadNumber { index, class });
            }
            Ok(Detection {
                class,
                confidence,
                x: (x0 + x1) / 2.0,
                y: (y0 + y1) / 2.0,
                width: x1 - x0,
                height: y1 - y0,
            })
        })
        .collect()
}

fn tensor_error(reason: String) -> ResponseError {
    ResponseError::Tensor { reason }
}

/// The tensor's elements, flattened, after checking there are as many as its shape says.
fn elements(tensor: &OutputTensor) -> Result<Vec<&Value>, ResponseError> {
    fn flatten<'v>(values: &'v [Value], out: &mut Vec<&'v Value>) {
        for v in values {
            match v {
                Value::Array(inner) => flatten(inner, out),
                other => out.push(other),
            }
        }
    }
    let mut flat = Vec::with_capacity(tensor.data.len());
    flatten(&tensor.data, &mut flat);
    let expected = tensor.shape.iter().try_fold(1u64, |n, &d| {
        u64::try_from(d).ok().and_then(|d| n.checked_mul(d))
    });
    if expected != Some(flat.len() as u64) {
        return Err(tensor_error(format!(
            "output '{}' has shape {:?} but {} elements",
            tensor.name,
            tensor.shape,
            flat.len()
        )));
    }
    Ok(flat)
}

fn numbers(tensor: &OutputTensor) -> Result<Vec<f64>, ResponseError> {
    elements(tensor)?
        .into_iter()
        .map(|v| {
            v.as_f64().ok_or_else(|| {
                tensor_error(format!(
                    "output '{}' ({}) holds {v}, not a number",
                    tensor.name, tensor.datatype
                ))
            })
        })
        .collect()
}

/// Labels as prompt texts: BYTES as they are, integers as indices into `prompts`.
fn labels(tensor: &OutputTensor, prompts: &[&str]) -> Result<Vec<String>, ResponseError> {
    let as_text = tensor.datatype.eq_ignore_ascii_case("BYTES");
    elements(tensor)?
        .into_iter()
        .map(|v| match v {
            Value::String(s) if as_text => Ok(s.clone()),
            Value::Number(n) if !as_text => n
                .as_u64()
                .and_then(|i| prompts.get(i as usize))
                .map(|p| p.to_string())
                .ok_or_else(|| {
                    tensor_error(format!(
                        "label {n} is not an index into the {} prompts",
                        prompts.len()
                    ))
                }),
            other => Err(tensor_error(format!(
                "output 'labels' ({}) holds {other}",
                tensor.datatype
            ))),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mlservers_answer_with_unit_dimensions_reads_as_detections() {
        // As MLServer 1.7 answered the colour-detector runtime in plugins/vision/tests/oip.
        let text = r#"{"model_name":"colour-detector","outputs":[
            {"name":"boxes","shape":[1,4],"datatype":"FP32","data":[0.0,0.0,40.0,2.0]},
            {"name":"scores","shape":[1,1],"datatype":"FP32","data":[1.0]},
            {"name":"labels","shape":[1,1],"datatype":"BYTES","data":["red block"]}]}"#;
        let d = parse_detections(text, &["red block", "green block"]).expect("detections");
        assert_eq!(d.len(), 1);
        assert_eq!(
            (d[0].x, d[0].y, d[0].width, d[0].height),
            (20.0, 1.0, 40.0, 2.0)
        );
        assert_eq!((d[0].class.as_str(), d[0].confidence), ("red block", 1.0));
    }

    #[test]
    fn nested_data_and_integer_labels_index_the_prompts() {
        let text = r#"{"outputs":[
            {"name":"boxes","shape":[2,4],"datatype":"FP64","data":[[1,2,3,4],[5,6,7,8]]},
            {"name":"scores","shape":[2],"datatype":"FP32","data":[0.5,0.9]},
            {"name":"labels","shape":[2],"datatype":"INT64","data":[1,0]}]}"#;
        let d = parse_detections(text, &["mug", "bowl"]).expect("detections");
        assert_eq!(d[0].class, "bowl");
        assert_eq!(d[1].class, "mug");
        assert_eq!((d[1].x, d[1].y), (6.0, 7.0));
    }

    #[test]
    fn answers_that_do_not_fit_the_contract_say_why() {
        let cases = [
            (r#"{"outputs":[]}"#, "no output 'boxes'"),
            (
                r#"{"outputs":[{"name":"boxes","shape":[1,4],"datatype":"FP32","data":[1,2,3]},
                 {"name":"scores","shape":[1],"datatype":"FP32","data":[1]},
                 {"name":"labels","shape":[1],"datatype":"BYTES","data":["a"]}]}"#,
                "shape [1, 4] but 3 elements",
            ),
            (
                r#"{"outputs":[{"name":"boxes","shape":[1,4],"datatype":"FP32","data":[1,2,3,4]},
                 {"name":"scores","shape":[2],"datatype":"FP32","data":[1,1]},
                 {"name":"labels","shape":[2],"datatype":"BYTES","data":["a","b"]}]}"#,
                "do not agree",
            ),
            (
                r#"{"outputs":[{"name":"boxes","shape":[1,4],"datatype":"FP32","data":[1,2,3,4]},
                 {"name":"scores","shape":[1],"datatype":"FP32","data":[1]},
                 {"name":"labels","shape":[1],"datatype":"INT64","data":[7]}]}"#,
                "label 7 is not an index into the 1 prompts",
            ),
        ];
        for (text, expected) in cases {
            let err = parse_detections(text, &["a"]).unwrap_err();
            assert!(err.to_string().contains(expected), "{err}");
        }
        let inverted = r#"{"outputs":[{"name":"boxes","shape":[1,4],"datatype":"FP32","data":[5,2,3,4]},
             {"name":"scores","shape":[1],"datatype":"FP32","data":[1]},
             {"name":"labels","shape":[1],"datatype":"BYTES","data":["a"]}]}"#;
        assert!(matches!(
            parse_detections(inverted, &["a"]),
            Err(ResponseError::BadNumber { index: 0, .. })
        ));
    }
}
