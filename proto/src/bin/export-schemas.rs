//! Writes the JSON Schemas of the wire types to `proto/schemas/*.json` (or the folder given).
//!
//!     cargo run -p cartomatic-proto --bin export-schemas [-- DIR]

use std::path::PathBuf;

fn main() -> std::process::ExitCode {
    let dir = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/schemas")));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("export-schemas: cannot create {}: {e}", dir.display());
        return std::process::ExitCode::FAILURE;
    }
    for (name, schema) in cartomatic_proto::schemas() {
        let path = dir.join(format!("{name}.json"));
        let text = match serde_json::to_string_pretty(&schema) {
            Ok(t) => t + "\n",
            Err(e) => {
                eprintln!("export-schemas: {name}: {e}");
                return std::process::ExitCode::FAILURE;
            }
        };
        if let Err(e) = std::fs::write(&path, text) {
            eprintln!("export-schemas: cannot write {}: {e}", path.display());
            return std::process::ExitCode::FAILURE;
        }
        println!("{}", path.display());
    }
    std::process::ExitCode::SUCCESS
}
