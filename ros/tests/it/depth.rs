//! Depth + colour + calibration into clouds.

use cartomatic_ros::depth::to_point_cloud;
use cartomatic_ros::msg::{CameraInfo, Fixed, Image};

fn info(w: u32, h: u32) -> CameraInfo<'static> {
    CameraInfo {
        width: w,
        height: h,
        k: Fixed([525.0, 0.0, 319.5, 0.0, 525.0, 239.5, 0.0, 0.0, 1.0]),
        ..Default::default()
    }
}

fn image(w: u32, h: u32, encoding: &str, bpp: u32, data: Vec<u8>) -> Image<'static> {
    Image {
        width: w,
        height: h,
        encoding: encoding.to_owned().into(),
        step: w * bpp,
        data: data.into(),
        ..Default::default()
    }
}

#[test]
fn millimetres_and_metres_give_the_same_points() {
    let (w, h) = (640u32, 480u32);
    let mm: Vec<u16> = (0..w * h)
        .map(|i| {
            if i % 7 == 0 {
                0
            } else {
                800 + (i % 1000) as u16
            }
        })
        .collect();
    let d16 = image(
        w,
        h,
        "16UC1",
        2,
        mm.iter().flat_map(|v| v.to_le_bytes()).collect(),
    );
    let d32 = image(
        w,
        h,
        "32FC1",
        4,
        mm.iter()
            .flat_map(|&v| {
                if v == 0 {
                    f32::NAN
                } else {
                    f32::from(v) * 1e-3
                }
                .to_le_bytes()
            })
            .collect(),
    );
    let colour = image(
        w,
        h,
        "bgr8",
        3,
        (0..w * h * 3).map(|i| (i % 251) as u8).collect(),
    );
    let a = to_point_cloud(&d16, &colour, &info(w, h)).expect("16UC1");
    let b = to_point_cloud(&d32, &colour, &info(w, h)).expect("32FC1");
    assert_eq!((a.width, a.height), (640, 480));
    assert_eq!(a.rgb, b.rgb);
    // bgr8: pixel 1 is bytes 3, 4, 5 → r = 5.
    assert_eq!(a.rgb[1], [5, 4, 3]);
    for (p, q) in a.xyz.iter().zip(&b.xyz) {
        assert!(p[0].is_nan() == q[0].is_nan());
        if !p[0].is_nan() {
            for k in 0..3 {
                assert!((p[k] - q[k]).abs() < 1e-6, "{p:?} {q:?}");
            }
        }
    }
    // The principal point's ray: pixel (319.5, 239.5) is between four pixels; pixel (0, 0)
    // lies left of and above it.
    let p = a.xyz[1];
    assert!(p[0] < 0.0 && p[1] < 0.0 && p[2] > 0.0);
    assert!(a.xyz[0][0].is_nan(), "0 mm is no depth");
}

#[test]
fn bad_images_are_refused_by_kind() {
    let (w, h) = (4u32, 3u32);
    let d = image(w, h, "16UC1", 2, vec![1; 24]);
    let c = image(w, h, "rgb8", 3, vec![1; 36]);
    assert!(to_point_cloud(&d, &c, &info(w, h)).is_ok());
    let kind = |d: &Image<'_>, c: &Image<'_>, i: &CameraInfo<'_>| {
        to_point_cloud(d, c, i).map(|_| ()).map_err(|e| e.kind())
    };
    let mut short = d.clone();
    short.data = vec![1; 23].into();
    assert_eq!(kind(&short, &c, &info(w, h)), Err("image_size"));
    let mut enc = d.clone();
    enc.encoding = "yuv422".into();
    assert_eq!(kind(&enc, &c, &info(w, h)), Err("image_encoding"));
    let mut cenc = c.clone();
    cenc.encoding = "bayer_rggb8".into();
    assert_eq!(kind(&d, &cenc, &info(w, h)), Err("image_encoding"));
    let empty = image(0, 0, "16UC1", 2, vec![]);
    assert_eq!(kind(&empty, &c, &info(w, h)), Err("image_empty"));
    assert_eq!(kind(&d, &c, &CameraInfo::default()), Err("camera_info"));
}
