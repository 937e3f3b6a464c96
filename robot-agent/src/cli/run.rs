//! `robot-agent run`: the agent on one robot.

use anyhow::{Context, Result, bail};
use cartomatic_classify::model::Model;
use cartomatic_sim::{SimConfig, Simulation};
use cartomatic_zenoh::ZenohArgs;
use clap::Args;
use robot_agent::node::{AgentConfig, Source, run_agent};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Debug, Args)]
pub struct RunArgs {
    /// This robot's id (`[a-z0-9_-]{1,32}`; `r1` … `r7` pick the simulated robot too).
    #[arg(long)]
    robot_id: String,
    /// Frame source: `sim` (a robot of a seeded simulated arena), `pcd:DIR` (PCD frames in name
    /// order, poses from `DIR/poses.csv`: `stamp_ns,x,y,z,qx,qy,qz,qw`), `mcap:FILE` (a
    /// recording made with `--record`), `rosbag:FILE` (a ROS 2 bag in MCAP: the `--ros-*`
    /// topics, paced by the frames' stamps unless `--unpaced`) or `ros2` (live, the robot's ROS 2
    /// graph over rmw_zenoh: the same topics; the agent joins as node `--ros-node` and publishes
    /// its detections on `<namespace>/detections`).
    #[arg(long, default_value = "sim")]
    source: String,
    #[command(flatten)]
    ros: RosArgs,
    /// Record frames, poses and observations to this MCAP file (replay with `--source mcap:FILE`).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Process frames as fast as possible instead of at `--rate` (replays).
    #[arg(long)]
    unpaced: bool,
    /// Arena seed of the `sim` source.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Robots in the `sim` source's arena (their trajectories depend on it); match
    /// `cartomatic-demo --robots`. Default: the simulator's (7).
    #[arg(long, value_name = "N")]
    sim_robots: Option<usize>,
    /// Objects in the `sim` source's arena; match `cartomatic-demo --objects`. Default: the
    /// simulator's.
    #[arg(long, value_name = "N")]
    sim_objects: Option<usize>,
    /// The `sim` source's arena is the hard one (`cartomatic-demo --hard`: touching clusters,
    /// a SLAM-like drift of σ 0.15 m and 3°); match `--sim-robots` and `--sim-objects` to the
    /// demo's (3 and 60 in issue #19's setting).
    #[arg(long)]
    sim_hard: bool,
    /// Simulation time of the first frame (s).
    #[arg(long, default_value_t = 0.0)]
    start: f32,
    /// A model file from `robot-agent train` (12-D features).
    #[arg(long, value_name = "FILE")]
    model: PathBuf,
    /// Frames per second asked of the source.
    #[arg(long, default_value_t = 5.0)]
    rate: f64,
    /// Stop after this many frames.
    #[arg(long)]
    frames: Option<u64>,
    /// Follow the server's look requests (`cartomatic/v1/server/look_requests`): go and look at
    /// the objects it is unsure of, between exploration waypoints. The `sim` source drives its
    /// robot there; the `ros2` source sends each goal to the robot's navigation as a
    /// `geometry_msgs/msg/PoseStamped` on `goal_pose` (the config file's `[look]` table sets
    /// the distance, dwell, topic and timeouts, and turns this on too).
    #[arg(long)]
    follow_looks: bool,
    /// The arena's floor plan (a JSON document with a `walls` array, as the server's
    /// `[arena].floorplan_file`): the agent corrects its localisation's drift by putting the
    /// wall points of each frame on the walls, before it places objects (the config file's
    /// `[relocalise]` table sets the prior and the gates).
    #[arg(long, value_name = "FILE")]
    floorplan: Option<PathBuf>,
    /// TOML file with `[extrinsic]` (the camera on the robot), `[perception]` (floor and
    /// segmentation), `[placement]` (localisation and depth uncertainties), `[look]`
    /// (following look requests) and `[relocalise]` (the correction against `--floorplan`)
    /// tables; flags override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// The ROS 2 topics and frames of the `rosbag:` source.
#[derive(Debug, Args)]
pub struct RosArgs {
    /// `sensor_msgs/msg/PointCloud2` topic of the camera (organized, e.g. depth_image_proc's
    /// `points`).
    #[arg(long, value_name = "TOPIC", default_value = "/camera/depth/points")]
    ros_cloud: String,
    /// Take registered depth + colour images + the depth `CameraInfo` instead of a cloud:
    /// `DEPTH,COLOUR,INFO` topics (e.g. `/camera/depth_registered/image_raw,/camera/color/image_raw,/camera/depth_registered/camera_info`).
    #[arg(long, value_name = "DEPTH,COLOUR,INFO")]
    ros_images: Option<String>,
    /// Pose from a `geometry_msgs/msg/PoseWithCovarianceStamped` topic (AMCL's `/amcl_pose`)
    /// with `--extrinsic`-style mounting from the config file, instead of TF.
    #[arg(long, value_name = "TOPIC", conflicts_with = "ros_odometry")]
    ros_pose: Option<String>,
    /// Pose from a `nav_msgs/msg/Odometry` topic in the map frame, instead of TF.
    #[arg(long, value_name = "TOPIC")]
    ros_odometry: Option<String>,
    /// The map frame (REP-105).
    #[arg(long, value_name = "FRAME", default_value = "map")]
    ros_map_frame: String,
    /// The robot's base frame (REP-105).
    #[arg(long, value_name = "FRAME", default_value = "base_link")]
    ros_base_frame: String,
    /// `ros2` source: the ROS domain (rmw_zenoh's first key chunk).
    #[arg(long, value_name = "ID", env = "ROS_DOMAIN_ID", default_value_t = 0)]
    ros_domain: u32,
    /// `ros2` source: the agent node's namespace (relative topics resolve in it).
    #[arg(long, value_name = "NS", default_value = "/")]
    ros_namespace: String,
    /// `ros2` source: the agent node's name.
    #[arg(long, value_name = "NAME", default_value = "cartomatic_agent")]
    ros_node: String,
    /// `ros2` source: reach the robot's ROS 2 graph through this Zenoh endpoint (its rmw_zenoh
    /// router, `tcp/localhost:7447`) on a session of its own; without it, through the agent's
    /// session (`--connect`).
    #[arg(long, value_name = "ENDPOINT")]
    ros_connect: Vec<String>,
}

impl RosArgs {
    fn frames(
        &self,
        extrinsic: &cartomatic_perception::geometry::Extrinsic,
    ) -> Result<cartomatic_ros::frames::FrameConfig> {
        use cartomatic_ros::frames::{CameraConfig, FrameConfig, PoseConfig};
        let mut c = FrameConfig::cloud_with_tf(&self.ros_cloud);
        if let Some(images) = &self.ros_images {
            let t: Vec<&str> = images.split(',').map(str::trim).collect();
            let [depth, colour, info] = t.as_slice() else {
                bail!("--ros-images takes three topics DEPTH,COLOUR,INFO, not {images:?}");
            };
            c.camera = CameraConfig::Images {
                depth: (*depth).to_owned(),
                colour: (*colour).to_owned(),
                info: (*info).to_owned(),
            };
        }
        let robot_from_camera = extrinsic.robot_from_camera();
        if let Some(topic) = &self.ros_pose {
            c.pose = PoseConfig::PoseTopic {
                topic: topic.clone(),
                robot_from_camera,
            };
        } else if let Some(topic) = &self.ros_odometry {
            c.pose = PoseConfig::OdometryTopic {
                topic: topic.clone(),
                robot_from_camera,
            };
        }
        c.map_frame = self.ros_map_frame.clone();
        c.base_frame = self.ros_base_frame.clone();
        Ok(c)
    }
}

pub fn run(a: RunArgs) -> Result<()> {
    let model = Model::load(&a.model).context("loading the model")?;
    let mut config = AgentConfig::new(&a.robot_id);
    let mut relocalise = None;
    if a.sim_hard && a.source == "sim" {
        // The hard arena's objects touch: its perception settings (the file's override them).
        config.perception = SimConfig::hard(SimConfig::default().robots).perception();
    }
    if let Some(path) = &a.config {
        let file = robot_agent::node::AgentFile::load(path).map_err(anyhow::Error::msg)?;
        relocalise = file.relocalise.clone();
        file.apply(&mut config);
    }
    if let Some(path) = &a.floorplan {
        let walls = cartomatic_proto::floorplan::load_walls(path)
            .map_err(anyhow::Error::msg)
            .context("loading the floor plan")?;
        let settings = relocalise.unwrap_or_default();
        settings
            .validate()
            .context("checking the config's [relocalise] table")?;
        tracing::info!(
            walls = walls.len(),
            "correcting the localisation against the floor plan"
        );
        config.relocalise = Some((settings, walls));
    } else if relocalise.is_some() {
        tracing::warn!("the config's [relocalise] table does nothing without --floorplan");
    }
    if !(a.rate.is_finite() && a.rate > 0.0) {
        bail!(
            "--rate must be a positive number of frames per second, not {}",
            a.rate
        );
    }
    config.rate_hz = a.rate;
    config.max_frames = a.frames;
    config.record = a.record.clone();
    config.unpaced = a.unpaced;
    if a.follow_looks {
        config.look.get_or_insert_default();
    }
    let session = a.zenoh.open().context("opening the Zenoh session")?;
    // The `ros2` source's own session, when the robot's graph is reached elsewhere.
    let ros_session = if a.source == "ros2" && !a.ros.ros_connect.is_empty() {
        Some(
            ZenohArgs::endpoints(&[], &a.ros.ros_connect)
                .open()
                .context("opening the Zenoh session to the robot's ROS 2 graph")?,
        )
    } else {
        None
    };
    let join_ros2 = |a: &RunArgs, config: &AgentConfig| -> Result<robot_agent::ros2::Ros2Node> {
        let graph = cartomatic_ros::rmw::Graph::new(
            a.ros.ros_domain,
            &a.ros.ros_namespace,
            &a.ros.ros_node,
        )?;
        robot_agent::ros2::Ros2Node::join(
            ros_session.as_ref().unwrap_or(&session),
            graph,
            a.ros.frames(&config.extrinsic)?,
        )
        .map_err(anyhow::Error::msg)
        .context("joining the robot's ROS 2 graph")
    };
    let source = match a.source.as_str() {
        s if s.starts_with("pcd:") => Source::pcd_folder(std::path::Path::new(&s[4..]))
            .map_err(anyhow::Error::msg)
            .context("opening the pcd source")?,
        s if s.starts_with("mcap:") => Source::recording(std::path::Path::new(&s[5..]))
            .map_err(anyhow::Error::msg)
            .context("opening the recording")?,
        s if s.starts_with("rosbag:") => Source::rosbag(
            std::path::Path::new(&s[7..]),
            a.ros.frames(&config.extrinsic)?,
            !a.unpaced,
        )
        .map_err(anyhow::Error::msg)
        .context("opening the ROS 2 bag")?,
        "ros2" => Source::Ros2 {
            node: Box::new(join_ros2(&a, &config)?),
        },
        "sim" => {
            let mut cfg = if a.sim_hard {
                SimConfig::hard(SimConfig::default().robots)
            } else {
                SimConfig::default()
            };
            if let Some(n) = a.sim_robots {
                if n == 0 {
                    bail!("--sim-robots must be at least 1");
                }
                cfg.robots = n;
            }
            if let Some(n) = a.sim_objects {
                cfg.arena.objects = n;
            }
            let sim = Simulation::new(a.seed, &cfg);
            let robot = sim
                .robot_index(&a.robot_id)
                .with_context(|| format!("the sim source has robots r1 … r{}", sim.robots.len()))?;
            Source::Sim {
                sim: Box::new(sim),
                robot,
                start_s: a.start,
            }
        }
        other => {
            bail!("unknown source {other:?}: expected sim, pcd:DIR, mcap:FILE, rosbag:FILE or ros2")
        }
    };
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = stop.clone();
        std::thread::spawn(move || {
            // Ctrl-C stops the loop: the token is withdrawn and the recording finished.
            if let Ok(rt) = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                && rt.block_on(tokio::signal::ctrl_c()).is_ok()
            {
                stop.store(true, Ordering::Relaxed);
            }
        });
    }
    tracing::info!(robot = %a.robot_id, model = %model.model_id, rate = a.rate, "agent running");
    let stats = run_agent(&session, model, source, &config, stop)?;
    let _ = zenoh::Wait::wait(session.close());
    println!("{}", serde_json::to_string(&stats)?);
    Ok(())
}
