use std::sync::Arc;

use meshwatch_analyze::{MappedRole, TopicMapping};

use super::*;
use crate::registry::MsgRegistry;

const PEERS: &str = "\
std_msgs/Header header
PeerState[] states
================================================================================
MSG: teamnav_msgs/PeerState
uint16 id
builtin_interfaces/Time stamp
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
uint16[] neighbor_ids
";

fn layout() -> Arc<MsgLayout> {
    MsgRegistry::bundled()
        .resolve_schema("teamnav_msgs/msg/PeerStates", "ros2msg", PEERS.as_bytes())
        .unwrap()
        .0
}

fn st(fields: Vec<(&str, Value)>) -> Value {
    Value::Struct(fields.into_iter().map(|(k, v)| (Arc::from(k), v)).collect())
}

fn xyz(x: f64, y: f64) -> Value {
    st(vec![
        ("x", Value::F64(x)),
        ("y", Value::F64(y)),
        ("z", Value::F64(0.0)),
    ])
}

fn time(sec: i32) -> Value {
    st(vec![("sec", Value::I32(sec)), ("nanosec", Value::U32(0))])
}

fn peer(id: u16, x: f64) -> Value {
    st(vec![
        ("id", Value::U16(id)),
        ("stamp", time(10 + id as i32)),
        ("position", xyz(x, 1.0)),
        ("velocity", xyz(0.5, 0.0)),
        (
            "neighbor_ids",
            Value::Array(vec![Value::U16(1), Value::U16(2)]),
        ),
    ])
}

fn message(peers: Vec<Value>) -> Value {
    st(vec![
        (
            "header",
            st(vec![
                ("stamp", time(9)),
                ("frame_id", Value::String("map".into())),
            ]),
        ),
        ("states", Value::Array(peers)),
    ])
}

fn mapping(fields: &[(&str, &str)]) -> TopicMapping {
    TopicMapping {
        topic: "/{robot}/swarm/peers".into(),
        role: MappedRole::Received,
        type_name: Some("teamnav_msgs/PeerStates".into()),
        robot_ids: Some("tb3_{id}".into()),
        fields: fields
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect(),
    }
}

const FIELDS: &[(&str, &str)] = &[
    ("sender", "states[:].id"),
    ("stamp", "states[:].stamp"),
    ("frame_id", "header.frame_id"),
    ("position", "states[:].position"),
    ("velocity", "states[:].velocity"),
    ("neighbors", "states[:].neighbor_ids"),
];

fn compile(m: &TopicMapping) -> Result<ChannelMapping, String> {
    ChannelMapping::compile(
        0,
        m,
        "/tb3_7/swarm/peers",
        "tb3_7",
        "teamnav_msgs/msg/PeerStates",
        &layout(),
    )
}

#[test]
fn several_broadcasts_in_one_message_are_one_record_each() {
    let c = compile(&mapping(FIELDS)).unwrap();
    assert_eq!(&**c.out_topic(), "/tb3_7/received");
    let mut out = Vec::new();
    c.apply(
        &message(vec![peer(2, 3.0), peer(4, 5.0)]),
        1,
        &Latest::default(),
        &mut out,
    )
    .unwrap();
    assert_eq!(out.len(), 2);
    let Message::Broadcast(b) = &out[1] else {
        panic!("{:?}", out[1]);
    };
    assert_eq!(b.sender, "tb3_4");
    assert_eq!(b.receiver, "tb3_7");
    assert_eq!(b.header.stamp.sec, 14, "the element's own stamp");
    assert_eq!(b.header.frame_id, "map", "a field of the message, shared");
    assert_eq!(b.position, [5.0, 1.0, 0.0]);
    assert_eq!(b.velocity, [0.5, 0.0, 0.0]);
    assert_eq!(b.neighbors, ["tb3_1", "tb3_2"]);
    out.clear();
    c.apply(&message(vec![]), 1, &Latest::default(), &mut out)
        .unwrap();
    assert!(out.is_empty(), "an empty array is no broadcast");
}

#[test]
fn a_body_twist_is_turned_by_the_heading() {
    let m = TopicMapping {
        role: MappedRole::Received,
        ..mapping(&[
            ("sender", "states[:].id"),
            ("position", "states[:].position"),
            ("twist", "states[:].velocity"),
            ("yaw", "states[:].position.x"),
        ])
    };
    let c = compile(&m).unwrap();
    let mut out = Vec::new();
    c.apply(
        &message(vec![peer(2, std::f64::consts::FRAC_PI_2)]),
        1,
        &Latest::default(),
        &mut out,
    )
    .unwrap();
    let Message::Broadcast(b) = &out[0] else {
        panic!();
    };
    assert!(
        b.velocity[0].abs() < 1e-12 && (b.velocity[1] - 0.5).abs() < 1e-12,
        "{:?}",
        b.velocity
    );
}

