//! `meshwatch._native`: the Rust half of the `meshwatch` Python package.
//!
//! This file only speaks Python: it converts arguments, releases the GIL
//! while the work runs (`Python::detach`), turns errors and panics into
//! `meshwatch.MeshwatchError`, and hands tables over through the Arrow
//! PyCapsule interface (no copy). The work is the `meshwatch` library's,
//! the same code the CLI runs: `calls` says what each function asks of
//! it, `pieces` splits `tune` into a campaign's tasks and merges them
//! back, `tables` turns the results into Arrow.

mod calls;
mod pieces;
mod tables;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use arrow_array::ffi::FFI_ArrowSchema;
use arrow_array::ffi_stream::{ArrowArrayStreamReader, FFI_ArrowArrayStream};
use arrow_array::{RecordBatch, RecordBatchIterator};
use arrow_schema::{ArrowError, SchemaRef};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::{PyCapsule, PyDict};

create_exception!(
    meshwatch,
    MeshwatchError,
    PyException,
    "A meshwatch failure. The message is the one the `meshwatch` CLI prints \
     after `meshwatch: error:`: it names the file, and where it applies the \
     topic, the log time and the field."
);

/// Runs `work` with the GIL released; its error, or a panic, becomes a
/// `MeshwatchError` (a panic must not cross into Python as
/// `PanicException`, which is no `Exception`).
fn run<T, F>(py: Python<'_>, work: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> anyhow::Result<T> + Send,
{
    match py.detach(|| catch_unwind(AssertUnwindSafe(work))) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(MeshwatchError::new_err(format!("{e:#}"))),
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(no message)".into());
            Err(MeshwatchError::new_err(format!(
                "internal error: meshwatch panicked: {what} (this is a bug in meshwatch)"
            )))
        }
    }
}

/// An Arrow table owned by Rust. Anything that speaks the Arrow PyCapsule
/// interface (`pyarrow.table`, `polars.from_arrow`, ...) reads it in place.
#[pyclass(frozen, module = "meshwatch._native")]
pub(crate) struct Table {
    schema: SchemaRef,
    batches: Vec<RecordBatch>,
}

impl Table {
    fn one(batch: RecordBatch) -> Table {
        Table {
            schema: batch.schema(),
            batches: vec![batch],
        }
    }
}

#[pymethods]
impl Table {
    /// Arrow PyCapsule interface: a new stream over the same batches (they
    /// are reference-counted, not copied).
    #[pyo3(signature = (requested_schema=None))]
    fn __arrow_c_stream__<'py>(
        &self,
        py: Python<'py>,
        requested_schema: Option<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyCapsule>> {
        // The protocol lets a producer ignore a schema it cannot honour.
        let _ = requested_schema;
        let reader = RecordBatchIterator::new(
            self.batches.clone().into_iter().map(Ok::<_, ArrowError>),
            self.schema.clone(),
        );
        let stream = FFI_ArrowArrayStream::new(Box::new(reader));
        PyCapsule::new_with_value(py, stream, c"arrow_array_stream")
    }

    fn __arrow_c_schema__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyCapsule>> {
        let schema = FFI_ArrowSchema::try_from(self.schema.as_ref())
            .map_err(|e| MeshwatchError::new_err(e.to_string()))?;
        PyCapsule::new_with_value(py, schema, c"arrow_schema")
    }

    #[getter]
    fn num_rows(&self) -> usize {
        self.batches.iter().map(|b| b.num_rows()).sum()
    }

    #[getter]
    fn column_names(&self) -> Vec<String> {
        self.schema
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect()
    }

    fn __len__(&self) -> usize {
        self.num_rows()
    }

    fn __repr__(&self) -> String {
        format!(
            "meshwatch._native.Table({} rows, columns {:?})",
            self.num_rows(),
            self.column_names()
        )
    }

    /// Addresses of the buffers of column `name` in each batch (validity
    /// first when present, then data/offsets): for tests that check a
    /// consumer reads Rust's memory in place.
    fn buffer_addresses(&self, name: &str) -> PyResult<Vec<Vec<usize>>> {
        let i = self
            .schema
            .index_of(name)
            .map_err(|e| MeshwatchError::new_err(e.to_string()))?;
        Ok(self
            .batches
            .iter()
            .map(|b| {
                let d = b.column(i).to_data();
                d.buffers()
                    .iter()
                    .map(|buf| buf.as_ptr() as usize)
                    .collect()
            })
            .collect())
    }
}

