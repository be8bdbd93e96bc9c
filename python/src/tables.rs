//! meshwatch's results as Arrow record batches (and the campaign's pieces
//! back from them). The second and last module that uses meshwatch's
//! types; it knows nothing of Python.

use std::collections::BTreeMap;
use std::sync::Arc;

use anyhow::{Context, Result};
use arrow_array::builder::{
    BooleanBuilder, Float64Builder, Int64Builder, ListBuilder, MapBuilder, StringBuilder,
    UInt64Builder,
};
use arrow_array::cast::AsArray;
use arrow_array::types::{ArrowPrimitiveType, Float64Type, Int64Type, UInt64Type};
use arrow_array::{Array, ArrayRef, RecordBatch};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use meshwatch::Setting;
use meshwatch_analyze::{
    Evidence, PairSeries, RobotId, Row, Score, ScoreDefinitions, Verdict, ELEMENTS,
};

use crate::calls::Analyzed;
use crate::pieces::{Piece, PieceScore};

fn batch(columns: Vec<(&str, ArrayRef)>) -> Result<RecordBatch> {
    let fields: Vec<Field> = columns
        .iter()
        .map(|(n, a)| Field::new(*n, a.data_type().clone(), a.null_count() > 0 || nullable(n)))
        .collect();
    let schema = Arc::new(Schema::new(fields));
    Ok(RecordBatch::try_new(
        schema,
        columns.into_iter().map(|(_, a)| a).collect(),
    )?)
}

/// Columns that may hold nulls whether or not this batch has any, so that
/// every batch of a kind has one schema.
fn nullable(name: &str) -> bool {
    name.starts_with("motion_")
        || matches!(
            name,
            "switch_rate"
                | "element"
                | "sign"
                | "rate"
                | "lower"
                | "upper"
                | "object_x"
                | "object_y"
                | "samples"
                | "silent_s"
                | "hidden_s"
                | "error_m"
                | "median_detection_delay_s"
                | "worst_detection_delay_s"
                | "signature_delay_s"
                | "object_error_m"
        )
}

fn strings<'a>(values: impl IntoIterator<Item = &'a str>) -> ArrayRef {
    let mut b = StringBuilder::new();
    for v in values {
        b.append_value(v);
    }
    Arc::new(b.finish())
}

fn floats(values: impl IntoIterator<Item = f64>) -> ArrayRef {
    Arc::new(arrow_array::Float64Array::from_iter_values(values))
}

fn opt_floats(values: impl IntoIterator<Item = Option<f64>>) -> ArrayRef {
    let mut b = Float64Builder::new();
    for v in values {
        b.append_option(v);
    }
    Arc::new(b.finish())
}

// ---------------------------------------------------------------------------
// analyze

