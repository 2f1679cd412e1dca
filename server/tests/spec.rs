//! The committed OpenAPI document is the one the code generates.
//! Regenerate: `KROK_UPDATE_OPENAPI=1 cargo test -p krok-server --test spec`
//! (or `cargo run -p krok -- serve --print-openapi > openapi/openapi.json`).

use std::path::Path;

#[test]
fn committed_spec_matches_the_code() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../openapi/openapi.json");
    let generated = krok_server::openapi().to_pretty_json().expect("spec renders") + "\n";
    if std::env::var_os("KROK_UPDATE_OPENAPI").is_some() {
        std::fs::write(&path, &generated).expect("write openapi.json");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(committed == generated, "openapi/openapi.json is stale; run `KROK_UPDATE_OPENAPI=1 cargo test -p krok-server --test spec`");
}

#[test]
fn every_operation_declares_its_errors_as_problem_json() {
    let spec: serde_json::Value = serde_json::from_str(&krok_server::openapi().to_json().unwrap()).unwrap();
    assert!(spec["openapi"].as_str().unwrap().starts_with("3.1"));
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            for (status, resp) in op["responses"].as_object().unwrap() {
                if status.starts_with('4') || status.starts_with('5') {
                    assert!(resp["content"].get("application/problem+json").is_some(), "{method} {path} {status}");
                }
            }
            if op.get("security").is_some() {
                assert!(op["responses"].get("401").is_some(), "{method} {path} has no 401");
            }
        }
    }
}