/// Reads any object with `__arrow_c_stream__` (a pyarrow.Table, ...).
fn import_table(obj: &Bound<'_, PyAny>) -> PyResult<Vec<RecordBatch>> {
    let capsule = obj.call_method0("__arrow_c_stream__")?;
    let capsule = capsule.cast::<PyCapsule>()?;
    let ptr = capsule.pointer_checked(Some(c"arrow_array_stream"))?;
    // SAFETY: a capsule named arrow_array_stream holds an FFI_ArrowArrayStream;
    // from_raw moves it out and leaves a released one behind, as the
    // protocol asks of a consumer.
    let reader = unsafe { ArrowArrayStreamReader::from_raw(ptr.as_ptr().cast()) }
        .map_err(|e| MeshwatchError::new_err(e.to_string()))?;
    reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| MeshwatchError::new_err(e.to_string()))
}

/// `meshwatch info --json` of the recordings (the JSON text); `mission`: a
/// mission file whose `[[topics]]` map a team's own types.
#[pyfunction]
#[pyo3(signature = (paths, msg_paths=Vec::new(), scan=false, mission=None, sets=Vec::new()))]
fn info(
    py: Python<'_>,
    paths: Vec<String>,
    msg_paths: Vec<PathBuf>,
    scan: bool,
    mission: Option<PathBuf>,
    sets: Vec<String>,
) -> PyResult<String> {
    let mission = calls::mission_options(mission.map(calls::MissionArg::Path), sets, None);
    run(py, move || calls::info(&paths, &msg_paths, scan, &mission))
}

/// Simulates a scenario into a log; what was written, as a dict.
#[pyfunction]
#[pyo3(signature = (scenario, out, format="mcap".to_string(), seed=None, duration=None, robots=None, rate=None, sets=Vec::new(), timing=None, latency_steps=None, phases=None, jitter_ms=None, packet_loss=None))]
#[allow(clippy::too_many_arguments)]
fn simulate<'py>(
    py: Python<'py>,
    scenario: String,
    out: PathBuf,
    format: String,
    seed: Option<u64>,
    duration: Option<f64>,
    robots: Option<usize>,
    rate: Option<f64>,
    sets: Vec<String>,
    timing: Option<String>,
    latency_steps: Option<u32>,
    phases: Option<String>,
    jitter_ms: Option<f64>,
    packet_loss: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let req = calls::SimulateRequest {
        scenario,
        out: out.clone(),
        format,
        sets,
        options: meshwatch_sim::SimOptions {
            seed,
            duration,
            robots,
            rate,
            latency_steps,
            jitter_ms,
            packet_loss,
            ..Default::default()
        },
        timing,
        phases,
    };
    let s = run(py, move || calls::simulate(req))?;
    let d = PyDict::new(py);
    d.set_item("path", out)?;
    d.set_item("format", s.format)?;
    d.set_item("robots", s.robots)?;
    d.set_item("simulated_s", s.simulated_s)?;
    d.set_item("messages", s.messages)?;
    d.set_item("topics", s.topics)?;
    d.set_item("seed", s.seed)?;
    d.set_item("discoveries", s.discoveries)?;
    Ok(d)
}

/// What `analyze` returns before the Python wrapper makes a `Report` of it.
#[pyclass(frozen, module = "meshwatch._native")]
pub(crate) struct Analysis {
    #[pyo3(get)]
    json: String,
    #[pyo3(get)]
    summary: String,
    #[pyo3(get)]
    incomplete: bool,
    #[pyo3(get)]
    doubts: bool,
    /// Why no pair was judged, when none was (the CLI exits 4).
    #[pyo3(get)]
    nothing_judged: Option<String>,
    #[pyo3(get)]
    events: Py<Table>,
    #[pyo3(get)]
    samples: Py<Table>,
    #[pyo3(get)]
    verdicts: Py<Table>,
    #[pyo3(get)]
    object_estimates: Py<Table>,
    /// (path, bytes, entities) of the `.rrd` written, if any.
    #[pyo3(get)]
    rrd: Option<(PathBuf, Option<u64>, usize)>,
}