/// `Report.samples`: one row per pair and residual sample, pair by pair
/// (observer, then subject, by robot id), each in time order.
pub(crate) fn samples(a: &Analyzed) -> Result<RecordBatch> {
    let robots = &a.outcome.analysis.robots;
    let n: usize = a.series.iter().map(|p| p.t_s.len()).sum();
    let mut t_s = Vec::with_capacity(n);
    let (mut observer, mut subject, mut verdict) = (
        StringBuilder::with_capacity(n, n * 8),
        StringBuilder::with_capacity(n, n * 8),
        StringBuilder::with_capacity(n, n * 8),
    );
    let mut residual: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut a_plus: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut a_minus: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut s_plus: [Vec<i32>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut s_minus: [Vec<i32>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut switch = Float64Builder::with_capacity(n);
    for p in &a.series {
        let k = p.t_s.len();
        let (o, s) = (robots.name(p.observer), robots.name(p.subject));
        t_s.extend_from_slice(&p.t_s);
        for _ in 0..k {
            observer.append_value(o);
            subject.append_value(s);
        }
        for q in 0..4 {
            residual[q].extend_from_slice(&p.residual[q]);
            a_plus[q].extend_from_slice(&p.a_plus[q]);
            a_minus[q].extend_from_slice(&p.a_minus[q]);
            s_plus[q].extend_from_slice(&p.s_plus[q]);
            s_minus[q].extend_from_slice(&p.s_minus[q]);
        }
        for &h in &p.switch_rate {
            switch.append_option((!h.is_nan()).then_some(h));
        }
        for v in &p.verdict {
            verdict.append_value(v.as_str());
        }
        check_lengths(p)?;
    }
    let mut names: Vec<String> = Vec::new();
    let mut cols: Vec<ArrayRef> = vec![
        floats(t_s),
        Arc::new(observer.finish()),
        Arc::new(subject.finish()),
    ];
    names.extend(["t_s", "observer", "subject"].map(String::from));
    for (prefix, set) in [
        ("residual", residual),
        ("a_plus", a_plus),
        ("a_minus", a_minus),
    ] {
        for (q, v) in set.into_iter().enumerate() {
            names.push(format!("{prefix}_{}", ELEMENTS[q]));
            cols.push(Arc::new(arrow_array::Float64Array::from(v)));
        }
    }
    for (prefix, set) in [("s_plus", s_plus), ("s_minus", s_minus)] {
        for (q, v) in set.into_iter().enumerate() {
            names.push(format!("{prefix}_{}", ELEMENTS[q]));
            cols.push(Arc::new(arrow_array::Int32Array::from(v)));
        }
    }
    names.push("switch_rate".into());
    cols.push(Arc::new(switch.finish()));
    names.push("verdict".into());
    cols.push(Arc::new(verdict.finish()));
    batch(names.iter().map(String::as_str).zip(cols).collect())
}

fn check_lengths(p: &PairSeries) -> Result<()> {
    let n = p.t_s.len();
    let ok = (0..4).all(|q| {
        [p.residual[q].len(), p.a_plus[q].len(), p.a_minus[q].len()]
            .iter()
            .all(|&l| l == n)
            && p.s_plus[q].len() == n
            && p.s_minus[q].len() == n
    }) && p.switch_rate.len() == n
        && p.verdict.len() == n;
    anyhow::ensure!(
        ok,
        "a pair's series has columns of different lengths (a bug)"
    );
    Ok(())
}

/// The evidence columns of `Report.events` after the transition's own:
/// text, then integers, then floats. A nested field is `outer_inner`
/// (`motion_mean_speed`); an object's position is `object_x`, `object_y`.
const EVIDENCE_TEXT: [&str; 3] = ["reason", "element", "sign"];
const EVIDENCE_INTEGERS: [&str; 1] = ["samples"];
const EVIDENCE_FLOATS: [&str; 13] = [
    "rate",
    "lower",
    "upper",
    "object_x",
    "object_y",
    "silent_s",
    "hidden_s",
    "motion_mean_speed",
    "motion_speed_floor",
    "motion_decay_excess",
    "motion_decay_margin",
    "motion_travel_excess",
    "motion_travel_margin",
];

/// An evidence as its JSON report writes it, flattened to column names.
fn flat_evidence(e: &Evidence) -> BTreeMap<String, serde_json::Value> {
    use serde_json::Value;
    let mut out = BTreeMap::new();
    let Value::Object(fields) = serde_json::to_value(e).expect("evidence serialises") else {
        return out;
    };
    for (k, v) in fields {
        match v {
            Value::Object(inner) => {
                out.extend(inner.into_iter().map(|(i, v)| (format!("{k}_{i}"), v)));
            }
            Value::Array(xy) if xy.len() == 2 => {
                out.insert(format!("{k}_x"), xy[0].clone());
                out.insert(format!("{k}_y"), xy[1].clone());
            }
            v => {
                out.insert(k, v);
            }
        }
    }
    out
}

/// `Report.events`: every verdict transition, the evidence flattened (null
/// where the reason has no such field).
pub(crate) fn events(a: &Analyzed) -> Result<RecordBatch> {
    let ev = &a.outcome.report.events;
    let flat: Vec<BTreeMap<String, serde_json::Value>> =
        ev.iter().map(|e| flat_evidence(&e.evidence)).collect();
    // Every field has its column: a new kind of evidence fails here, in
    // the tests, rather than going missing.
    for f in &flat {
        for k in f.keys() {
            anyhow::ensure!(
                EVIDENCE_TEXT.contains(&k.as_str())
                    || EVIDENCE_INTEGERS.contains(&k.as_str())
                    || EVIDENCE_FLOATS.contains(&k.as_str()),
                "the evidence field {k:?} has no column in Report.events (a bug)"
            );
        }
    }
    let mut cols: Vec<(&str, ArrayRef)> = vec![
        ("t_s", floats(ev.iter().map(|e| e.t_s))),
        ("observer", strings(ev.iter().map(|e| e.observer.as_str()))),
        ("subject", strings(ev.iter().map(|e| e.subject.as_str()))),
        ("kind", strings(ev.iter().map(|e| e.kind.as_str()))),
        ("from", strings(ev.iter().map(|e| e.from.as_str()))),
    ];
    for name in EVIDENCE_TEXT {
        let mut b = StringBuilder::new();
        for f in &flat {
            b.append_option(f.get(name).and_then(|v| v.as_str()));
        }
        cols.push((name, Arc::new(b.finish())));
    }
    for name in EVIDENCE_INTEGERS {
        let mut b = Int64Builder::new();
        for f in &flat {
            b.append_option(f.get(name).and_then(|v| v.as_i64()));
        }
        cols.push((name, Arc::new(b.finish())));
    }
    for name in EVIDENCE_FLOATS {
        cols.push((
            name,
            opt_floats(flat.iter().map(|f| f.get(name).and_then(|v| v.as_f64()))),
        ));
    }
    batch(cols)
}

/// `Report.verdicts`: per pair (observer, then subject, by robot id), the
/// intervals of constant verdict from the pair's first sample (the log's
/// start when the series were not kept) to the end of the log.
pub(crate) fn verdicts(a: &Analyzed) -> Result<RecordBatch> {
    let an = &a.outcome.analysis;
    let mut pairs: BTreeMap<(RobotId, RobotId), (Option<f64>, Vec<usize>)> = BTreeMap::new();
    for &p in an.monitored.keys().chain(an.final_verdicts.keys()) {
        pairs.entry(p).or_default();
    }
    for p in &a.series {
        pairs.entry((p.observer, p.subject)).or_default().0 = p.t_s.first().copied();
    }
    for (i, t) in an.transitions.iter().enumerate() {
        pairs.entry((t.observer, t.subject)).or_default().1.push(i);
    }
    let mut rows: Vec<(RobotId, RobotId, Verdict, f64, f64)> = Vec::new();
    for (&(o, s), (first, transitions)) in &pairs {
        let mut from_s = first.unwrap_or(0.0);
        if let Some(&i) = transitions.first() {
            from_s = from_s.min(an.transitions[i].stamp);
        }
        let mut verdict = transitions
            .first()
            .map_or(Verdict::Trusted, |&i| an.transitions[i].from);
        let mut mine: Vec<(Verdict, f64, f64)> = Vec::new();
        for &i in transitions {
            let t = &an.transitions[i];
            if t.to == verdict {
                continue;
            }
            if t.stamp > from_s {
                mine.push((verdict, from_s, t.stamp));
            }
            verdict = t.to;
            from_s = t.stamp;
        }
        mine.push((verdict, from_s, an.end_s.max(from_s)));
        // Adjacent intervals of one verdict (around a dropped empty one) are one.
        let mut merged: Vec<(Verdict, f64, f64)> = Vec::new();
        for iv in mine {
            match merged.last_mut() {
                Some(last) if last.0 == iv.0 => last.2 = iv.2,
                _ => merged.push(iv),
            }
        }
        rows.extend(merged.into_iter().map(|(v, f, t)| (o, s, v, f, t)));
    }
    let r = &an.robots;
    batch(vec![
        ("observer", strings(rows.iter().map(|x| r.name(x.0)))),
        ("subject", strings(rows.iter().map(|x| r.name(x.1)))),
        ("verdict", strings(rows.iter().map(|x| x.2.as_str()))),
        ("from_s", floats(rows.iter().map(|x| x.3))),
        ("to_s", floats(rows.iter().map(|x| x.4))),
    ])
}

/// `Report.object_estimates`.
pub(crate) fn object_estimates(a: &Analyzed) -> Result<RecordBatch> {
    let o = &a.outcome.report.object_estimates;
    batch(vec![
        ("t_s", floats(o.iter().map(|e| e.t_s))),
        ("observer", strings(o.iter().map(|e| e.observer.as_str()))),
        ("source", strings(o.iter().map(|e| e.source.as_str()))),
        ("x", floats(o.iter().map(|e| e.x))),
        ("y", floats(o.iter().map(|e| e.y))),
        ("error_m", opt_floats(o.iter().map(|e| e.error_m))),
    ])
}

// ---------------------------------------------------------------------------
// tune

/// The rows of a sweep, with the columns of `tune --out x.csv` in its order:
/// the grid's keys (sorted), then the measures. Floats are the exact values
/// (the CSV rounds them); a missed attack's infinite delay is `inf`.
pub(crate) fn rows(rows: &[Row], keys: &[String]) -> Result<RecordBatch> {
    let mut cols: Vec<(String, ArrayRef)> = Vec::new();
    for k in keys {
        cols.push((
            k.clone(),
            strings(
                rows.iter()
                    .map(|r| r.setting.get(k).map_or("", String::as_str)),
            ),
        ));
    }
    let int = |f: &dyn Fn(&Row) -> i64| -> ArrayRef {
        Arc::new(arrow_array::Int64Array::from_iter_values(
            rows.iter().map(f),
        ))
    };
    let fl = |f: &dyn Fn(&Row) -> f64| floats(rows.iter().map(f));
    let ofl = |f: &dyn Fn(&Row) -> Option<f64>| opt_floats(rows.iter().map(f));
    let mut pareto = BooleanBuilder::new();
    for r in rows {
        pareto.append_value(r.pareto);
    }
    cols.extend([
        ("logs".into(), int(&|r| r.logs as i64)),
        ("scored_logs".into(), int(&|r| r.scored_logs as i64)),
        ("isolated".into(), int(&|r| r.isolated as i64)),
        ("attacked".into(), int(&|r| r.attacked as i64)),
        ("detected".into(), int(&|r| r.detected as i64)),
        ("missed".into(), int(&|r| r.missed as i64)),
        (
            "false_isolations".into(),
            int(&|r| r.false_isolations as i64),
        ),
        ("honest_pair_hours".into(), fl(&|r| r.honest_pair_hours)),
        (
            "false_isolations_per_pair_hour".into(),
            fl(&|r| r.false_isolations_per_pair_hour),
        ),
        (
            "promised_per_pair_hour".into(),
            fl(&|r| r.promised_per_pair_hour),
        ),
        (
            "median_detection_delay_s".into(),
            ofl(&|r| r.median_detection_delay_s),
        ),
        (
            "worst_detection_delay_s".into(),
            ofl(&|r| r.worst_detection_delay_s),
        ),
        ("time_outside_bounds".into(), fl(&|r| r.time_outside_bounds)),
        ("signature_delay_s".into(), ofl(&|r| r.signature_delay_s)),
        ("object_error_m".into(), ofl(&|r| r.object_error_m)),
        ("pareto".into(), Arc::new(pareto.finish()) as ArrayRef),
    ]);
    batch(cols.iter().map(|(n, a)| (n.as_str(), a.clone())).collect())
}

// ---------------------------------------------------------------------------
// Campaign pieces

fn string_list() -> DataType {
    DataType::List(Arc::new(Field::new("item", DataType::Utf8, true)))
}

fn float_map() -> DataType {
    DataType::Map(
        Arc::new(Field::new(
            "entries",
            DataType::Struct(
                vec![
                    Field::new("keys", DataType::Utf8, false),
                    Field::new("values", DataType::Float64, true),
                ]
                .into(),
            ),
            false,
        )),
        false,
    )
}

/// The schema of a campaign's pieces: the grid's keys, then the log and
/// its error (null when it was read), then what `tune::measure` reads of
/// its report (null with an error; `has_score` false when the log has no
/// ground truth), then context.
pub(crate) fn pieces_schema(keys: &[String]) -> SchemaRef {
    let mut fields: Vec<Field> = keys
        .iter()
        .map(|k| Field::new(k, DataType::Utf8, false))
        .collect();
    fields.extend([
        Field::new("log", DataType::Utf8, false),
        Field::new("error", DataType::Utf8, true),
        Field::new("has_score", DataType::Boolean, true),
        Field::new("promised_per_pair_hour", DataType::Float64, true),
        Field::new("isolated_by_json", DataType::Utf8, true),
        Field::new("attacked", string_list(), true),
        Field::new("detected", string_list(), true),
        Field::new("missed", string_list(), true),
        Field::new("false_isolations", DataType::UInt64, true),
        Field::new("false_isolations_per_pair_hour", DataType::Float64, true),
        Field::new("honest_pair_hours", DataType::Float64, true),
        Field::new("first_detection_delay_s", float_map(), true),
        Field::new("honest_time_outside_bounds", float_map(), true),
        Field::new("signature_delay_s", float_map(), true),
        Field::new("object_estimate_error_m", DataType::Float64, true),
        Field::new("object_estimate_max_error_m", DataType::Float64, true),
        Field::new("detection_delay_s_json", DataType::Utf8, true),
        Field::new("duration_s", DataType::Float64, true),
        Field::new("messages_read", DataType::UInt64, true),
        Field::new("robots", DataType::Int64, true),
        Field::new("profile", DataType::Utf8, true),
        Field::new("score_truth", DataType::Utf8, true),
    ]);
    Arc::new(Schema::new(fields))
}

type FloatMap = MapBuilder<StringBuilder, Float64Builder>;

fn float_map_builder() -> FloatMap {
    MapBuilder::new(
        Some(arrow_array::builder::MapFieldNames {
            entry: "entries".into(),
            key: "keys".into(),
            value: "values".into(),
        }),
        StringBuilder::new(),
        Float64Builder::new(),
    )
}

fn append_map(b: &mut FloatMap, m: Option<&BTreeMap<String, f64>>) -> Result<()> {
    match m {
        None => b.append(false)?,
        Some(m) => {
            for (k, v) in m {
                b.keys().append_value(k);
                b.values().append_value(*v);
            }
            b.append(true)?;
        }
    }
    Ok(())
}

fn append_list(b: &mut ListBuilder<StringBuilder>, v: Option<&Vec<String>>) {
    match v {
        None => b.append_null(),
        Some(v) => {
            for s in v {
                b.values().append_value(s);
            }
            b.append(true);
        }
    }
}

/// Pieces as a batch of [`pieces_schema`].
pub(crate) fn pieces(pieces: &[Piece], keys: &[String]) -> Result<RecordBatch> {
    let schema = pieces_schema(keys);
    let mut cols: Vec<ArrayRef> = Vec::new();
    for k in keys {
        cols.push(strings(pieces.iter().map(|p| {
            p.setting
                .iter()
                .find(|(key, _)| key == k)
                .map_or("", |(_, v)| v.as_str())
        })));
    }
    let ok: Vec<Option<&PieceScore>> = pieces.iter().map(|p| p.outcome.as_ref().ok()).collect();
    let sc: Vec<Option<&Score>> = ok
        .iter()
        .map(|o| o.and_then(|p| p.score.as_ref()))
        .collect();
    cols.push(strings(pieces.iter().map(|p| p.log.as_str())));
    let mut error = StringBuilder::new();
    for p in pieces {
        error.append_option(p.outcome.as_ref().err());
    }
    cols.push(Arc::new(error.finish()));
    let mut has = BooleanBuilder::new();
    for o in &ok {
        has.append_option(o.map(|p| p.score.is_some()));
    }
    cols.push(Arc::new(has.finish()));
    cols.push(opt_floats(
        ok.iter().map(|o| o.map(|p| p.promised_per_pair_hour)),
    ));
    let mut iso = StringBuilder::new();
    for o in &ok {
        iso.append_option(
            o.map(|p| serde_json::to_string(&p.isolated_by).expect("names serialise")),
        );
    }
    cols.push(Arc::new(iso.finish()));
    let lists: [fn(&Score) -> &Vec<String>; 3] = [|s| &s.attacked, |s| &s.detected, |s| &s.missed];
    for f in lists {
        let mut b = ListBuilder::new(StringBuilder::new());
        for s in &sc {
            append_list(&mut b, s.map(f));
        }
        cols.push(Arc::new(b.finish()));
    }
    let mut fi = UInt64Builder::new();
    for s in &sc {
        fi.append_option(s.map(|s| s.false_isolations));
    }
    cols.push(Arc::new(fi.finish()));
    cols.push(opt_floats(
        sc.iter()
            .map(|s| s.map(|s| s.false_isolations_per_pair_hour)),
    ));
    cols.push(opt_floats(
        sc.iter().map(|s| s.map(|s| s.honest_pair_hours)),
    ));
    for which in 0..3 {
        let mut b = float_map_builder();
        for s in &sc {
            append_map(
                &mut b,
                s.map(|s| match which {
                    0 => &s.first_detection_delay_s,
                    1 => &s.honest_time_outside_bounds,
                    _ => &s.signature_delay_s,
                }),
            )?;
        }
        cols.push(Arc::new(b.finish()));
    }
    cols.push(opt_floats(
        sc.iter().map(|s| s.and_then(|s| s.object_estimate_error_m)),
    ));
    cols.push(opt_floats(
        sc.iter()
            .map(|s| s.and_then(|s| s.object_estimate_max_error_m)),
    ));
    let mut dd = StringBuilder::new();
    for s in &sc {
        dd.append_option(
            s.map(|s| serde_json::to_string(&s.detection_delay_s).expect("delays serialise")),
        );
    }
    cols.push(Arc::new(dd.finish()));
    cols.push(opt_floats(ok.iter().map(|o| o.map(|p| p.duration_s))));
    let mut mr = UInt64Builder::new();
    for o in &ok {
        mr.append_option(o.map(|p| p.messages_read));
    }
    cols.push(Arc::new(mr.finish()));
    let mut rb = Int64Builder::new();
    for o in &ok {
        rb.append_option(o.map(|p| p.robots as i64));
    }
    cols.push(Arc::new(rb.finish()));
    let mut pr = StringBuilder::new();
    for o in &ok {
        pr.append_option(o.map(|p| p.profile));
    }
    cols.push(Arc::new(pr.finish()));
    let mut truth = StringBuilder::new();
    for s in &sc {
        truth.append_option(s.map(|s| s.truth));
    }
    cols.push(Arc::new(truth.finish()));
    // Builders make their own field names for lists and maps; take the schema's.
    let cols: Vec<ArrayRef> = cols
        .into_iter()
        .zip(schema.fields())
        .map(|(c, f)| retype(c, f.data_type()))
        .collect::<Result<_>>()?;
    Ok(RecordBatch::try_new(schema, cols)?)
}

/// The same data under `to` (which differs at most in child field names
/// and their nullability).
fn retype(a: ArrayRef, to: &DataType) -> Result<ArrayRef> {
    if a.data_type() == to {
        return Ok(a);
    }
    let data = a
        .to_data()
        .into_builder()
        .data_type(to.clone())
        .build()
        .with_context(|| format!("retyping {} as {to}", a.data_type()))?;
    Ok(arrow_array::make_array(data))
}

/// `static` names for the profile a piece was replayed with.
fn profile_name(s: Option<&str>) -> &'static str {
    match s {
        Some("odometry") => "odometry",
        _ => "received",
    }
}

/// Column `name` of `b`, of Arrow type `T`, as options (null: `None`).
fn primitives<T: ArrowPrimitiveType>(
    b: &RecordBatch,
    name: &str,
) -> Result<Vec<Option<T::Native>>> {
    let c = b
        .column_by_name(name)
        .with_context(|| format!("the pieces have no column {name:?}"))?;
    let p = c
        .as_primitive_opt::<T>()
        .with_context(|| format!("column {name:?} is {}, not {}", c.data_type(), T::DATA_TYPE))?;
    Ok((0..p.len())
        .map(|i| p.is_valid(i).then(|| p.value(i)))
        .collect())
}

/// Pieces back from batches of [`pieces_schema`] (as read from Parquet and
/// cast to it).
pub(crate) fn pieces_from(
    batches: &[RecordBatch],
    keys: &[String],
    definitions: &ScoreDefinitions,
) -> Result<Vec<Piece>> {
    let mut out = Vec::new();
    for b in batches {
        let col = |name: &str| -> Result<&ArrayRef> {
            b.column_by_name(name)
                .with_context(|| format!("the pieces have no column {name:?}"))
        };
        let st = |name: &str| -> Result<Vec<Option<String>>> {
            let c = col(name)?;
            let s = c
                .as_string_opt::<i32>()
                .with_context(|| format!("column {name:?} is {}, not utf8", c.data_type()))?;
            Ok((0..s.len())
                .map(|i| s.is_valid(i).then(|| s.value(i).to_string()))
                .collect())
        };
        let fl = |name: &str| primitives::<Float64Type>(b, name);
        let u = |name: &str| primitives::<UInt64Type>(b, name);
        let list = |name: &str| -> Result<Vec<Vec<String>>> {
            let c = col(name)?;
            let l = c
                .as_list_opt::<i32>()
                .with_context(|| format!("column {name:?} is {}, not a list", c.data_type()))?;
            Ok((0..l.len())
                .map(|i| {
                    if l.is_null(i) {
                        return Vec::new();
                    }
                    let v = l.value(i);
                    let s = v.as_string::<i32>();
                    (0..s.len()).map(|j| s.value(j).to_string()).collect()
                })
                .collect())
        };
        let map = |name: &str| -> Result<Vec<BTreeMap<String, f64>>> {
            let c = col(name)?;
            let m = c
                .as_map_opt()
                .with_context(|| format!("column {name:?} is {}, not a map", c.data_type()))?;
            Ok((0..m.len())
                .map(|i| {
                    if m.is_null(i) {
                        return BTreeMap::new();
                    }
                    let e = m.value(i);
                    let k = e.column(0).as_string::<i32>();
                    let v = e.column(1).as_primitive::<Float64Type>();
                    (0..k.len())
                        .map(|j| (k.value(j).to_string(), v.value(j)))
                        .collect()
                })
                .collect())
        };
        let key_cols: Vec<Vec<Option<String>>> =
            keys.iter().map(|k| st(k)).collect::<Result<_>>()?;
        let log = st("log")?;
        let error = st("error")?;
        let has = {
            let c = col("has_score")?;
            let b = c
                .as_boolean_opt()
                .context("column \"has_score\" is not bool")?;
            (0..b.len())
                .map(|i| b.is_valid(i).then(|| b.value(i)))
                .collect::<Vec<_>>()
        };
        let promised = fl("promised_per_pair_hour")?;
        let isolated_by = st("isolated_by_json")?;
        let delays = st("detection_delay_s_json")?;
        let (attacked, detected, missed) = (list("attacked")?, list("detected")?, list("missed")?);
        let false_isolations = u("false_isolations")?;
        let fiph = fl("false_isolations_per_pair_hour")?;
        let hours = fl("honest_pair_hours")?;
        let first = map("first_detection_delay_s")?;
        let outside = map("honest_time_outside_bounds")?;
        let signature = map("signature_delay_s")?;
        let err_m = fl("object_estimate_error_m")?;
        // Pieces written before `score_truth` was a column were scored
        // against the truth their logs embed.
        let truth: Vec<&'static str> = match b.column_by_name("score_truth") {
            None => vec!["embedded"; b.num_rows()],
            Some(_) => st("score_truth")?
                .iter()
                .map(|t| match t.as_deref() {
                    Some("witnessed") => "witnessed",
                    _ => "embedded",
                })
                .collect(),
        };
        let max_err_m = fl("object_estimate_max_error_m")?;
        let duration = fl("duration_s")?;
        let read = u("messages_read")?;
        let robots = primitives::<Int64Type>(b, "robots")?;
        let profile = st("profile")?;
        for i in 0..b.num_rows() {
            let setting: Setting = keys
                .iter()
                .zip(&key_cols)
                .map(|(k, c)| (k.clone(), c[i].clone().unwrap_or_default()))
                .collect();
            let outcome = match &error[i] {
                Some(e) => Err(e.clone()),
                None => Ok(PieceScore {
                    promised_per_pair_hour: promised[i].context("a piece without its promise")?,
                    isolated_by: from_json(&isolated_by[i], "isolated_by_json")?,
                    score: has[i].unwrap_or(false).then(|| Score {
                        definitions: definitions.clone(),
                        truth: truth[i],
                        // A campaign replays as tune does: the robots' own
                        // view, with no forensic view to score.
                        view: "on_board",
                        links: None,
                        link_attacked: Vec::new(),
                        attacked: attacked[i].clone(),
                        detected: detected[i].clone(),
                        missed: missed[i].clone(),
                        false_isolations: false_isolations[i].unwrap_or(0),
                        false_isolations_per_pair_hour: fiph[i].unwrap_or(0.0),
                        honest_pair_hours: hours[i].unwrap_or(0.0),
                        detection_delay_s: from_json(&delays[i], "detection_delay_s_json")
                            .unwrap_or_default(),
                        first_detection_delay_s: first[i].clone(),
                        honest_time_outside_bounds: outside[i].clone(),
                        signature_delay_s: signature[i].clone(),
                        object_estimate_error_m: err_m[i],
                        object_estimate_max_error_m: max_err_m[i],
                    }),
                    duration_s: duration[i].unwrap_or(0.0),
                    messages_read: read[i].unwrap_or(0),
                    robots: robots[i].unwrap_or(0) as usize,
                    profile: profile_name(profile[i].as_deref()),
                }),
            };
            out.push(Piece {
                log: log[i].clone().context("a piece without its log")?,
                setting,
                outcome,
            });
        }
    }
    Ok(out)
}

/// A piece's JSON column (null: the empty value).
fn from_json<T: serde::de::DeserializeOwned + Default>(
    text: &Option<String>,
    name: &str,
) -> Result<T> {
    match text {
        None => Ok(T::default()),
        Some(t) => serde_json::from_str(t).with_context(|| format!("column {name:?}: {t:?}")),
    }
}
