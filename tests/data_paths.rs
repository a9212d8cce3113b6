//! Locating the data (flag > config > PHYSIONET_DIR) and the fetch script's offline parts.
//! One test touches the environment variable, so nothing here races on it.

use odegrud::data::DataPaths;
use std::path::Path;
use std::process::Command;

fn make_dir(root: &Path, name: &str, tgz: bool) -> std::path::PathBuf {
    let d = root.join(name);
    std::fs::create_dir_all(&d).unwrap();
    if tgz {
        std::fs::write(d.join("set-a.tar.gz"), b"x").unwrap();
    } else {
        std::fs::create_dir_all(d.join("set-a")).unwrap();
    }
    std::fs::write(d.join("Outcomes-a.txt"), b"x").unwrap();
    d
}

#[test]
fn precedence_flags_config_env_and_errors() {
    let root = tempfile::tempdir().unwrap();
    let flag = make_dir(root.path(), "flag", true);
    let conf = make_dir(root.path(), "conf", false);
    let env = make_dir(root.path(), "env", true);
    std::env::set_var("PHYSIONET_DIR", &env);

    let p = DataPaths::resolve(Some(&flag), None, None, Some(&conf), "a").unwrap();
    assert_eq!(p, DataPaths { records: flag.join("set-a.tar.gz"), outcomes: flag.join("Outcomes-a.txt") });
    let p = DataPaths::resolve(None, None, None, Some(&conf), "a").unwrap();
    assert_eq!(p, DataPaths { records: conf.join("set-a"), outcomes: conf.join("Outcomes-a.txt") });
    let p = DataPaths::resolve(None, None, None, None, "a").unwrap();
    assert_eq!(p.records, env.join("set-a.tar.gz"));
    // Explicit files beat every folder; one explicit file, the other from the folder.
    let r = conf.join("set-a");
    let p = DataPaths::resolve(Some(&flag), Some(&r), None, None, "a").unwrap();
    assert_eq!(p, DataPaths { records: r.clone(), outcomes: flag.join("Outcomes-a.txt") });
    let o = env.join("Outcomes-a.txt");
    let p = DataPaths::resolve(None, Some(&r), Some(&o), Some(&flag), "a").unwrap();
    assert_eq!(p, DataPaths { records: r, outcomes: o });

    // Another set in the same folder: missing -> says where it looked.
    let e = DataPaths::resolve(None, None, None, None, "b").unwrap_err().to_string();
    assert!(e.contains("set-b.tar.gz") && e.contains("set-b") && e.contains("PHYSIONET_DIR"), "{e}");
    assert!(e.contains("fetch_physionet.sh"), "{e}");
    let missing = root.path().join("nowhere");
    let e = DataPaths::resolve(Some(&missing), None, None, None, "a").unwrap_err().to_string();
    assert!(e.contains("nowhere") && e.contains("--data-dir") && e.contains("fetch_physionet.sh"), "{e}");
    let e = DataPaths::resolve(None, None, None, Some(&missing), "a").unwrap_err().to_string();
    assert!(e.contains("nowhere") && e.contains("config"), "{e}");
    std::fs::remove_file(flag.join("Outcomes-a.txt")).unwrap();
    let e = DataPaths::resolve(Some(&flag), None, None, None, "a").unwrap_err().to_string();
    assert!(e.contains("Outcomes-a.txt") && e.contains("fetch_physionet.sh"), "{e}");

    std::env::remove_var("PHYSIONET_DIR");
    let e = DataPaths::resolve(None, None, None, None, "a").unwrap_err().to_string();
    assert!(e.contains("PHYSIONET_DIR") && e.contains("--data-dir") && e.contains("fetch_physionet.sh"), "{e}");
    std::env::set_var("PHYSIONET_DIR", &missing);
    let e = DataPaths::resolve(None, None, None, None, "a").unwrap_err().to_string();
    assert!(e.contains("nowhere") && e.contains("PHYSIONET_DIR"), "{e}");
    std::env::remove_var("PHYSIONET_DIR");
}

fn script() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/fetch_physionet.sh")
}

#[test]
fn fetch_script_parses_and_verifies_a_local_folder() {
    let st = Command::new("bash").arg("-n").arg(script()).status().unwrap();
    assert!(st.success());
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("set-a.tar.gz"), b"fake archive").unwrap();
    std::fs::write(dir.path().join("Outcomes-a.txt"), b"RecordID\n").unwrap();
    let sum = |p: &str| {
        use sha2::Digest;
        let b = std::fs::read(dir.path().join(p)).unwrap();
        sha2::Sha256::digest(&b).iter().map(|x| format!("{x:02x}")).collect::<String>()
    };
    let sums = format!("{}  set-a.tar.gz\n{}  Outcomes-a.txt\n{}  set-a/132539.txt\n", sum("set-a.tar.gz"), sum("Outcomes-a.txt"), "0".repeat(64));
    std::fs::write(dir.path().join("SHA256SUMS.txt"), sums).unwrap();
    let run = |args: &[&str]| Command::new("bash").arg(script()).args(args).output().unwrap();
    let d = dir.path().to_str().unwrap();
    let ok = run(&["--verify", d]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    // A tampered file fails and says which.
    std::fs::write(dir.path().join("Outcomes-a.txt"), b"RecordID,x\n").unwrap();
    let bad = run(&["--verify", d]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("BAD") && err.contains("Outcomes-a.txt"), "{err}");
    // A set that is not there.
    let miss = run(&["--verify", d, "b"]);
    assert!(!miss.status.success());
    assert!(String::from_utf8_lossy(&miss.stderr).contains("MISSING  set-b.tar.gz"));
    // No network: a clear failure, not a hang or a half-written file.
    let out = dir.path().join("dl");
    let o = Command::new("bash")
        .arg(script())
        .arg(&out)
        .env("PHYSIONET_BASE_URL", "http://127.0.0.1:9")
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("could not download"));
    assert!(!out.join("SHA256SUMS.txt").exists() && !out.join("SHA256SUMS.txt.part").exists());
}