/// A mission file argument: a path, or (name, text) already read.
fn mission_arg(path: Option<PathBuf>, text: Option<(String, String)>) -> Option<calls::MissionArg> {
    text.map(|(name, text)| calls::MissionArg::Text(name, text))
        .or(path.map(calls::MissionArg::Path))
}

/// Replays recordings through the detectors, as `meshwatch analyze`.
#[pyfunction]
#[pyo3(signature = (paths, mission=None, sets=Vec::new(), profile=None, msg_paths=Vec::new(), rrd=None, observer=None, residuals=false, series=true))]
#[allow(clippy::too_many_arguments)]
fn analyze(
    py: Python<'_>,
    paths: Vec<String>,
    mission: Option<PathBuf>,
    sets: Vec<String>,
    profile: Option<String>,
    msg_paths: Vec<PathBuf>,
    rrd: Option<PathBuf>,
    observer: Option<String>,
    residuals: bool,
    series: bool,
) -> PyResult<Analysis> {
    let req = calls::AnalyzeRequest {
        paths,
        msg_paths,
        mission: calls::mission_options(mission_arg(mission, None), sets, profile),
        rrd,
        observer,
        residuals,
        series,
    };
    let (json, summary, flags, tables, rrd) = run(py, move || {
        let a = calls::analyze(req)?;
        let report = &a.outcome.report;
        let json = serde_json::to_string(report).expect("a report serialises");
        let tables = [
            tables::events(&a)?,
            tables::samples(&a)?,
            tables::verdicts(&a)?,
            tables::object_estimates(&a)?,
        ];
        let flags = (
            a.outcome.incomplete,
            report.has_doubts(),
            report.nothing_judged(),
        );
        Ok((json, report.summary(), flags, tables, a.drawn))
    })?;
    let [events, samples, verdicts, objects] = tables;
    Ok(Analysis {
        json,
        summary,
        incomplete: flags.0,
        doubts: flags.1,
        nothing_judged: flags.2,
        events: Py::new(py, Table::one(events))?,
        samples: Py::new(py, Table::one(samples))?,
        verdicts: Py::new(py, Table::one(verdicts))?,
        object_estimates: Py::new(py, Table::one(objects))?,
        rrd,
    })
}

/// `meshwatch tune`: the sweep's rows (as a table) and their CSV text.
#[pyfunction]
#[pyo3(signature = (logs, grids, mission=None, sets=Vec::new(), profile=None, jobs=None, out=None, rrd=None, png=None))]
#[allow(clippy::too_many_arguments)]
fn tune(
    py: Python<'_>,
    logs: Vec<String>,
    grids: Vec<String>,
    mission: Option<PathBuf>,
    sets: Vec<String>,
    profile: Option<String>,
    jobs: Option<usize>,
    out: Option<PathBuf>,
    rrd: Option<PathBuf>,
    png: Option<PathBuf>,
) -> PyResult<(Table, String)> {
    let req = calls::TuneRequest {
        logs,
        grids,
        mission: calls::mission_options(mission_arg(mission, None), sets, profile),
        jobs,
        out,
        rrd,
        png,
    };
    let (batch, csv) = run(py, move || {
        let rows = calls::tune(req)?;
        let keys = row_keys(&rows);
        Ok((
            tables::rows(&rows, &keys)?,
            meshwatch_analyze::to_csv(&rows),
        ))
    })?;
    Ok((Table::one(batch), csv))
}

/// The grid keys in the order of tune's columns (sorted, as a row's
/// setting map holds them).
fn row_keys(rows: &[meshwatch_analyze::Row]) -> Vec<String> {
    rows.first()
        .map(|r| r.setting.keys().cloned().collect())
        .unwrap_or_default()
}

/// The grid keys of settings, sorted (tune's column order).
fn sorted_keys(all: &[meshwatch::Setting]) -> Vec<String> {
    let mut keys: Vec<String> = all
        .first()
        .map(|s| s.iter().map(|(k, _)| k.clone()).collect())
        .unwrap_or_default();
    keys.sort();
    keys.dedup();
    keys
}

