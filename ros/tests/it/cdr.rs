//! CDR round trips and bad buffers.

use cartomatic_ros::cdr::{self, CdrError};
use cartomatic_ros::msg::{Header, PointCloud2, TfMessage, Time, TransformStamped};

#[test]
fn a_header_is_laid_out_as_ros_writes_it() {
    let h = Header {
        stamp: Time { sec: 1, nanosec: 2 },
        frame_id: "map".into(),
    };
    let bytes = cdr::encode(&h);
    // Encapsulation, sec, nanosec, string length (with its NUL), "map\0".
    assert_eq!(
        bytes,
        [
            0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 4, 0, 0, 0, b'm', b'a', b'p', 0
        ]
    );
    let back: Header<'_> = cdr::decode(&bytes).expect("decodes");
    assert_eq!(back, h);
}

#[test]
fn big_endian_payloads_decode_too() {
    let bytes = [0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 1, 0];
    let h: Header<'_> = cdr::decode(&bytes).expect("decodes");
    assert_eq!(h.stamp, Time { sec: 1, nanosec: 2 });
    assert_eq!(h.frame_id, "");
}

#[test]
fn every_cut_of_a_message_is_an_error_not_a_panic() {
    let msg = TfMessage {
        transforms: vec![TransformStamped {
            child_frame_id: "base_link".into(),
            ..Default::default()
        }],
    };
    let bytes = cdr::encode(&msg);
    let back: TfMessage<'_> = cdr::decode(&bytes).expect("whole message");
    assert_eq!(back, msg);
    for n in 0..bytes.len() {
        let r = cdr::decode::<TfMessage<'_>>(&bytes[..n]);
        let e = r.expect_err("a cut message");
        assert!(
            matches!(e, CdrError::NoHeader(_) | CdrError::Truncated),
            "{n}: {e}"
        );
        assert_eq!(e.kind(), "cdr_truncated");
    }
}

#[test]
fn other_representations_are_refused() {
    let e = cdr::decode::<Header<'_>>(&[0, 3, 0, 0, 0, 0, 0, 0]).expect_err("PL_CDR_LE");
    assert_eq!(e, CdrError::Representation(3));
    assert_eq!(e.kind(), "cdr_representation");
}

#[test]
fn a_huge_sequence_length_fails_without_allocating_it() {
    // A PointCloud2 whose `fields` claims 2^32 - 1 elements.
    let mut bytes = cdr::encode(&PointCloud2::default());
    // header: stamp (8) + frame_id (4 + 1, padded to 4) → height at 16, width, then fields.
    let fields_at = 4 + 8 + 8 + 4 + 4;
    bytes[fields_at..fields_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(cdr::decode::<PointCloud2<'_>>(&bytes).is_err());
}

proptest::proptest! {
    /// The fuzz target's body over random bytes behind a valid header, and every cut of real
    /// messages: an answer or an error, never a panic.
    #[test]
    fn the_fuzz_body_never_panics(body in proptest::collection::vec(proptest::num::u8::ANY, 0..512), le: bool) {
        let mut data = vec![0, u8::from(le), 0, 0];
        data.extend(body);
        cartomatic_ros::fuzz(&data);
    }
}

#[test]
fn every_cut_of_a_real_cloud_goes_through_the_fuzz_body() {
    use cartomatic_ros::cloud::Cloud as PointCloud;
    let c = PointCloud {
        width: 3,
        height: 2,
        xyz: vec![[1.0, 2.0, 3.0]; 6],
        rgb: vec![[1, 2, 3]; 6],
    };
    let bytes = cdr::encode(&cartomatic_ros::cloud::from_point_cloud(
        &c,
        "f",
        Time::default(),
    ));
    for n in 0..=bytes.len() {
        cartomatic_ros::fuzz(&bytes[..n]);
    }
}
