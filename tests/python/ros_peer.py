"""ROS 2's own message classes and CDR (rclpy.serialization, ROS 2 Kilted wheels from PyPI), and
mcap-ros2-support's dynamic encoder and decoder, as a peer of the Rust side (cartomatic-ros).

Run with the tests' venv (tests/python/setup-venv.sh). RMW_IMPLEMENTATION must be unset (or
rmw_fastrtps_cpp): the wheels hold only Fast DDS's rmw, and rclpy exits at import otherwise.

  encode-cloud RAW W H STAMP_NS FRAME OUT    RAW: per point x, y, z float32 then r, g, b uint8
                                             (little endian); writes a PointCloud2 in PCL's
                                             PointXYZRGB layout (point_step 32, rgb at 16)
  encode-depth RAW W H STAMP_NS FRAME OUTDIR the same points as a 32FC1 depth image, a bgr8 colour
                                             image and a CameraInfo whose K is fitted to the
                                             points (depth.cdr, colour.cdr, info.cdr, k.json)
  encode-misc OUTDIR                         a PoseWithCovarianceStamped, an Odometry, an
                                             OccupancyGrid (rclpy) and a TFMessage (mcap_ros2's
                                             encoder: tf2_msgs is not on PyPI), with values.json
  encode-grid SPEC OUT                       an OccupancyGrid (rclpy) from SPEC (JSON: frame,
                                             resolution, width, height, origin [x, y], and
                                             occupied [[col, row], ...] at 100, the rest 0)
  decode FILE TYPE                           decodes FILE (rclpy for sensor/nav/geometry/
                                             visualization types, mcap_ros2 for tf2_msgs and
                                             vision_msgs, given MSGDIR's definitions) and prints
                                             it as JSON
  hashes NAME...                             the RIHS01 hash of each type as its installed package
                                             ships it (share/<pkg>/msg/<Type>.json), or null
  publish ENDPOINT RAWDIR [images]            a ROS 2 robot over rmw_zenoh (eclipse-zenoh): waits for
                                             the agent's node and subscription in the graph
                                             (@ros2_lv liveliness), then publishes each frame of
                                             RAWDIR/frames.json (rclpy's PointCloud2, /tf from
                                             mcap_ros2; with `images`, depth + colour + CameraInfo
                                             as encode-depth makes them) with rmw_zenoh's
                                             attachment, and waits for
                                             the agent's Detection3DArray (decoded by mcap_ros2)
                                             before the next; prints GRAPH and DETECTIONS lines
  bag RAWDIR OUT                             a ROS 2 bag (MCAP, mcap_ros2.writer) of the frames
                                             RAWDIR/frames.json lists: /camera/depth/points and /tf
"""

import json
import os
import sys

import numpy as np

MSGDIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "ros", "msg")


def _rclpy():
    from rclpy.serialization import deserialize_message, serialize_message

    return serialize_message, deserialize_message


def _header(stamp_ns, frame):
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    return Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame)


def _points(raw, w, h):
    data = np.fromfile(raw, dtype=np.dtype([("xyz", "<f4", 3), ("rgb", "u1", 3)]))
    assert data.shape[0] == w * h, (data.shape, w, h)
    return data["xyz"], data["rgb"]


def encode_cloud(raw, w, h, stamp_ns, frame, out):
    serialize, _ = _rclpy()
    msg = _pointcloud2({"raw": raw, "width": w, "height": h, "stamp_ns": stamp_ns, "frame": frame})
    with open(out, "wb") as f:
        f.write(serialize(msg))


