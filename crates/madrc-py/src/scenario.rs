//! `RawScenario`: a validated scenario held in Rust, with field access by dotted path through
//! TOML values (so that `inf` and integers keep their TOML meaning). The Python class
//! `madrc.Scenario` wraps it.

use crate::errors::{guard, scenario_error};
use madrc::scenario::{Model, Scenario};
use pyo3::exceptions::{PyKeyError, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde::Deserialize;

/// A scenario, validated: every instance builds (`Scenario::build` succeeded).
#[pyclass(module = "madrc._madrc", name = "RawScenario", frozen)]
#[derive(Clone)]
pub struct RawScenario {
    /// The scenario as written.
    pub scenario: Scenario,
    /// What errors and summaries call it (a file name or "built-in paper scenario").
    pub name: String,
    /// The scenario built (validated once, when the RawScenario was made).
    pub model: Model,
}

impl RawScenario {
    /// Validates `scenario`; an invalid one is a `ScenarioError` naming `name` and the field.
    pub fn new(scenario: Scenario, name: String) -> PyResult<Self> {
        let model = scenario
            .build()
            .map_err(|e| scenario_error(format!("{name}: {e}")))?;
        Ok(RawScenario {
            scenario,
            name,
            model,
        })
    }

    fn insert(
        &self,
        root: &mut toml::Value,
        path: &[String],
        new: Option<toml::Value>,
    ) -> PyResult<()> {
        let mut at = root;
        for (i, key) in path.iter().enumerate() {
            let t = match at {
                toml::Value::Table(t) => t,
                _ => {
                    return Err(scenario_error(format!(
                        "{}: `{}` is not a section",
                        self.name,
                        dotted(&path[..i])
                    )))
                }
            };
            if i + 1 == path.len() {
                match new {
                    Some(v) => {
                        t.insert(key.clone(), v);
                    }
                    None => {
                        t.remove(key);
                    }
                }
                return Ok(());
            }
            at = t
                .entry(key.clone())
                .or_insert_with(|| toml::Value::Table(Default::default()));
        }
        Ok(())
    }

    fn value(&self) -> toml::Value {
        toml::Value::try_from(&self.scenario).unwrap_or(toml::Value::Table(Default::default()))
    }
}

/// A Python value as a TOML value (numbers, booleans, strings, lists, dicts).
pub fn to_toml(obj: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(obj.extract()?));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(obj.extract()?));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(obj.extract()?));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(obj.extract()?));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut t = toml::map::Map::new();
        for (k, v) in d.iter() {
            t.insert(k.extract::<String>()?, to_toml(&v)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() || obj.hasattr("tolist")? {
        let seq = if obj.hasattr("tolist")? {
            obj.call_method0("tolist")?
        } else {
            obj.clone()
        };
        if !(seq.is_instance_of::<PyList>() || seq.is_instance_of::<PyTuple>()) {
            // A numpy scalar: its tolist() is a Python number.
            return to_toml(&seq);
        }
        let mut v = Vec::new();
        for item in seq.try_iter()? {
            v.push(to_toml(&item?)?);
        }
        return Ok(toml::Value::Array(v));
    }
    Err(PyTypeError::new_err(format!(
        "cannot use a {} in a scenario: allowed numbers, booleans, strings, lists and dicts",
        obj.get_type().name()?
    )))
}

/// A TOML value as a Python object.
pub fn from_toml<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(x) => x.into_pyobject(py)?.into_any(),
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(from_toml(py, x)?)?;
            }
            l.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, from_toml(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A parser's message on one line (TOML's name the field on a second line).
pub fn one_line(msg: &str) -> String {
    msg.trim_end().replace('\n', " ")
}

/// A `RawScenario`, or the `_raw` of a Python `madrc.Scenario`.
pub fn raw_of(obj: &Bound<'_, PyAny>) -> PyResult<RawScenario> {
    if let Ok(r) = obj.cast::<RawScenario>() {
        return Ok(r.get().clone());
    }
    let inner = obj
        .getattr("_raw")
        .map_err(|_| PyTypeError::new_err("expected a madrc.Scenario"))?;
    let r = inner
        .cast::<RawScenario>()
        .map_err(|_| PyTypeError::new_err("expected a madrc.Scenario"))?;
    Ok(r.get().clone())
}

fn dotted(path: &[String]) -> String {
    path.join(".")
}

