//! Classes come from the model (issue #15): a model trained on objects that are not the
//! thesis's (a mug, a kettle, a teapot) is given to a real `server` process with `--model`;
//! observations classified by that model go in over Zenoh, and the HTTP API, the metrics and
//! the MCAP log speak of mugs, kettles and teapots. A thesis class is now an unknown class.

use crate::common;
use cartomatic_classify::model::{ClassifierSpec, Model};
use cartomatic_classify::{Dataset, FeatureSets};
use cartomatic_proto::{Candidate, FusedObject, ObjectStatus, Observation, keys};
use cartomatic_server::log::{self, Channel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use zenoh::Wait;

const CLASSES: [&str; 3] = ["mug", "kettle", "teapot"];

/// A feature vector of class `c`: the class's centre in every one of 12 dimensions, plus noise.
fn sample(c: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..12)
        .map(|d| (c as f64) * 2.0 + (d % 3) as f64 * 0.1 + rng.gen_range(-0.3..0.3))
        .collect()
}

/// A split-and-merge RBF model of the three kitchen classes, calibrated by cross-validation.
fn kitchen_model() -> Model {
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let (mut rows, mut y) = (Vec::new(), Vec::new());
    for c in 0..CLASSES.len() {
        for _ in 0..40 {
            rows.push(sample(c, &mut rng));
            y.push(c);
        }
    }
    let names: Vec<String> = (0..12).map(|d| format!("f{d}")).collect();
    let classes = CLASSES.iter().map(|c| c.to_string()).collect();
    let data = Dataset::from_rows(classes, names, &rows, y).unwrap();
    let spec = ClassifierSpec::parse("rbf-split-merge", &[]).unwrap();
    Model::train(&data, &spec, &FeatureSets::default_for(12), 5, 1, |_, _| {}).unwrap()
}

/// What an agent with `model` publishes for an object of class `c` at `position`.
fn observation(
    model: &Model,
    robot: &str,
    frame: u64,
    c: usize,
    position: [f64; 3],
    rng: &mut ChaCha8Rng,
) -> Observation {
    let mut o: Observation =
        serde_json::from_str(include_str!("../../../data/observation.json")).unwrap();
    let x = sample(c, rng);
    let p = model.predict(&x).unwrap();
    o.candidates = model
        .classes
        .iter()
        .zip(p.scores.iter().zip(&p.members))
        .map(|(class, (&score, &member))| Candidate {
            class: class.clone(),
            score,
            member,
        })
        .collect();
    o.candidates
        .sort_by(|a, b| b.score.total_cmp(&a.score).then(a.class.cmp(&b.class)));
    o.robot_id = robot.to_owned();
    o.session = 1;
    o.frame_seq = frame;
    o.object_index = c as u32;
    o.position = position;
    o.features = x;
    o.model_id = model.model_id.clone();
    o.classifier = "rbf-split-merge".into();
    o
}