def _depth_images(raw, w, h, stamp_ns, frame):
    """The points of RAW as a 32FC1 depth image, a bgr8 colour image and a CameraInfo whose K
    is fitted to them (least squares), and K."""
    from sensor_msgs.msg import CameraInfo, Image

    xyz, rgb = _points(raw, w, h)
    u = np.tile(np.arange(w), h).astype(np.float64)
    v = np.repeat(np.arange(h), w).astype(np.float64)
    ok = np.isfinite(xyz).all(axis=1) & (xyz[:, 2] > 0)
    x, y, z = (xyz[ok, i].astype(np.float64) for i in range(3))
    # u = fx x/z + cx, v = fy y/z + cy: least squares over the valid points.
    fx, cx = np.polyfit(x / z, u[ok], 1)
    fy, cy = np.polyfit(y / z, v[ok], 1)
    depth = np.full(w * h, np.nan, dtype="<f4")
    depth[ok] = xyz[ok, 2]
    hdr = _header(stamp_ns, frame)
    dimg = Image(header=hdr, height=h, width=w, encoding="32FC1", is_bigendian=0, step=4 * w,
                 data=depth.tobytes())
    cimg = Image(header=hdr, height=h, width=w, encoding="bgr8", is_bigendian=0, step=3 * w,
                 data=rgb[:, ::-1].copy().tobytes())
    info = CameraInfo(header=hdr, height=h, width=w, distortion_model="plumb_bob",
                      d=[0.0] * 5, k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
                      r=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                      p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])
    return dimg, cimg, info, (fx, fy, cx, cy)


def encode_depth(raw, w, h, stamp_ns, frame, outdir):
    serialize, _ = _rclpy()
    dimg, cimg, info, (fx, fy, cx, cy) = _depth_images(raw, w, h, stamp_ns, frame)
    for name, msg in (("depth", dimg), ("colour", cimg), ("info", info)):
        with open(os.path.join(outdir, name + ".cdr"), "wb") as f:
            f.write(serialize(msg))
    with open(os.path.join(outdir, "k.json"), "w") as f:
        json.dump({"fx": fx, "fy": fy, "cx": cx, "cy": cy}, f)


def _schema(name):
    pkg, _, ty = name.split("/")
    with open(os.path.join(MSGDIR, f"{pkg}__{ty}.msg")) as f:
        return f.read()


def _dynamic_encode(name, value):
    from mcap_ros2._dynamic import serialize_dynamic

    return serialize_dynamic(name, _schema(name))[name](value)


def encode_misc(outdir):
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from nav_msgs.msg import OccupancyGrid, Odometry

    serialize, _ = _rclpy()
    values = {}
    p = PoseWithCovarianceStamped(header=_header(1_700_000_000_500_000_000, "map"))
    p.pose.pose.position.x, p.pose.pose.position.y = 3.25, -1.5
    p.pose.pose.orientation.z, p.pose.pose.orientation.w = 0.6, 0.8
    p.pose.covariance = [float(i) for i in range(36)]
    o = Odometry(header=_header(1_700_000_001_000_000_000, "odom"), child_frame_id="base_link")
    o.pose.pose.position.x = 0.5
    o.pose.pose.orientation.w = 1.0
    o.twist.twist.linear.x = 0.2
    g = OccupancyGrid(header=_header(1_700_000_002_000_000_000, "map"))
    g.info.resolution, g.info.width, g.info.height = 0.05, 4, 3
    g.info.origin.position.x, g.info.origin.position.y = -1.0, -2.0
    g.info.origin.orientation.w = 1.0
    g.data = [0, 100, -1, 0, 0, 0, 100, 100, -1, -1, 0, 50]
    for name, msg in (("pose", p), ("odom", o), ("grid", g)):
        with open(os.path.join(outdir, name + ".cdr"), "wb") as f:
            f.write(serialize(msg))
    tf = {"transforms": [
        {"header": {"stamp": {"sec": 1_700_000_000, "nanosec": 250}, "frame_id": "odom"},
         "child_frame_id": "base_link",
         "transform": {"translation": {"x": 1.0, "y": 2.0, "z": 0.0},
                       "rotation": {"x": 0.0, "y": 0.0, "z": 0.6, "w": 0.8}}},
        {"header": {"stamp": {"sec": 1_700_000_000, "nanosec": 250}, "frame_id": "base_link"},
         "child_frame_id": "camera_depth_optical_frame",
         "transform": {"translation": {"x": 0.1, "y": 0.0, "z": 0.5},
                       "rotation": {"x": -0.5, "y": 0.5, "z": -0.5, "w": 0.5}}}]}
    with open(os.path.join(outdir, "tf.cdr"), "wb") as f:
        f.write(_dynamic_encode("tf2_msgs/msg/TFMessage", tf))
    values["tf"] = tf
    with open(os.path.join(outdir, "values.json"), "w") as f:
        json.dump(values, f)