#[test]
fn a_path_the_type_lacks_is_an_error_naming_topic_type_and_path() {
    let e = compile(&mapping(&[
        ("sender", "states[:].id"),
        ("position", "states[:].pos"),
        ("velocity", "states[:].velocity"),
    ]))
    .unwrap_err();
    for part in [
        "/tb3_7/swarm/peers",
        "teamnav_msgs/msg/PeerStates",
        "states[:].pos",
        "no field `pos`",
        "position, velocity",
    ] {
        assert!(e.contains(part), "{part:?} not in {e}");
    }
    let e = compile(&mapping(&[
        ("sender", "states.id"),
        ("position", "states[:].position"),
        ("velocity", "states[:].velocity"),
    ]))
    .unwrap_err();
    assert!(e.contains("`states` is an array"), "{e}");
    let no_ids = TopicMapping {
        robot_ids: None,
        ..mapping(FIELDS)
    };
    let e = compile(&no_ids).unwrap_err();
    assert!(e.contains("robot_ids"), "{e}");
    let e = compile(&mapping(&[
        ("sender", "states[:].id"),
        ("position", "states[:].stamp"),
        ("velocity", "states[:].velocity"),
    ]))
    .unwrap_err();
    assert!(e.contains("not a vector"), "{e}");
}

#[test]
fn the_starter_mapping_reads_the_type_it_was_made_for() {
    let text = starter_mapping(
        "/tb3_7/swarm/peers",
        "teamnav_msgs/msg/PeerStates",
        &layout(),
    )
    .expect("a type with positions and velocities has a starter");
    let mission = meshwatch_analyze::Mission::from_toml_str(&text).unwrap();
    let m = &mission.topics[0];
    assert_eq!(m.topic, "/{robot}/swarm/peers");
    assert_eq!(m.robot_ids.as_deref(), Some("tb3_{id}"));
    assert_eq!(m.fields["sender"], "states[:].id");
    assert_eq!(m.fields["stamp"], "states[:].stamp");
    assert_eq!(m.fields["neighbors"], "states[:].neighbor_ids");
    let c = compile(m).unwrap();
    let mut out = Vec::new();
    c.apply(
        &message(vec![peer(3, 1.0)]),
        1,
        &Latest::default(),
        &mut out,
    )
    .unwrap();
    assert!(matches!(&out[0], Message::Broadcast(b) if b.sender == "tb3_3"));
    let point = MsgRegistry::bundled()
        .resolve("geometry_msgs/msg/Point")
        .unwrap();
    assert!(starter_mapping("/p", "geometry_msgs/msg/Point", &point).is_none());
}

#[test]
fn a_pose_topic_takes_its_velocity_from_the_latest_twist_of_another() {
    // An AMCL pose (PoseWithCovarianceStamped) and a TwistStamped of the
    // same robot make up its state.
    let amcl = MsgRegistry::bundled()
        .resolve_schema(
            "geometry_msgs/msg/PoseWithCovarianceStamped",
            "ros2msg",
            b"std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n",
        )
        .unwrap()
        .0;
    let m = TopicMapping {
        topic: "/{robot}/amcl_pose".into(),
        role: MappedRole::Odometry,
        type_name: None,
        robot_ids: None,
        fields: [
            ("position", "pose.pose.position"),
            ("orientation", "pose.pose.orientation"),
            ("stamp", "header.stamp"),
            ("twist", "/{robot}/velocity.twist.linear"),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect(),
    };
    assert_eq!(m.other_topics().collect::<Vec<_>>(), ["/{robot}/velocity"]);
    assert!(is_read_by_paths(
        std::slice::from_ref(&m),
        "/tb3_7/velocity"
    ));
    let c = ChannelMapping::compile(0, &m, "/tb3_7/amcl_pose", "tb3_7", &amcl.name, &amcl).unwrap();
    assert_eq!(&**c.out_topic(), "/tb3_7/odom");
    let quarter_turn = st(vec![
        ("x", Value::F64(0.0)),
        ("y", Value::F64(0.0)),
        ("z", Value::F64(std::f64::consts::FRAC_1_SQRT_2)),
        ("w", Value::F64(std::f64::consts::FRAC_1_SQRT_2)),
    ]);
    let pose = st(vec![
        (
            "header",
            st(vec![
                ("stamp", time(5)),
                ("frame_id", Value::String("map".into())),
            ]),
        ),
        (
            "pose",
            st(vec![
                (
                    "pose",
                    st(vec![
                        ("position", xyz(1.0, 2.0)),
                        ("orientation", quarter_turn),
                    ]),
                ),
                ("covariance", Value::Array(vec![Value::F64(0.0); 36])),
            ]),
        ),
    ]);
    let latest = Latest::default();
    let mut out = Vec::new();
    let e = c
        .apply(&pose, 5_000_000_000, &latest, &mut out)
        .unwrap_err();
    assert!(e.contains("no message on /tb3_7/velocity"), "{e}");
    let twist = st(vec![(
        "twist",
        st(vec![("linear", xyz(0.3, 0.0)), ("angular", xyz(0.0, 0.0))]),
    )]);
    latest.put(&Arc::from("/tb3_7/velocity"), 4_900_000_000, twist);
    c.apply(&pose, 5_000_000_000, &latest, &mut out).unwrap();
    let Message::Odometry(o) = &out[0] else {
        panic!("{:?}", out[0]);
    };
    assert_eq!(o.pose.position, [1.0, 2.0, 0.0]);
    assert_eq!(o.twist_linear, [0.3, 0.0, 0.0], "the body twist as given");
    assert_eq!(o.header.stamp.sec, 5);
    let e = c
        .apply(&pose, 7_000_000_000, &latest, &mut out)
        .unwrap_err();
    assert!(e.contains("2.1 s older"), "{e}");
}