#[test]
fn a_model_of_other_classes_goes_through_the_server_to_the_api_and_the_log() {
    let dir = std::env::temp_dir().join(format!("cartomatic-classes-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let model = kitchen_model();
    let model_file = dir.join("kitchen.json");
    model.save(&model_file).unwrap();

    let (zp, hp) = (common::free_port(), common::free_port());
    let logs = dir.join("logs");
    let mut server = common::spawn_server(
        zp,
        hp,
        &logs,
        &["--model".as_ref(), model_file.as_os_str()],
        &[],
    );
    let base = format!("http://127.0.0.1:{hp}");

    // The class list is the model's, with a colour each.
    let (status, body) = common::http_get(&format!("{base}/api/v1/classes"));
    assert_eq!(status, 200, "{body}");
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    let names: Vec<&str> = v["classes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, CLASSES);
    assert!(v["classes"][0]["colour"].as_str().unwrap().starts_with('#'));

    // Two robots see the three objects four times each.
    let session = common::session_connected_to(zp);
    let mut rng = ChaCha8Rng::seed_from_u64(16);
    let places = [[1.0, 1.0, 0.2], [3.0, 1.0, 0.2], [5.0, 1.0, 0.2]];
    let mut sent = 0;
    for robot in ["r1", "r2"] {
        let key = keys::observations(robot).unwrap();
        for frame in 0..4 {
            for (c, &at) in places.iter().enumerate() {
                let o = observation(&model, robot, frame, c, at, &mut rng);
                session
                    .put(&key, serde_json::to_vec(&o).unwrap())
                    .wait()
                    .unwrap();
                sent += 1;
            }
        }
    }
    // A thesis class is no class of this server.
    let mut fan = observation(&model, "r1", 9, 0, [7.0, 1.0, 0.2], &mut rng);
    fan.candidates[0].class = "fan".into();
    session
        .put(
            keys::observations("r1").unwrap(),
            serde_json::to_vec(&fan).unwrap(),
        )
        .wait()
        .unwrap();

    let start = Instant::now();
    while common::fused_count(&base) != Some(sent) {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "fused {:?} of {sent}",
            common::fused_count(&base)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let (_, body) = common::http_get(&format!("{base}/api/v1/objects"));
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    let mut objects: Vec<FusedObject> = serde_json::from_value(v["objects"].clone()).unwrap();
    objects.sort_by(|a, b| a.position[0].total_cmp(&b.position[0]));
    assert_eq!(objects.len(), 3, "{body}");
    for (o, class) in objects.iter().zip(CLASSES) {
        assert_eq!(o.status, ObjectStatus::Resolved, "{o:?}");
        assert_eq!(o.class.as_deref(), Some(class));
        assert_eq!(o.candidates.len(), 3);
        assert_eq!(o.candidates[0].class, class);
    }
    let (status, body) = common::http_get(&format!("{base}/api/v1/objects?class=kettle"));
    assert_eq!(status, 200);
    assert!(body.contains("\"kettle\""), "{body}");
    let v: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(v["objects"].as_array().unwrap().len(), 1);
    let (status, body) = common::http_get(&format!("{base}/api/v1/objects?class=fan"));
    assert_eq!(status, 400);
    assert!(body.contains("mug, kettle, teapot"), "{body}");
    let (_, metrics) = common::http_get(&format!("{base}/metrics"));
    assert!(
        metrics.contains("cartomatic_messages_rejected_total{reason=\"unknown_class\"} 1"),
        "{metrics}"
    );
    let (_, report) = common::http_get(&format!("{base}/api/v1/report?format=csv"));
    assert!(report.contains("teapot"), "{report}");
    common::stop_gracefully(&mut server);

    // The log: the objects with their classes, the scene in the classes' colours.
    let mut classes_logged = BTreeMap::new();
    let mut colours = BTreeMap::new();
    log::read_dir(&logs, |rec| match rec.channel {
        Channel::Objects => {
            let o: FusedObject = serde_json::from_slice(&rec.data).unwrap();
            if let Some(c) = o.class {
                *classes_logged.entry(c).or_insert(0) += 1;
            }
        }
        Channel::Scene => {
            use prost::Message;
            let v = foxglove::messages::SceneUpdate::decode(&*rec.data).unwrap();
            for e in &v.entities {
                let label = e.texts[0].text.clone();
                let c = e.cubes[0].color.unwrap();
                colours.insert(
                    label.split(' ').next().unwrap_or("").to_owned(),
                    [Some(c.r), Some(c.g), Some(c.b)],
                );
            }
        }
        _ => {}
    })
    .unwrap();
    for class in CLASSES {
        assert!(classes_logged.contains_key(class), "{classes_logged:?}");
    }
    for (k, class) in CLASSES.iter().enumerate() {
        let want = cartomatic_proto::classes::colour(class, k).map(Some);
        assert_eq!(colours.get(*class), Some(&want), "{colours:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