def encode_grid(spec_path, out):
    from nav_msgs.msg import OccupancyGrid

    serialize, _ = _rclpy()
    with open(spec_path) as f:
        spec = json.load(f)
    g = OccupancyGrid(header=_header(1_700_000_003_000_000_000, spec["frame"]))
    g.info.resolution = float(spec["resolution"])
    g.info.width, g.info.height = spec["width"], spec["height"]
    g.info.origin.position.x, g.info.origin.position.y = map(float, spec["origin"])
    g.info.origin.orientation.w = 1.0
    data = [0] * (spec["width"] * spec["height"])
    for c, r in spec["occupied"]:
        data[r * spec["width"] + c] = 100
    g.data = data
    with open(out, "wb") as f:
        f.write(serialize(g))


def _plain(m):
    """A decoded message (rclpy or mcap_ros2) as JSON-able values."""
    if isinstance(m, (bool, int, float, str)) or m is None:
        return m
    if isinstance(m, (bytes, bytearray)):
        return list(m)
    if isinstance(m, np.ndarray):
        return m.tolist()
    if isinstance(m, (list, tuple)) or type(m).__name__ == "array":
        return [_plain(x) for x in m]
    if hasattr(m, "get_fields_and_field_types"):
        return {k: _plain(getattr(m, k)) for k in m.get_fields_and_field_types()}
    if hasattr(m, "__slots__"):
        return {k: _plain(getattr(m, k)) for k in m.__slots__}
    return {k: _plain(v) for k, v in vars(m).items() if not k.startswith("_")}


def decode(path, name):
    with open(path, "rb") as f:
        data = f.read()
    pkg = name.split("/")[0]
    if pkg in ("tf2_msgs", "vision_msgs"):
        from mcap_ros2._dynamic import generate_dynamic

        msg = generate_dynamic(name, _schema(name))[name](data)
    else:
        import importlib

        _, deserialize = _rclpy()
        ty = getattr(importlib.import_module(f"{pkg}.msg"), name.split("/")[2])
        msg = deserialize(data, ty)
    json.dump(_plain(msg), sys.stdout)


