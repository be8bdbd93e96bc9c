//! The typed CDR decoders of the log schema (`RosMessage::decode_into` for
//! Broadcast, Odometry, PoseStamped, Status).
//!
//! Input: the first byte picks the type, the rest is the payload. Checks:
//! - decoding into a message that already holds another value (the reuse
//!   path) gives what a fresh decode gives;
//! - a decoded message encodes and decodes back to itself (bit for bit);
//! - the dynamic decoder, given the bundled definition, accepts exactly the
//!   payloads the typed decoder accepts.
#![no_main]

use libfuzzer_sys::fuzz_target;
use meshwatch_analyze::{Broadcast, Odometry, PoseStamped, Status};
use meshwatch_ingest::decode_value;
use meshwatch_ingest::{MsgRegistry, RosMessage};

fn check<M>(payload: &[u8], warm: M)
where
    M: RosMessage + Default + std::fmt::Debug,
{
    let fresh = M::decode(payload);
    let mut reused = warm;
    let again = reused.decode_into(payload);
    match (&fresh, &again) {
        // Compared as encoded bytes: NaN != NaN, but its bits are equal.
        (Ok(m), Ok(())) => assert_eq!(
            encoded(m),
            encoded(&reused),
            "decode_into a warm message differs"
        ),
        (Err(a), Err(b)) => assert_eq!(a, b, "decode_into a warm message fails otherwise"),
        _ => panic!("fresh decode {fresh:?}, warm decode {again:?}"),
    }
    let layout = MsgRegistry::bundled()
        .resolve(M::TYPE_NAME)
        .expect("bundled definitions resolve");
    let dynamic = decode_value(&layout, payload);
    assert_eq!(
        fresh.is_ok(),
        dynamic.is_ok(),
        "typed {:?} vs dynamic {:?}",
        fresh.as_ref().err(),
        dynamic.as_ref().err()
    );
    if let Ok(m) = fresh {
        let bytes = encoded(&m);
        let back = M::decode(&bytes).expect("what was encoded decodes");
        assert_eq!(bytes, encoded(&back), "encode/decode is not a round trip");
    }
}

fn encoded<M: RosMessage>(m: &M) -> Vec<u8> {
    let mut bytes = Vec::new();
    m.encode(&mut bytes);
    bytes
}

fn warm_broadcast() -> Broadcast {
    Broadcast {
        sender: "robot10".into(),
        receiver: "robot7".into(),
        obstacles: vec![[1.0, 2.0, 0.0]; 3],
        neighbors: vec!["robot1".into(), "robot2".into(), "robot3".into()],
        ..Default::default()
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&kind, payload)) = data.split_first() else {
        return;
    };
    match kind % 4 {
        0 => check(payload, warm_broadcast()),
        1 => check(
            payload,
            Odometry {
                child_frame_id: "base_footprint".into(),
                ..Default::default()
            },
        ),
        2 => check(payload, PoseStamped::default()),
        _ => check(
            payload,
            Status {
                robot: "robot1".into(),
                mode: "hidden".into(),
                compromised: vec!["robot4".into(), "robot8".into()],
                ..Default::default()
            },
        ),
    }
});
