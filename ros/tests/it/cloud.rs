//! PointCloud2 layouts and bad clouds.

use cartomatic_ros::cloud::Cloud as PointCloud;
use cartomatic_ros::cloud::{CloudError, from_point_cloud, to_point_cloud};
use cartomatic_ros::msg::{PointCloud2, PointField, Time, datatype};

fn small_cloud() -> PointCloud {
    let mut c = PointCloud {
        width: 3,
        height: 2,
        ..Default::default()
    };
    for i in 0..6 {
        let f = i as f32;
        c.xyz.push(if i == 4 {
            [f32::NAN; 3]
        } else {
            [f * 0.1, -f * 0.2, 1.0 + f]
        });
        c.rgb.push([i as u8 * 40, 200 - i as u8, 7]);
    }
    c
}

fn field(name: &str, offset: u32, datatype: u8) -> PointField<'static> {
    PointField {
        name: name.to_owned().into(),
        offset,
        datatype,
        count: 1,
    }
}

#[test]
fn our_own_layout_round_trips() {
    let c = small_cloud();
    let msg = from_point_cloud(&c, "camera_depth_optical_frame", Time::default());
    let back = to_point_cloud(&msg).expect("converts");
    assert_eq!((back.width, back.height), (3, 2));
    assert_eq!(back.rgb, c.rgb);
    for (a, b) in back.xyz.iter().zip(&c.xyz) {
        assert!(a == b || (a[0].is_nan() && b[0].is_nan()), "{a:?} {b:?}");
    }
}

/// Writes `c` with padding, in the given byte order, with separate r, g, b bytes and f64 z.
fn exotic(c: &PointCloud, big: bool) -> PointCloud2<'static> {
    let point_step = 40u32;
    let row_step = point_step * c.width as u32 + 12;
    let mut data = vec![0u8; (row_step * c.height as u32) as usize];
    for (i, (p, rgb)) in c.xyz.iter().zip(&c.rgb).enumerate() {
        let (row, col) = (i / c.width, i % c.width);
        let at = row * row_step as usize + col * point_step as usize;
        let put4 = |d: &mut [u8], o: usize, v: f32| {
            let b = if big {
                v.to_be_bytes()
            } else {
                v.to_le_bytes()
            };
            d[at + o..at + o + 4].copy_from_slice(&b);
        };
        put4(&mut data, 8, p[1]);
        put4(&mut data, 20, p[0]);
        let z = f64::from(p[2]);
        let b = if big {
            z.to_be_bytes()
        } else {
            z.to_le_bytes()
        };
        data[at + 24..at + 32].copy_from_slice(&b);
        data[at + 33] = rgb[0];
        data[at + 34] = rgb[1];
        data[at + 35] = rgb[2];
    }
    PointCloud2 {
        height: c.height as u32,
        width: c.width as u32,
        fields: vec![
            field("intensity", 0, datatype::FLOAT32),
            field("y", 8, datatype::FLOAT32),
            field("x", 20, datatype::FLOAT32),
            field("z", 24, datatype::FLOAT64),
            field("r", 33, datatype::UINT8),
            field("g", 34, datatype::UINT8),
            field("b", 35, datatype::UINT8),
        ],
        is_bigendian: big,
        point_step,
        row_step,
        data: data.into(),
        is_dense: false,
        ..Default::default()
    }
}

#[test]
fn fields_by_name_and_offset_padding_and_either_byte_order() {
    let c = small_cloud();
    for big in [false, true] {
        let back = to_point_cloud(&exotic(&c, big)).expect("converts");
        assert_eq!(back.rgb, c.rgb, "big endian {big}");
        for (a, b) in back.xyz.iter().zip(&c.xyz) {
            assert!(a == b || (a[0].is_nan() && b[0].is_nan()), "{a:?} {b:?}");
        }
    }
}

#[test]
fn bad_clouds_are_refused_by_kind() {
    let c = small_cloud();
    let good = exotic(&c, false);

    let mut short = good.clone();
    short.data = short.data[..short.data.len() - 1].to_vec().into();
    let e = to_point_cloud(&short).expect_err("short data");
    assert_eq!(e.kind(), "cloud_short_data", "{e}");

    let mut empty = good.clone();
    empty.width = 0;
    assert_eq!(
        to_point_cloud(&empty).map_err(|e| e.kind()),
        Err("cloud_empty")
    );

    let mut unknown = good.clone();
    unknown.fields[2].datatype = 42;
    let e = to_point_cloud(&unknown).expect_err("unknown type");
    assert!(
        matches!(e, CloudError::FieldType { datatype: 42, .. }),
        "{e}"
    );
    assert_eq!(e.kind(), "cloud_field_type");

    let mut no_z = good.clone();
    no_z.fields.retain(|f| f.name != "z");
    assert_eq!(
        to_point_cloud(&no_z).map_err(|e| e.kind()),
        Err("cloud_missing_field")
    );

    let mut past = good.clone();
    past.fields[1].offset = 38;
    assert_eq!(
        to_point_cloud(&past).map_err(|e| e.kind()),
        Err("cloud_layout")
    );

    let mut rows = good.clone();
    rows.row_step = 10;
    assert_eq!(
        to_point_cloud(&rows).map_err(|e| e.kind()),
        Err("cloud_layout")
    );

    let mut huge = good;
    huge.width = u32::MAX;
    huge.height = u32::MAX;
    assert_eq!(
        to_point_cloud(&huge).map_err(|e| e.kind()),
        Err("cloud_too_large")
    );
}

proptest::proptest! {
    /// Whatever the header says, conversion answers (a cloud or an error), never panics.
    #[test]
    fn any_header_over_any_data_never_panics(
        width in 0u32..64, height in 0u32..8, point_step in 0u32..64, row_step in 0u32..4096,
        offsets in proptest::collection::vec((0u32..80, 0u8..10), 3),
        len in 0usize..4096, big: bool,
    ) {
        let names = ["x", "y", "z"];
        let fields = offsets.iter().zip(names).map(|(&(o, d), n)| field(n, o, d)).collect();
        let msg = PointCloud2 {
            width, height, point_step, row_step, fields, is_bigendian: big,
            data: vec![0x41; len].into(),
            ..Default::default()
        };
        let _ = to_point_cloud(&msg);
    }
}
