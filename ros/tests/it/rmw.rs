//! rmw_zenoh's keys, tokens, QoS strings and attachments, against rmw_zenoh's own examples
//! (ros2/rmw_zenoh docs/design.md).

use cartomatic_ros::rmw::{Attachment, Entity, Graph, Qos, gid};
use cartomatic_ros::types::{self, MsgType};

const STRING: MsgType = MsgType {
    name: "std_msgs/msg/String",
    hash: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    definition: "string data\n",
};

#[test]
fn keys_and_tokens_match_rmw_zenohs_examples() {
    let g = Graph::new(2, "", "listener").expect("names");
    assert_eq!(
        g.topic_key("chatter", &STRING).expect("key"),
        "2/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    );
    let zid = "aac3178e146ba6f1fc6e6a4085e77f21";
    assert_eq!(
        g.node_token(zid, 0),
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    );
    assert_eq!(
        g.entity_token(
            zid,
            0,
            10,
            Entity::Subscription,
            "/chatter",
            &STRING,
            &Qos::DEFAULT
        )
        .expect("token"),
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/\
         std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
    );
}

#[test]
fn names_resolve_in_the_namespace() {
    let g = Graph::new(0, "robot1", "cartomatic_agent").expect("names");
    assert_eq!(g.namespace, "/robot1");
    assert_eq!(
        g.resolve("camera/points").expect("relative"),
        "/robot1/camera/points"
    );
    assert_eq!(g.resolve("/tf").expect("absolute"), "/tf");
    assert!(
        g.topic_key("camera/points", &types::POINT_CLOUD2)
            .expect("key")
            .starts_with("0/robot1/camera/points/sensor_msgs::msg::dds_::PointCloud2_/RIHS01_9198")
    );
    assert_eq!(
        g.topic_key_any_hash("/tf", &types::TF_MESSAGE)
            .expect("key"),
        "0/tf/tf2_msgs::msg::dds_::TFMessage_/*"
    );
    let t = g
        .entity_token(
            "z",
            0,
            3,
            Entity::Publisher,
            "detections",
            &types::DETECTION3D_ARRAY,
            &Qos::DEFAULT,
        )
        .expect("token");
    assert!(t.contains("/MP/%/%robot1/cartomatic_agent/%robot1%detections/vision_msgs::msg::dds_::Detection3DArray_/"));
    for bad in ["", "a b", "1abc", "a//b", "x/"] {
        assert!(g.resolve(bad).is_err(), "{bad:?}");
    }
    assert!(Graph::new(0, "/", "bad-name").is_err());
}

#[test]
fn qos_strings_are_rmw_zenohs() {
    assert_eq!(Qos::DEFAULT.keyexpr(), "::,10:,:,:,,");
    assert_eq!(Qos::SENSOR_DATA.keyexpr(), "2::,5:,:,:,,");
    assert_eq!(Qos::LATCHED.keyexpr(), ":1:,1:,:,:,,");
}

#[test]
fn the_gid_is_xxh3_128_of_the_token_and_the_attachment_is_33_bytes() {
    // XXH3-128 of "" is 0x99aa06d3014798d8_6001c324468d497f.
    assert_eq!(
        gid(""),
        [
            0x7f, 0x49, 0x8d, 0x46, 0x24, 0xc3, 0x01, 0x60, 0xd8, 0x98, 0x47, 0x01, 0xd3, 0x06,
            0xaa, 0x99
        ]
    );
    let a = Attachment {
        sequence: 1,
        source_ns: 1_700_000_000_123_456_789,
        gid: [7; 16],
    };
    let b = a.encode();
    assert_eq!(
        &b[..17],
        &[
            1, 0, 0, 0, 0, 0, 0, 0, 0x15, 0xcd, 0x85, 0x3d, 0xfe, 0x9c, 0x97, 0x17, 16
        ]
    );
    assert_eq!(Attachment::decode(&b), Ok(a));
    assert!(Attachment::decode(&b[..32]).is_err());
}

#[test]
fn every_type_has_a_hash_a_dds_name_and_its_definition() {
    for t in types::ALL {
        assert!(
            t.hash.starts_with("RIHS01_") && t.hash.len() == 71,
            "{}",
            t.name
        );
        assert!(
            t.definition.contains("MSG: std_msgs/Header")
                || t.name.ends_with("MarkerArray")
                || t.name.ends_with("TFMessage"),
            "{}",
            t.name
        );
        assert_eq!(MsgType::find(&t.dds_name()), Some(*t));
    }
    assert_eq!(
        types::POINT_CLOUD2.dds_name(),
        "sensor_msgs::msg::dds_::PointCloud2_"
    );
}
