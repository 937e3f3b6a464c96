//! Class names. The classes are the model's: whatever a model file lists (or the server's
//! `[classes]` table) is what the agent publishes and the server accepts, up to
//! [`MAX_CLASSES`] names of [`MAX_CLASS_NAME`] bytes. [`THESIS_CLASSES`] are the simulator's
//! objects and the default list. [`colour`] is the one palette of every view (the MCAP scene,
//! the map page, the reports).

/// The ten classes of the thesis (Table 5.1), as spelled on the wire: the simulator's objects,
/// and the class list when nothing else gives one.
pub const THESIS_CLASSES: [&str; 10] = [
    "black_chair",
    "wheeled_chair",
    "yellow_chair",
    "white_box",
    "blue_box",
    "orange_cylinder",
    "green_cylinder",
    "fan",
    "red_ball",
    "plant",
];

/// Most classes a model (or the server's class list) may have. Each fused object keeps a
/// posterior over every class, and the fusion's likelihood tables are `classes²`: 64 keeps a
/// table of one model under 100 KiB and leaves room for any competition's object list.
pub const MAX_CLASSES: usize = 64;

/// Longest class name (bytes), as on the wire.
pub const MAX_CLASS_NAME: usize = 64;

/// Checks a class list: 1 to [`MAX_CLASSES`] distinct names, each 1 to [`MAX_CLASS_NAME`]
/// bytes of `[a-z0-9_-]` (so that it is a metric label, a file name and a JSON string without
/// escapes).
pub fn check_classes<S: AsRef<str>>(classes: &[S]) -> Result<(), String> {
    if classes.is_empty() {
        return Err("no classes".into());
    }
    if classes.len() > MAX_CLASSES {
        return Err(format!(
            "{} classes; at most {MAX_CLASSES} are supported",
            classes.len()
        ));
    }
    for (i, c) in classes.iter().enumerate() {
        let c = c.as_ref();
        let ok = !c.is_empty()
            && c.len() <= MAX_CLASS_NAME
            && c.bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_' || b == b'-');
        if !ok {
            return Err(format!(
                "class name {c:?} is not 1-{MAX_CLASS_NAME} characters of [a-z0-9_-]"
            ));
        }
        if classes[..i].iter().any(|d| d.as_ref() == c) {
            return Err(format!("class {c:?} is listed twice"));
        }
    }
    Ok(())
}

/// The colours of [`THESIS_CLASSES`] (rgb, 0..1), chosen to be told apart on a dark
/// background (black would not show: the black chair is purple).
const THESIS_RGB: [[f64; 3]; 10] = [
    [0.690, 0.478, 0.631], // black_chair: purple
    [0.612, 0.459, 0.373], // wheeled_chair: brown
    [0.929, 0.788, 0.282], // yellow_chair: yellow
    [0.960, 0.960, 0.940], // white_box: white
    [0.306, 0.475, 0.655], // blue_box: blue
    [0.949, 0.557, 0.169], // orange_cylinder: orange
    [0.349, 0.631, 0.310], // green_cylinder: green
    [0.463, 0.718, 0.698], // fan: teal
    [0.882, 0.341, 0.349], // red_ball: red
    [1.000, 0.616, 0.655], // plant: pink
];

/// Display colour (rgb, 0..1) of class `name`, the `index`-th of its list: a thesis class keeps
/// its own colour in any list; another class gets a hue by the golden angle from its index
/// (well spread for any number of classes), at the saturation and value of the thesis
/// palette's bright colours.
pub fn colour(name: &str, index: usize) -> [f64; 3] {
    if let Some(k) = THESIS_CLASSES.iter().position(|c| *c == name) {
        return THESIS_RGB[k];
    }
    let hue = (index as f64 * 137.507_764).rem_euclid(360.0);
    hsv_to_rgb(hue, 0.55, 0.9)
}

/// HSV (hue in degrees, saturation and value in 0..1) to RGB (0..1).
fn hsv_to_rgb(h: f64, s: f64, v: f64) -> [f64; 3] {
    let c = v * s;
    let x = c * (1.0 - ((h / 60.0).rem_euclid(2.0) - 1.0).abs());
    let m = v - c;
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    [r + m, g + m, b + m]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_thesis_classes_fit_the_rules() {
        assert!(check_classes(&THESIS_CLASSES).is_ok());
    }

    #[test]
    fn colours_are_distinct_for_a_long_list() {
        let names: Vec<String> = (0..MAX_CLASSES).map(|i| format!("thing{i}")).collect();
        let colours: Vec<[f64; 3]> = names
            .iter()
            .enumerate()
            .map(|(i, n)| colour(n, i))
            .collect();
        for (i, a) in colours.iter().enumerate() {
            assert!(a.iter().all(|v| (0.0..=1.0).contains(v)), "{a:?}");
            for b in &colours[..i] {
                let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum();
                assert!(d > 1e-3, "{a:?} and {b:?}");
            }
        }
        assert_eq!(colour("fan", 40), THESIS_RGB[7]);
    }
}
