//! The layout the viewer opens with, so that the first view tells the
//! story: across the top the map (robots coloured by verdict, their trails
//! coloured the same way over time, springs, cut edges, spoofed broadcasts
//! departing from the truth); below it the alarm rates of one observer, one
//! plot per robot it turned on, against the dotted bounds, beside that
//! observer's verdict lanes and the event log. Further tabs: that
//! observer's test variables and sign-switch rates, and every pair's lanes.
//!
//! The blueprint is logged archetype by archetype into a blueprint store
//! (what the SDK's `Blueprint` builder does), because the first view needs
//! view properties that builder does not expose: the map's visual bounds,
//! and legends hidden in the small plots. Ids are derived from names, so the
//! blueprint is the same for the same input.

use meshwatch_analyze::{RobotId, Verdict};
use rerun::blueprint::components::{
    ContainerKind, IncludedContent, LinkAxis, PanelState, PlayState, QueryExpression,
    RootContainer, TextLogColumn, TimeRange, TimelineName, ViewClass,
};
use rerun::blueprint::datatypes::{self, TextLogColumnKind};
use rerun::datatypes::{TimeInt, TimeRangeBoundary};
use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, PanelBlueprint, PlotLegend, TextLogColumns, TimeAxis, TimePanelBlueprint,
    ViewBlueprint, ViewContents, ViewportBlueprint, VisualBounds2D,
};
use rerun::external::uuid::Uuid;
use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder, SerializedComponentBatch};

use crate::clock::{Clock, MISSION_TIME};
use crate::detectors::pair_path;
use crate::sink::APPLICATION_ID;
use crate::{DrawInput, VizError};

/// A container or a view of the layout.
enum Node {
    Container {
        kind: ContainerKind,
        name: String,
        children: Vec<Node>,
        shares: Vec<f32>,
        grid_columns: Option<u32>,
    },
    View {
        class: &'static str,
        name: String,
        origin: String,
        contents: Vec<String>,
        properties: Vec<(&'static str, Vec<SerializedComponentBatch>)>,
    },
}

fn container(kind: ContainerKind, name: &str, children: Vec<Node>, shares: &[f32]) -> Node {
    Node::Container {
        kind,
        name: name.to_string(),
        children,
        shares: shares.to_vec(),
        grid_columns: None,
    }
}

fn view(class: &'static str, name: impl Into<String>, origin: impl Into<String>) -> Node {
    Node::View {
        class,
        name: name.into(),
        origin: origin.into(),
        contents: vec!["$origin/**".to_string()],
        properties: Vec::new(),
    }
}

impl Node {
    fn contents(mut self, queries: impl IntoIterator<Item = String>) -> Self {
        if let Node::View { contents, .. } = &mut self {
            *contents = queries.into_iter().collect();
        }
        self
    }

    fn property(mut self, name: &'static str, archetype: &dyn AsComponents) -> Self {
        if let Node::View { properties, .. } = &mut self {
            properties.push((name, archetype.as_serialized_batches()));
        }
        self
    }

    fn columns(mut self, n: u32) -> Self {
        if let Node::Container { grid_columns, .. } = &mut self {
            *grid_columns = Some(n);
        }
        self
    }

    /// A deterministic id: a hash of the node's place in the tree.
    fn id(place: &str) -> Uuid {
        let fnv = |seed: u64| {
            place.bytes().fold(seed, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
            })
        };
        Uuid::from_u64_pair(fnv(0xcbf2_9ce4_8422_2325), fnv(0x8422_2325_cbf2_9ce4))
    }