def _tf(fr, t):
    """The frame's transforms as a TFMessage value (mcap_ros2's dict form) stamped `t` ns."""
    stamp = {"sec": t // 10**9, "nanosec": t % 10**9}
    return {"transforms": [{"header": {"stamp": stamp, "frame_id": tr["parent"]},
                            "child_frame_id": tr["child"],
                            "transform": {"translation": dict(zip("xyz", tr["xyz"])),
                                          "rotation": dict(zip("xyzw", tr["quat"]))}}
                           for tr in fr["transforms"]]}


def bag(rawdir, out):
    from mcap_ros2.writer import Writer

    with open(os.path.join(rawdir, "frames.json")) as f:
        frames = json.load(f)
    pc_name, tf_name = "sensor_msgs/msg/PointCloud2", "tf2_msgs/msg/TFMessage"
    with open(out, "wb") as f:
        w = Writer(f)
        pc_schema = w.register_msgdef(pc_name, _schema(pc_name))
        tf_schema = w.register_msgdef(tf_name, _schema(tf_name))
        for fr in frames:
            xyz, rgb = _points(fr["raw"], fr["width"], fr["height"])
            t = fr["stamp_ns"]
            stamp = {"sec": t // 10**9, "nanosec": t % 10**9}
            packed = np.zeros(len(xyz), dtype=np.dtype({"names": ["x", "y", "z", "rgb"],
                                                        "formats": ["<f4", "<f4", "<f4", "<u4"],
                                                        "offsets": [0, 4, 8, 12], "itemsize": 16}))
            packed["x"], packed["y"], packed["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
            packed["rgb"] = ((rgb[:, 0].astype(np.uint32) << 16)
                             | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2])
            w.write_message("/tf", tf_schema, _tf(fr, t - 1000), log_time=t - 1000,
                            publish_time=t - 1000)
            cloud = {"header": {"stamp": stamp, "frame_id": fr["frame"]},
                     "height": fr["height"], "width": fr["width"],
                     "fields": [{"name": n, "offset": 4 * i, "datatype": 7, "count": 1}
                                for i, n in enumerate(["x", "y", "z", "rgb"])],
                     "is_bigendian": False, "point_step": 16, "row_step": 16 * fr["width"],
                     "data": packed.tobytes(), "is_dense": False}
            w.write_message("/camera/depth/points", pc_schema, cloud, log_time=t, publish_time=t)
            w.write_message("/tf", tf_schema, _tf(fr, t + 1000), log_time=t + 1000,
                            publish_time=t + 1000)
        w.finish()


def hashes(names):
    share = os.path.join(sys.prefix, "share")
    out = {}
    for name in names:
        pkg, _, ty = name.split("/")
        path = os.path.join(share, pkg, "msg", ty + ".json")
        if os.path.exists(path):
            with open(path) as f:
                out[name] = json.load(f)["type_hashes"][0]["hash_string"]
        else:
            out[name] = None
    json.dump(out, sys.stdout)


PC_DDS = "sensor_msgs::msg::dds_::PointCloud2_"
TF_DDS = "tf2_msgs::msg::dds_::TFMessage_"
DET_DDS = "vision_msgs::msg::dds_::Detection3DArray_"
HASH = {PC_DDS: "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
        TF_DDS: "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"}


def _pointcloud2(fr):
    from sensor_msgs.msg import PointCloud2, PointField

    xyz, rgb = _points(fr["raw"], fr["width"], fr["height"])
    rec = np.zeros(len(xyz), dtype=np.dtype({"names": ["x", "y", "z", "rgb"],
                                             "formats": ["<f4", "<f4", "<f4", "<u4"],
                                             "offsets": [0, 4, 8, 16], "itemsize": 32}))
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    rec["rgb"] = (rgb[:, 0].astype(np.uint32) << 16) | (rgb[:, 1].astype(np.uint32) << 8) | rgb[:, 2]
    return PointCloud2(
        header=_header(fr["stamp_ns"], fr["frame"]), height=fr["height"], width=fr["width"],
        is_bigendian=False, point_step=32, row_step=32 * fr["width"],
        is_dense=bool(np.isfinite(xyz).all()),
        fields=[PointField(name=n, offset=o, datatype=PointField.FLOAT32, count=1)
                for n, o in (("x", 0), ("y", 4), ("z", 8), ("rgb", 16))],
        data=rec.tobytes())


def publish(endpoint, rawdir, mode="cloud"):
    import hashlib
    import struct
    import threading
    import time

    import zenoh
    from mcap_ros2._dynamic import generate_dynamic

    serialize, _ = _rclpy()
    with open(os.path.join(rawdir, "frames.json")) as f:
        frames = json.load(f)
    conf = zenoh.Config()
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    det_name = "vision_msgs/msg/Detection3DArray"
    decode_det = generate_dynamic(det_name, _schema(det_name))[det_name]
    got = []
    cond = threading.Condition()

    def on_detections(sample):
        att = sample.attachment.to_bytes() if sample.attachment is not None else b""
        msg = decode_det(sample.payload.to_bytes())
        with cond:
            got.append({"key": str(sample.key_expr), "attachment": len(att),
                        "sequence": struct.unpack_from("<q", att)[0] if len(att) == 33 else None,
                        "stamp_ns": msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                        "frame_id": msg.header.frame_id,
                        "ids": [d.id for d in msg.detections],
                        "classes": [[h.hypothesis.class_id for h in d.results] for d in msg.detections],
                        "positions": [[d.bbox.center.position.x, d.bbox.center.position.y,
                                       d.bbox.center.position.z] for d in msg.detections]})
            cond.notify_all()

    with zenoh.open(conf) as session:
        # The agent in the graph: its node and its subscriptions to every topic it needs (the
        # cloud, or the depth and colour images and the camera info; and TF). A frame published
        # before one of them is matched is lost, and the agent then waits for a frame that
        # never comes.
        graph = []
        wanted = (["%camera%depth%points/"] if mode == "cloud" else
                  ["%camera%depth%image_rect_raw/", "%camera%color%image_raw/",
                   "%camera%depth%camera_info/"]) + ["%tf/"]
        deadline = time.time() + 60
        while time.time() < deadline:
            graph = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**")
                     if r.ok is not None]
            if all(any("/MS/" in t and w in t for t in graph) for w in wanted):
                break
            time.sleep(0.2)
        # The subscriptions' routes reach this session with their tokens or just after.
        time.sleep(0.2)
        print("GRAPH " + json.dumps(sorted(graph)), flush=True)
        sub = session.declare_subscriber(f"0/detections/{DET_DDS}/*", on_detections)
        gid = hashlib.sha256(b"ros_peer").digest()[:16]
        cloud_key = f"0/camera/depth/points/{PC_DDS}/{HASH[PC_DDS]}"
        tf_key = f"0/tf/{TF_DDS}/{HASH[TF_DDS]}"
        tf_name = "tf2_msgs/msg/TFMessage"
        encode_tf = __import__("mcap_ros2._dynamic", fromlist=["x"]).serialize_dynamic(
            tf_name, _schema(tf_name))[tf_name]
        seq = {"cloud": 0, "tf": 0, "depth": 0, "colour": 0, "info": 0}
        img_dds, info_dds = "sensor_msgs::msg::dds_::Image_", "sensor_msgs::msg::dds_::CameraInfo_"
        share = os.path.join(sys.prefix, "share", "sensor_msgs", "msg")

        def rihs(ty):
            with open(os.path.join(share, ty + ".json")) as f:
                return json.load(f)["type_hashes"][0]["hash_string"]

        image_keys = {
            "depth": f"0/camera/depth/image_rect_raw/{img_dds}/{rihs('Image')}",
            "colour": f"0/camera/color/image_raw/{img_dds}/{rihs('Image')}",
            "info": f"0/camera/depth/camera_info/{info_dds}/{rihs('CameraInfo')}",
        }

        def put(key, which, data):
            seq[which] += 1
            att = struct.pack("<qqB", seq[which], time.time_ns(), 16) + gid
            session.put(key, data, attachment=att)

        for fr in frames:
            t = fr["stamp_ns"]
            # TF just before and just after the cloud, so that its stamp is covered.
            put(tf_key, "tf", encode_tf(_tf(fr, t - 1000)))
            with cond:
                before = len(got)
            if mode == "cloud":
                put(cloud_key, "cloud", bytes(serialize(_pointcloud2(fr))))
            else:
                dimg, cimg, info, _ = _depth_images(fr["raw"], fr["width"], fr["height"], t,
                                                    fr["frame"])
                for which, msg in (("info", info), ("colour", cimg), ("depth", dimg)):
                    put(image_keys[which], which, bytes(serialize(msg)))
            put(tf_key, "tf", encode_tf(_tf(fr, t + 1000)))
            with cond:
                cond.wait_for(lambda: len(got) > before, timeout=60)
        time.sleep(0.2)
        sub.undeclare()
    print("DETECTIONS " + json.dumps(got), flush=True)


def main(argv):
    cmd, args = argv[1], argv[2:]
    if cmd == "encode-cloud":
        encode_cloud(args[0], int(args[1]), int(args[2]), int(args[3]), args[4], args[5])
    elif cmd == "encode-depth":
        encode_depth(args[0], int(args[1]), int(args[2]), int(args[3]), args[4], args[5])
    elif cmd == "encode-misc":
        encode_misc(args[0])
    elif cmd == "encode-grid":
        encode_grid(args[0], args[1])
    elif cmd == "decode":
        decode(args[0], args[1])
    elif cmd == "hashes":
        hashes(args)
    elif cmd == "publish":
        publish(*args)
    elif cmd == "bag":
        bag(args[0], args[1])
    else:
        raise SystemExit(f"unknown command {cmd}")


if __name__ == "__main__":
    main(sys.argv)
