//! `fmu-pack`: libraries for several platforms, the bare `--library PATH` of linux64, and errors
//! that name what is wrong.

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

#[test]
fn bad_libraries_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.fmu");
    let run = fmu_pack(&[
        "pack",
        "--model",
        "estimator",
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