    /// Logs the node under `place`; returns its blueprint path.
    fn log(&self, bp: &RecordingStream, place: &str) -> Result<String, VizError> {
        let id = Self::id(place);
        match self {
            Node::Container {
                kind,
                name,
                children,
                shares,
                grid_columns,
            } => {
                let mut paths = Vec::with_capacity(children.len());
                for (k, child) in children.iter().enumerate() {
                    paths.push(child.log(bp, &format!("{place}/{k}"))?);
                }
                let mut arch = ContainerBlueprint::new(*kind)
                    .with_display_name(name.as_str())
                    .with_contents(paths.iter().map(|p| IncludedContent(p.as_str().into())));
                match kind {
                    ContainerKind::Horizontal if !shares.is_empty() => {
                        arch = arch.with_col_shares(shares.iter().copied());
                    }
                    ContainerKind::Vertical if !shares.is_empty() => {
                        arch = arch.with_row_shares(shares.iter().copied());
                    }
                    _ => {}
                }
                if let Some(n) = grid_columns {
                    arch = arch.with_grid_columns(*n);
                }
                let path = format!("container/{id}");
                bp.log(path.as_str(), &arch)?;
                Ok(path)
            }
            Node::View {
                class,
                name,
                origin,
                contents,
                properties,
            } => {
                let path = format!("view/{id}");
                bp.log(
                    format!("{path}/ViewContents"),
                    &ViewContents::new(contents.iter().map(|q| QueryExpression(q.as_str().into()))),
                )?;
                bp.log(
                    path.as_str(),
                    &ViewBlueprint::new(ViewClass((*class).into()))
                        .with_display_name(name.as_str())
                        .with_space_origin(origin.as_str()),
                )?;
                for (property, batches) in properties {
                    bp.log_serialized_batches(
                        format!("{path}/{property}"),
                        false,
                        batches.iter().cloned(),
                    )?;
                }
                Ok(path)
            }
        }
    }
}

/// The subjects `observer` changed its verdict on, in the order of its
/// first transition on each, and the others it monitored.
fn subjects(input: &DrawInput<'_>, observer: RobotId) -> (Vec<RobotId>, Vec<RobotId>) {
    let a = input.analysis;
    let mut turned: Vec<RobotId> = Vec::new();
    for t in a.transitions.iter().filter(|t| t.observer == observer) {
        if !turned.contains(&t.subject) {
            turned.push(t.subject);
        }
    }
    let mut quiet: Vec<RobotId> = a
        .series
        .iter()
        .filter(|s| s.observer == observer && !turned.contains(&s.subject))
        .map(|s| s.subject)
        .collect();
    quiet.sort_unstable();
    quiet.dedup();
    (turned, quiet)
}

fn final_verdict(input: &DrawInput<'_>, observer: RobotId, subject: RobotId) -> Verdict {
    input
        .analysis
        .final_verdicts
        .get(&(observer, subject))
        .copied()
        .unwrap_or(Verdict::Trusted)
}

/// What the map shows, with a margin: obstacles, goal, objects, every
/// position drawn. In the view's space, where the map is flipped y-up.
fn map_bounds(input: &DrawInput<'_>) -> VisualBounds2D {
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    let mut add = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            xs.push(x);
            ys.push(y);
        }
    };
    let m = &input.setup.mission;
    add(m.model.goal[0], m.model.goal[1]);
    for o in &m.map.obstacles {
        add(o[0], o[1]);
    }
    for t in &input.analysis.tracks {
        for tr in [&t.broadcast, &t.truth] {
            for k in 0..tr.len() {
                add(tr.x[k], tr.y[k]);
            }
        }
    }
    if let Some(g) = input.truth {
        for o in &g.objects {
            add(o.position[0], o.position[1]);
        }
    }
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() {
            [lo - 0.8, hi + 0.8]
        } else {
            [-10.0, 10.0]
        }
    };
    let [x0, x1] = range(&xs);
    let [y0, y1] = range(&ys);
    VisualBounds2D::new(rerun::datatypes::Range2D {
        x_range: [x0, x1].into(),
        y_range: [-y1, -y0].into(),
    })
}

/// The layout of a log with no robot of the log schema: nothing per
/// observer to show, so the report (which says why) first, then the
/// legend and the map with whatever it holds.
fn layout_without_robots(input: &DrawInput<'_>) -> Node {
    let map = view("2D", "Map", "/")
        .contents(["+ /map/**".into()])
        .property("VisualBounds2D", &map_bounds(input));
    container(
        ContainerKind::Tabs,
        "",
        vec![
            view("TextDocument", "Report", "/report"),
            view("TextDocument", "How to read this", "/legend"),
            map,
        ],
        &[],
    )
}

