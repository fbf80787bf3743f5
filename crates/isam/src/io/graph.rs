//! Graph files: a factor graph and its values in any registered kind, written and read through the
//! kind registry ([`crate::registry`]), so a graph built through the API (with user variable and
//! factor kinds, robust kernels, priors) is saved whole and reads back to the same factors and
//! values, bit for bit.
//!
//! Format: the line [`GRAPH_MAGIC`], then one JSON document
//! `{"variables": [[key, {"kind", "coords"}], ...], "factors": [{"kind", "keys", "measurement",
//! "value", "sqrt_information", "robust"}, ...]}` (keys are packed [`Key`] values; numbers in shortest
//! round-trip form). Unlike g2o it holds every kind; unlike a checkpoint it holds no solver state.

use crate::error::{Error, Result};
use crate::factors::Factor;
use crate::key::Key;
use crate::registry::{self, SavedFactor, SavedVariable};
use crate::values::Values;
use std::path::Path;

/// The first line of every graph file.
pub const GRAPH_MAGIC: &str = "ISAM-RS GRAPH 1";

#[derive(serde::Serialize, serde::Deserialize)]
struct SavedGraph {
    variables: Vec<(u64, SavedVariable)>,
    factors: Vec<SavedFactor>,
}

/// A graph read back: its factors and values.
#[derive(Debug)]
pub struct Graph {
    /// The factors, in file order.
    pub factors: Vec<Box<dyn Factor>>,
    /// The values, in file order.
    pub values: Values,
}

/// The graph file text of `factors` and `values`; an error names a kind that is not registered.
pub fn graph_to_string(factors: &[Box<dyn Factor>], values: &Values) -> Result<String> {
    let saved = SavedGraph {
        variables: values.iter().map(|(k, v)| Ok((k.0, registry::save_variable(v)?))).collect::<Result<_>>()?,
        factors: factors.iter().map(|f| registry::save_factor(f.as_ref())).collect::<Result<_>>()?,
    };
    let body = serde_json::to_string(&saved).map_err(|e| Error::InvalidInput(format!("graph: cannot encode: {e}")))?;
    Ok(format!("{GRAPH_MAGIC}\n{body}\n"))
}

/// Write a graph file (see the module docs), e.g. a solver's own graph and estimate:
/// `write_graph(path, isam.graph().factors(), &isam.estimate())`.
pub fn write_graph(path: &Path, factors: &[Box<dyn Factor>], values: &Values) -> Result<()> {
    let text = graph_to_string(factors, values)?;
    crate::files::write_atomically(path, text.as_ref())
}

/// A graph from graph file text; `file` names it in errors.
pub fn graph_from_str(text: &str, file: &Path) -> Result<Graph> {
    let parse = |message: String| Error::Parse { file: file.to_path_buf(), line: 0, message };
    let (magic, body) = text.split_once('\n').unwrap_or((text, ""));
    if magic.trim_end() != GRAPH_MAGIC {
        return Err(parse(format!("not a graph file (the first line is not '{GRAPH_MAGIC}')")));
    }
    let saved: SavedGraph = serde_json::from_str(body).map_err(|e| parse(format!("damaged or truncated content: {e}")))?;
    let mut values = Values::new();
    for (key, v) in &saved.variables {
        let value = registry::load_variable(v).map_err(|e| parse(format!("variable {}: {e}", Key(*key))))?;
        values.insert(Key(*key), value).map_err(|e| parse(e.to_string()))?;
    }
    let factors = saved
        .factors
        .iter()
        .enumerate()
        .map(|(i, f)| registry::load_factor(f).map_err(|e| parse(format!("factor {i} ({}): {e}", f.kind))))
        .collect::<Result<_>>()?;
    Ok(Graph { factors, values })
}

/// Read a graph file written by [`write_graph`].
pub fn read_graph(path: &Path) -> Result<Graph> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
    graph_from_str(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{BetweenPose2, Prior, Robust, RobustKernel};
    use crate::geometry::Pose2;
    use crate::noise::Gaussian;

    #[test]
    fn a_graph_reads_back_bit_for_bit_and_damage_is_an_error() {
        let noise = Gaussian::from_sigmas(&[0.1, 0.2, 0.03]).unwrap();
        let factors: Vec<Box<dyn Factor>> = vec![
            Box::new(Prior::new(Key::pose(0), Pose2::new(0.0, 0.0, 0.0), noise.clone()).unwrap()),
            Box::new(
                Robust::new(
                    Box::new(BetweenPose2::new(Key::pose(0), Key::pose(1), Pose2::new(1.0, 0.1, 0.3), noise).unwrap()),
                    RobustKernel::Huber(1.345),
                )
                .unwrap(),
            ),
        ];
        let mut values = Values::new();
        values.insert(Key::pose(0), Pose2::new(0.0, 0.0, 0.0)).unwrap();
        values.insert(Key::pose(1), Pose2::new(1.0 / 3.0, 0.1, std::f64::consts::PI)).unwrap();
        let text = graph_to_string(&factors, &values).unwrap();
        let back = graph_from_str(&text, Path::new("g")).unwrap();
        assert_eq!(graph_to_string(&back.factors, &back.values).unwrap(), text);
        assert_eq!(back.values.get(Key::pose(1)), values.get(Key::pose(1)));
        assert_eq!(back.factors[1].robust_kernel(), Some(RobustKernel::Huber(1.345)));
        let e = graph_from_str(&text[..text.len() / 2], Path::new("g")).unwrap_err();
        assert!(e.to_string().contains("damaged"), "{e}");
        let e = graph_from_str(&text.replace("\"Pose2\"", "\"Pose9\""), Path::new("g")).unwrap_err();
        assert!(e.to_string().contains("Pose9"), "{e}");
    }
}