#[pymethods]
impl RawScenario {
    /// The paper's scenario (section 5): the EHA of eq. (1) with valve-flow b and dead-zone.
    #[staticmethod]
    fn paper() -> PyResult<Self> {
        guard(|| Self::new(Scenario::paper(), "built-in paper scenario".into()))
    }

    /// The paper's scenario with its parameter box and distributions (`[uncertainty]`).
    #[staticmethod]
    fn paper_uncertain() -> PyResult<Self> {
        guard(|| {
            Self::new(
                Scenario::paper_uncertain(),
                "built-in paper-uncertain scenario".into(),
            )
        })
    }

    /// Parses and validates TOML text; `path` names the source in messages.
    #[staticmethod]
    #[pyo3(signature = (text, path = "<string>"))]
    fn from_toml(text: &str, path: &str) -> PyResult<Self> {
        guard(|| {
            let s = Scenario::from_toml(text, path).map_err(scenario_error)?;
            Self::new(s, path.to_string())
        })
    }

    /// Reads, parses and validates a scenario file.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        guard(|| {
            let (scenario, model) = Scenario::load(&path).map_err(scenario_error)?;
            Ok(RawScenario {
                scenario,
                name: path.display().to_string(),
                model,
            })
        })
    }

    /// The scenario as TOML that `from_toml` accepts unchanged.
    fn to_toml(&self) -> String {
        self.scenario.to_toml()
    }

    /// What messages call the scenario.
    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// The whole scenario as nested dicts.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        from_toml(py, &self.value())
    }

    /// A scenario from nested dicts (as `to_dict` gives), validated.
    #[staticmethod]
    #[pyo3(signature = (d, name = "<dict>"))]
    fn from_dict(d: &Bound<'_, PyAny>, name: &str) -> PyResult<Self> {
        let v = to_toml(d)?;
        guard(|| {
            let s = Scenario::deserialize(v)
                .map_err(|e| scenario_error(format!("{name}: {}", one_line(&e.to_string()))))?;
            Self::new(s, name.to_string())
        })
    }

    /// The value at `path` (section and field names): a dict for a section, None when the
    /// optional field is absent.
    fn get<'py>(&self, py: Python<'py>, path: Vec<String>) -> PyResult<Bound<'py, PyAny>> {
        let mut v = self.value();
        for key in &path {
            v = match v {
                toml::Value::Table(mut t) => match t.remove(key) {
                    Some(x) => x,
                    None => return Ok(py.None().into_bound(py)),
                },
                _ => {
                    return Err(PyKeyError::new_err(format!(
                        "`{}` is not a section",
                        dotted(&path)
                    )))
                }
            };
        }
        from_toml(py, &v)
    }

    /// A copy with the value at `path` replaced by `value`, validated; the error names the
    /// field. `value = None` removes an optional field.
    fn with_value(&self, path: Vec<String>, value: &Bound<'_, PyAny>) -> PyResult<Self> {
        self.with_values(vec![(path, value.clone())])
    }

    /// A copy with every `(path, value)` of `changes` applied, then validated once (for
    /// changes that are only valid together, such as `w0` in place of `observer_gains`).
    fn with_values(&self, changes: Vec<(Vec<String>, Bound<'_, PyAny>)>) -> PyResult<Self> {
        let mut converted = Vec::with_capacity(changes.len());
        for (path, value) in &changes {
            if path.is_empty() {
                return Err(scenario_error("an empty field path"));
            }
            let v = if value.is_none() {
                None
            } else {
                Some(to_toml(value)?)
            };
            converted.push((path.clone(), v));
        }
        guard(|| {
            let mut root = self.value();
            for (path, new) in &converted {
                self.insert(&mut root, path, new.clone())?;
            }
            let shown = |(path, new): &(Vec<String>, Option<toml::Value>)| {
                format!(
                    "field `{}` = {}",
                    dotted(path),
                    new.as_ref().map_or("None".to_string(), |v| v.to_string())
                )
            };
            let fields: Vec<String> = converted.iter().map(shown).collect();
            let s = Scenario::deserialize(root).map_err(|e| {
                scenario_error(format!(
                    "{}: {}: {}",
                    self.name,
                    fields.join(", "),
                    one_line(&e.to_string())
                ))
            })?;
            Self::new(s, self.name.clone())
        })
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.scenario == other.scenario
    }
}