fn layout(input: &DrawInput<'_>, observer: RobotId) -> Node {
    let r = &input.analysis.robots;
    let me = r.name(observer);
    let (turned, quiet) = subjects(input, observer);
    let bounds = map_bounds(input);
    let no_legend = PlotLegend::new().with_visible(false);
    // Every plot of the first view spans the whole log, so they read together.
    let whole_log = TimeAxis::new()
        .with_link(LinkAxis::Independent)
        .with_view_range(TimeRange(rerun::datatypes::TimeRange {
            start: TimeRangeBoundary::Absolute(TimeInt(0)),
            end: TimeRangeBoundary::Absolute(TimeInt(Clock::offset_ns(input.analysis.end_s))),
        }));
    // The text names the pair; the entity path would repeat it.
    let events_columns = TextLogColumns::new().with_text_log_columns(
        [
            (TextLogColumnKind::EntityPath, false),
            (TextLogColumnKind::LogLevel, true),
            (TextLogColumnKind::Body, true),
        ]
        .map(|(kind, visible)| {
            TextLogColumn(datatypes::TextLogColumn {
                kind,
                visible: visible.into(),
            })
        }),
    );

    let map = view("2D", "Map", "/")
        .contents(["+ /map/**".into(), "- /map/ranges/**".into()])
        .property("VisualBounds2D", &bounds);
    let map_ranges = view("2D", "Map with sensing and communication ranges", "/")
        .contents(["+ /map/**".into()])
        .property("VisualBounds2D", &bounds);

    let mut plots: Vec<Node> = turned
        .iter()
        .map(|&j| {
            view(
                "TimeSeries",
                format!(
                    "{me} → {} · {}",
                    r.name(j),
                    final_verdict(input, observer, j).as_str()
                ),
                format!(
                    "/{}/alarm_rate",
                    pair_path(&input.analysis.robots, observer, j)
                ),
            )
            .property("PlotLegend", &no_legend)
            .property("TimeAxis", &whole_log)
        })
        .collect();
    if !quiet.is_empty() {
        let names: Vec<&str> = quiet.iter().map(|&j| r.name(j)).collect();
        plots.push(
            view(
                "TimeSeries",
                format!("{me} → {} · in bounds", names.join(", ")),
                format!("/detectors/{me}"),
            )
            .contents(quiet.iter().map(|&j| {
                format!(
                    "+ /{}/alarm_rate/**",
                    pair_path(&input.analysis.robots, observer, j)
                )
            }))
            .property("PlotLegend", &no_legend)
            .property("TimeAxis", &whole_log),
        );
    }
    let columns = match plots.len() {
        0 | 1 => 1,
        2..=4 => 2,
        _ => 3,
    };
    let alarm_rates = container(
        ContainerKind::Grid,
        &format!("{me}'s alarm rates"),
        plots,
        &[],
    )
    .columns(columns);

    // The robots it turned on; when it turned on none, all it monitored.
    let (laned, what) = if turned.is_empty() {
        (&quiet, "monitored")
    } else {
        (&turned, "turned on")
    };
    let lanes = view(
        "StateTimeline",
        format!("{me}: its verdict on each robot it {what}"),
        format!("/detectors/{me}"),
    )
    .contents(laned.iter().map(|&j| {
        format!(
            "+ /{}/verdict",
            pair_path(&input.analysis.robots, observer, j)
        )
    }));
    let events = view(
        "TextLog",
        format!("Events: {me}'s, and the ground truth"),
        "/events",
    )
    .contents([
        format!("+ /events/{me}/**"),
        "+ /events/ground_truth".to_string(),
    ])
    .property("TextLogColumns", &events_columns);
    let documents = [
        view("TextDocument", "How to read this", "/legend"),
        view("TextDocument", "Report", "/report"),
    ];

    let overview = container(
        ContainerKind::Vertical,
        "Overview",
        vec![
            container(
                ContainerKind::Tabs,
                "",
                [map, map_ranges].into_iter().chain(documents).collect(),
                &[],
            ),
            container(
                ContainerKind::Horizontal,
                "",
                vec![
                    alarm_rates,
                    container(
                        ContainerKind::Vertical,
                        "",
                        vec![lanes, events],
                        &[0.55, 0.45],
                    ),
                ],
                &[0.6, 0.4],
            ),
        ],
        &[0.45, 0.55],
    );

    let monitored: Vec<RobotId> = turned.iter().chain(&quiet).copied().collect();
    let mut detail: Vec<Node> = monitored
        .iter()
        .map(|&j| {
            view(
                "TimeSeries",
                format!("{me} → {}: S+, S- against τ", r.name(j)),
                format!(
                    "/{}/test_variable",
                    pair_path(&input.analysis.robots, observer, j)
                ),
            )
            .property("PlotLegend", &no_legend)
            .property("TimeAxis", &whole_log)
        })
        .collect();
    detail.push(
        view(
            "TimeSeries",
            format!("{me}: sign-switch rate H against Ψ±"),
            format!("/detectors/{me}"),
        )
        .contents(monitored.iter().map(|&j| {
            format!(
                "+ /{}/switch_rate/**",
                pair_path(&input.analysis.robots, observer, j)
            )
        }))
        .property("TimeAxis", &whole_log),
    );
    let detail = container(ContainerKind::Grid, &format!("{me}: S± and H"), detail, &[]);

    let a = input.analysis;
    let mut pairs: Vec<(RobotId, RobotId)> =
        a.series.iter().map(|s| (s.observer, s.subject)).collect();
    pairs.extend(a.transitions.iter().map(|t| (t.observer, t.subject)));
    pairs.sort_unstable();
    pairs.dedup();
    let lanes_of = |leaf: &str| -> Vec<String> {
        pairs
            .iter()
            .map(|&(i, j)| format!("+ /{}/{leaf}", pair_path(&input.analysis.robots, i, j)))
            .collect()
    };
    let all = container(
        ContainerKind::Horizontal,
        "All pairs",
        vec![
            view("TextLog", "Every event", "/events").property("TextLogColumns", &events_columns),
            view("StateTimeline", "Every pair's verdict", "/detectors")
                .contents(lanes_of("verdict")),
            view(
                "StateTimeline",
                "Every pair: all alarm rates inside their bounds?",
                "/detectors",
            )
            .contents(lanes_of("consistency")),
        ],
        &[0.4, 0.3, 0.3],
    );

    container(ContainerKind::Tabs, "", vec![overview, detail, all], &[])
}

