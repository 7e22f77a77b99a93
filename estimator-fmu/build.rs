//! Bakes a parameter file into the estimator's start values: with `EMB_FORCE_PARAMS` naming a
//! JSON file of `EstimatorParams` (as the calibration tool writes it), every number in it
//! overrides the documented default of the same field.

use std::{env, fs, path::PathBuf};

use serde_json::Value;

fn assignments(path: &str, value: &Value, out: &mut String) {
    match value {
        Value::Object(fields) => fields
            .iter()
            .for_each(|(k, v)| assignments(&format!("{path}.{k}"), v, out)),
        Value::Number(n) => {
            let x = n.as_f64().expect("a JSON number is an f64");
            out.push_str(&format!("    p{path} = {x:?};\n"));
        }
        other => panic!("EMB_FORCE_PARAMS: field p{path} is {other}, not a number"),
    }
}

fn main() {
    println!("cargo:rerun-if-env-changed=EMB_FORCE_PARAMS");
    let mut code =
        String::from("{\n    #[allow(unused_mut)]\n    let mut p = EstimatorParams::DOCUMENTED;\n");
    if let Ok(file) = env::var("EMB_FORCE_PARAMS") {
        println!("cargo:rerun-if-changed={file}");
        let text =
            fs::read_to_string(&file).unwrap_or_else(|e| panic!("EMB_FORCE_PARAMS={file}: {e}"));
        let json: Value =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("EMB_FORCE_PARAMS={file}: {e}"));
        assignments("", &json, &mut code);
    }
    code.push_str("    p\n}\n");
    let out =
        PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("baked_params.rs");
    fs::write(out, code).expect("OUT_DIR is writable");
}
