//! `fmu-pack`: libraries for several platforms, the bare `--library PATH` of linux64, the
//! estimator's parameter file, and errors that name what is wrong.

use std::path::Path;
use std::process::{Command, Output};

fn fmu_pack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fmu-pack"))
        .args(args)
        .output()
        .unwrap()
}

fn entries(fmu: &Path) -> Vec<String> {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    (0..zip.len())
        .map(|i| zip.by_index(i).unwrap().name().to_owned())
        .collect()
}

#[test]
fn packs_each_platform_given_and_checks_the_archive() {
    let dir = tempfile::tempdir().unwrap();
    let (so, dll) = (dir.path().join("lib.so"), dir.path().join("lib.dll"));
    std::fs::write(&so, "so").unwrap();
    std::fs::write(&dll, "dll").unwrap();
    let both = dir.path().join("both.fmu");
    let run = fmu_pack(&[
        "pack",
        "--model",
        "plant",
        "--library",
        &format!("win64={}", dll.display()),
        "--library",
        &format!("linux64={}", so.display()),
        "--out",
        both.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(
        entries(&both),
        [
            "modelDescription.xml",
            "binaries/linux64/EmbPlant.so",
            "binaries/win64/EmbPlant.dll",
            "documentation/index.html"
        ]
    );
    let check = fmu_pack(&["check", "--model", "plant", both.to_str().unwrap()]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );

    // A bare path is the linux64 library.
    let bare = dir.path().join("bare.fmu");
    let run = fmu_pack(&[
        "pack",
        "--model",
        "plant",
        "--library",
        so.to_str().unwrap(),
        "--out",
        bare.to_str().unwrap(),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(entries(&bare)[1], "binaries/linux64/EmbPlant.so");

    // The estimator's check refuses the plant's archive, naming the entries.
    let check = fmu_pack(&["check", "--model", "estimator", bare.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&check.stderr);
    assert!(!check.status.success());
    assert!(
        stderr.starts_with(&format!(
            "fmu-pack: {}: no library entry binaries/<platform>/EmbForceEstimator.<ext>",
            bare.display()
        )),
        "{stderr}"
    );
}

fn entry(fmu: &Path, name: &str) -> String {
    use std::io::Read;
    let mut zip = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    let mut text = String::new();
    zip.by_name(name)
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    text
}

fn succeeded(run: &Output) {
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn the_estimator_packs_its_parameter_file_as_resources_and_start_values() {
    let dir = tempfile::tempdir().unwrap();
    let so = dir.path().join("lib.so");
    std::fs::write(&so, "so").unwrap();
    let params = dir.path().join("params.json");
    std::fs::write(
        &params,
        r#"{"process_noise": 2.1e-4, "contact_angle": 16.37}"#,
    )
    .unwrap();
    let library = format!("linux64={}", so.display());
    let out = dir.path().join("tuned.fmu");
    let pack = |params: &Path, out: &Path| {
        fmu_pack(&[
            "pack",
            "--model",
            "estimator",
            "--params",
            params.to_str().unwrap(),
            "--library",
            &library,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    succeeded(&pack(&params, &out));
    assert_eq!(
        entries(&out),
        [
            "modelDescription.xml",
            "binaries/linux64/EmbForceEstimator.so",
            "resources/parameters.json",
            "documentation/index.html"
        ]
    );
    let json = entry(&out, "resources/parameters.json");
    assert!(json.starts_with("{\n  \"stiffness_a3\": 1.27,\n"), "{json}");
    assert!(json.contains("\n  \"contact_angle\": 16.37,\n"), "{json}");
    assert!(json.contains("\n  \"process_noise\": 0.00021,\n"), "{json}");
    let xml = entry(&out, "modelDescription.xml");
    assert!(xml.contains("name=\"process_noise\""), "{xml}");
    assert!(xml.contains("<Real unit=\"N2\" start=\"0.00021\""), "{xml}");
    assert!(
        xml.contains("<Real unit=\"rad\" start=\"16.37\" min=\"-1000.0\" max=\"1000.0\"/>"),
        "{xml}"
    );
    succeeded(&fmu_pack(&[
        "check",
        "--model",
        "estimator",
        out.to_str().unwrap(),
    ]));

    // A parameter file that is refused writes nothing, and the message names it.
    std::fs::write(&params, r#"{"process_noise": -1}"#).unwrap();
    let bad = dir.path().join("bad.fmu");
    let run = pack(&params, &bad);
    assert!(!run.status.success());
    assert_eq!(
        String::from_utf8_lossy(&run.stderr),
        format!(
            "fmu-pack: {}: process_noise = -1 must be >= 0\n",
            params.display()
        )
    );
    assert!(!bad.exists());

    // The estimator needs --params, the plant takes none.
    let run = fmu_pack(&[
        "pack",
        "--model",
        "estimator",
        "--library",
        &library,
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&run.stderr)
        .starts_with("fmu-pack: --model estimator needs --params FILE"));
    let run = fmu_pack(&[
        "pack",
        "--model",
        "plant",
        "--params",
        params.to_str().unwrap(),
        "--library",
        &library,
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&run.stderr).contains("the plant FMU has no parameter file"));
    assert!(!bad.exists());
}

#[test]
fn without_library_the_last_build_is_packaged() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.json");
    std::fs::write(&params, "{}").unwrap();
    let out = dir.path().join("x.fmu");
    let run = fmu_pack(&[
        "pack",
        "--model",
        "estimator",
        "--params",
        params.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    if run.status.success() {
        // Built: each platform found is named, and packaged.
        assert!(
            stderr.starts_with("fmu-pack: linux64: ") || stderr.starts_with("fmu-pack: win64: "),
            "{stderr}"
        );
        succeeded(&fmu_pack(&[
            "check",
            "--model",
            "estimator",
            out.to_str().unwrap(),
        ]));
    } else {
        assert!(
            stderr.starts_with("fmu-pack: no library of EmbForceEstimator built (looked for "),
            "{stderr}"
        );
        assert!(!out.exists());
    }
}

#[test]
fn bad_libraries_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.fmu");
    let params = dir.path().join("params.json");
    std::fs::write(&params, "{}").unwrap();
    let run = fmu_pack(&[
        "pack",
        "--model",
        "estimator",
        "--params",
        params.to_str().unwrap(),
        "--library",
        "linux32=lib.so",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains("unknown platform 'linux32' (known: linux64, win64)"),
        "{stderr}"
    );
    let missing = dir.path().join("missing.so");
    let run = fmu_pack(&[
        "pack",
        "--model",
        "estimator",
        "--params",
        params.to_str().unwrap(),
        "--library",
        &format!("linux64={}", missing.display()),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.starts_with(&format!("fmu-pack: {}: ", missing.display())),
        "{stderr}"
    );
    assert!(!out.exists());
}