/// The settings of `--grid` specs (their Cartesian product, in tune's
/// order), each a list of (key, value); checked against the mission
/// defaults, `mission` (name, text) and `sets`.
#[pyfunction]
#[pyo3(signature = (grids, mission=None, sets=Vec::new()))]
fn grid_settings(
    py: Python<'_>,
    grids: Vec<String>,
    mission: Option<(String, String)>,
    sets: Vec<String>,
) -> PyResult<Vec<meshwatch::Setting>> {
    run(py, move || {
        let options = calls::mission_options(mission_arg(None, mission), sets, None);
        pieces::grid_settings(&grids, &options)
    })
}

/// The schema of a campaign's pieces for these grid keys (an empty table).
#[pyfunction]
fn pieces_schema(keys: Vec<String>) -> Table {
    let schema = tables::pieces_schema(&keys);
    Table {
        schema,
        batches: Vec::new(),
    }
}

/// One campaign task: decodes `log` once and replays it under each of
/// `settings`; one row per setting. A log that cannot be read gives rows
/// with its error, not an exception.
#[pyfunction]
#[pyo3(signature = (log, settings, mission=None, sets=Vec::new(), profile=None))]
fn tune_pieces(
    py: Python<'_>,
    log: String,
    settings: Vec<meshwatch::Setting>,
    mission: Option<(String, String)>,
    sets: Vec<String>,
    profile: Option<String>,
) -> PyResult<Table> {
    let batch = run(py, move || {
        let options = calls::mission_options(mission_arg(None, mission), sets, profile);
        let pieces = pieces::pieces(&log, &settings, &options);
        tables::pieces(&pieces, &sorted_keys(&settings))
    })?;
    Ok(Table::one(batch))
}

/// The campaign's merge: tune's rows over `logs` (in that order) from the
/// pieces (any Arrow stream of `pieces_schema`), with tune's own
/// aggregation. Returns (rows table, CSV text, missing, errors).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn merge(
    py: Python<'_>,
    settings: Vec<meshwatch::Setting>,
    logs: Vec<String>,
    pieces: Bound<'_, PyAny>,
) -> PyResult<(
    Table,
    String,
    Vec<(String, meshwatch::Setting)>,
    Vec<(String, meshwatch::Setting, String)>,
)> {
    let batches = import_table(&pieces)?;
    let (batch, csv, notes) = run(py, move || {
        let keys = sorted_keys(&settings);
        let empty = pieces::empty_report();
        let definitions = pieces::score_definitions(&empty);
        let pieces = tables::pieces_from(&batches, &keys, &definitions)?;
        let (rows, notes) = pieces::merge(&settings, &logs, pieces, &empty);
        Ok((
            tables::rows(&rows, &keys)?,
            meshwatch_analyze::to_csv(&rows),
            notes,
        ))
    })?;
    Ok((Table::one(batch), csv, notes.missing, notes.errors))
}

/// Panics inside Rust, for the test that a panic arrives as MeshwatchError.
#[pyfunction]
fn _panic(py: Python<'_>) -> PyResult<()> {
    run(py, || -> anyhow::Result<()> {
        panic!("a deliberate panic (meshwatch._native._panic)")
    })
}

/// Spins for `seconds` of CPU in Rust with the GIL released, for the test
/// that two threads run at once.
#[pyfunction]
fn _spin(py: Python<'_>, seconds: f64) -> PyResult<u64> {
    run(py, move || {
        let until = std::time::Instant::now() + std::time::Duration::from_secs_f64(seconds);
        let mut n = 0u64;
        while std::time::Instant::now() < until {
            n = std::hint::black_box(n.wrapping_add(1));
        }
        Ok(n)
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Table>()?;
    m.add_class::<Analysis>()?;
    m.add_function(wrap_pyfunction!(info, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(tune, m)?)?;
    m.add_function(wrap_pyfunction!(grid_settings, m)?)?;
    m.add_function(wrap_pyfunction!(pieces_schema, m)?)?;
    m.add_function(wrap_pyfunction!(tune_pieces, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add_function(wrap_pyfunction!(_panic, m)?)?;
    m.add_function(wrap_pyfunction!(_spin, m)?)?;
    m.add("MeshwatchError", m.py().get_type::<MeshwatchError>())?;
    m.add("__version__", calls::VERSION)?;
    Ok(())
}