/// Builds the layout and sends it to `rec` as its active blueprint; with
/// no observer (a log with no robot), the report's layout.
pub(crate) fn send(
    rec: &RecordingStream,
    input: &DrawInput<'_>,
    observer: Option<RobotId>,
    id: &str,
) -> Result<(), VizError> {
    let (bp, storage) = RecordingStreamBuilder::new(APPLICATION_ID)
        .recording_id(format!("{id}-blueprint"))
        .enabled(true)
        .blueprint()
        .memory()?;
    bp.set_time_sequence("blueprint", 0);
    let root = match observer {
        Some(observer) => layout(input, observer),
        None => layout_without_robots(input),
    }
    .log(&bp, "root")?;
    let root_id = root.trim_start_matches("container/");
    let root_id = Uuid::parse_str(root_id).expect("a container path ends in its uuid");
    bp.log(
        "viewport",
        &ViewportBlueprint::new()
            .with_root_container(RootContainer(root_id.into()))
            .with_auto_layout(false)
            .with_auto_views(false),
    )?;
    for panel in ["blueprint_panel", "selection_panel"] {
        bp.log(
            panel,
            &PanelBlueprint::new().with_state(PanelState::Collapsed),
        )?;
    }
    bp.log(
        "time_panel",
        &TimePanelBlueprint::new()
            .with_state(PanelState::Collapsed)
            .with_timeline(TimelineName(MISSION_TIME.into()))
            .with_play_state(PlayState::Following),
    )?;
    let blueprint_id = bp
        .store_info()
        .map(|info| info.store_id)
        .expect("an enabled stream has store info");
    let msgs = storage.take();
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}
