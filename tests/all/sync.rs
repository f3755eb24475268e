//! `rgs sync` against a real S3-compatible server on 127.0.0.1 (moto's server, from the
//! project's Python tools): a survey made by `rgs run` goes up with its profile, model and
//! plugin; a sync killed mid-upload (kill -9, under a bandwidth cap) and run again leaves
//! every object once with its checksum equal to the local file's, and the second run sends
//! only what the first did not; an object altered remotely is found by `--verify`; and
//! `--prune-verified` deletes exactly what was verified, keeping an open survey's log.

use crate::common::fixtures::recorded_survey;
use crate::common::skip::skip;
use crate::common::{python, repo_root, rgs};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BUCKET: &str = "reef-surveys";

/// moto's S3 server on a free port, stopped when dropped.
struct Moto {
    child: Child,
    endpoint: String,
}

impl Drop for Moto {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_moto() -> Option<Moto> {
    let has = Command::new(python())
        .args(["-c", "import moto.server, boto3"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        skip("moto[server] is not in the project's Python (cargo xtask setup installs it)");
        return None;
    }
    let port = TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let child = Command::new(python())
        .args([
            "-m",
            "moto.server",
            "-H",
            "127.0.0.1",
            "-p",
            &port.to_string(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("moto starts");
    let moto = Moto {
        child,
        endpoint: format!("http://127.0.0.1:{port}"),
    };
    let t = Instant::now();
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t.elapsed() < Duration::from_secs(60), "moto never listened");
        std::thread::sleep(Duration::from_millis(100));
    }
    Some(moto)
}

/// Credentials and endpoint for moto, from the environment as an operator gives them.
fn s3_env(cmd: &mut Command, moto: &Moto) {
    cmd.env("AWS_ACCESS_KEY_ID", "testing")
        .env("AWS_SECRET_ACCESS_KEY", "testing")
        .env("AWS_REGION", "us-east-1")
        .env("AWS_ENDPOINT_URL", &moto.endpoint)
        .env_remove("AWS_PROFILE");
}

/// boto3 against moto: `script` with `s3` (a client) and `B` (the bucket) defined.
fn boto(moto: &Moto, script: &str, args: &[&str]) -> String {
    let full = format!(
        "import sys, json, hashlib, boto3\ns3 = boto3.client('s3', endpoint_url='{}', region_name='us-east-1', aws_access_key_id='testing', aws_secret_access_key='testing')\nB = '{BUCKET}'\n{script}",
        moto.endpoint
    );
    let out = Command::new(python())
        .arg("-c")
        .arg(full)
        .args(args)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "boto3: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn sync(moto: &Moto, args: &[&str]) -> Output {
    let mut cmd = rgs();
    cmd.arg("sync").args(args).current_dir(repo_root());
    s3_env(&mut cmd, moto);
    cmd.output().expect("rgs sync runs")
}

fn json_line(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("{e}: {text}\n{}", String::from_utf8_lossy(&out.stderr)))
}

/// Every object of the bucket: key -> sha256.
fn remote(moto: &Moto) -> std::collections::BTreeMap<String, String> {
    let text = boto(
        moto,
        "out = {}\nfor page in s3.get_paginator('list_objects_v2').paginate(Bucket=B):\n    for o in page.get('Contents', []):\n        body = s3.get_object(Bucket=B, Key=o['Key'])['Body'].read()\n        out[o['Key']] = hashlib.sha256(body).hexdigest()\nprint(json.dumps(out))",
        &[],
    );
    serde_json::from_str(&text).expect("listing")
}

fn local_sha(path: &Path) -> String {
    crate::common::fixtures::sha256(path)
}

#[test]
fn a_survey_goes_up_once_verified_resumes_after_a_kill_and_prunes_what_was_verified() {
    let Some(moto) = start_moto() else { return };
    boto(&moto, "s3.create_bucket(Bucket=B)", &[]);
    let tmp = tempfile::tempdir().expect("tempdir");
    let (_, profile, survey) = recorded_survey(tmp.path(), "survey-0612", 6);
    let to = format!("s3://{BUCKET}/surveys");
    let survey_arg = survey.display().to_string();
    let profile_arg = profile.display().to_string();

    // 1. Killed mid-upload: 40 KB/s leaves it seconds to go when the kill comes.
    let mut cmd = rgs();
    cmd.args(["sync", &survey_arg, "--to", &to, "--profile", &profile_arg])
        .args(["--max-rate", "40KB", "--progress", "never"])
        .current_dir(repo_root())
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    s3_env(&mut cmd, &moto);
    let mut child = cmd.spawn().expect("rgs sync");
    std::thread::sleep(Duration::from_millis(1500));
    child.kill().expect("kill -9");
    child.wait().expect("reaped");
    let before = remote(&moto);
    assert!(
        !before.keys().any(|k| k.ends_with("manifest.json")),
        "no manifest before the survey is all there: {before:?}"
    );

    // 2. Run again: what the first run finished is not sent again.
    let out = sync(
        &moto,
        &[
            &survey_arg,
            "--to",
            &to,
            "--profile",
            &profile_arg,
            "--progress",
            "always",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{stderr}");
    let r = json_line(&out);
    let (files, sent, skipped) = (
        r["files"].as_u64().expect("files"),
        r["sent"].as_u64().expect("sent"),
        r["skipped"].as_u64().expect("skipped"),
    );
    eprintln!("rgs sync after the kill: {files} files, {sent} sent, {skipped} skipped");
    assert_eq!(sent + skipped, files);
    let survey_objects = before
        .keys()
        .filter(|k| k.starts_with("surveys/survey-0612/"))
        .count() as u64;
    assert_eq!(
        skipped, survey_objects,
        "the first run's objects are not sent again"
    );
    assert!(sent > 0, "the kill came mid-upload");
    assert!(
        stderr.contains("bytes/s"),
        "progress with bytes/s: {stderr}"
    );

    // Every object once, each equal to its local file; the assets by their hash.
    let objects = remote(&moto);
    let manifest: serde_json::Value = serde_json::from_str(&boto(
        &moto,
        "print(s3.get_object(Bucket=B, Key='surveys/survey-0612/manifest.json')['Body'].read().decode())",
        &[],
    ))
    .expect("manifest");
    let entries = manifest["files"].as_array().expect("files");
    assert_eq!(entries.len() as u64, files);
    assert!(entries.iter().any(|e| e["path"] == "decisions.jsonl"));
    assert!(entries.iter().any(|e| {
        e["path"]
            .as_str()
            .is_some_and(|p| p.starts_with("overlays/"))
    }));
    for e in entries {
        let path = e["path"].as_str().expect("path");
        let key = format!("surveys/survey-0612/{path}");
        let local = local_sha(&survey.join(path));
        assert_eq!(objects.get(&key), Some(&local), "{key}");
        assert_eq!(e["sha256"].as_str(), Some(local.as_str()));
    }
    let assets = manifest["assets"].as_array().expect("assets");
    let roles: Vec<&str> = assets.iter().filter_map(|a| a["role"].as_str()).collect();
    assert_eq!(roles, ["profile", "model", "plugin:primary"]);
    for a in assets {
        let sha = a["sha256"].as_str().expect("sha");
        assert_eq!(
            objects
                .get(&format!("surveys/blobs/sha256/{sha}"))
                .map(String::as_str),
            Some(sha)
        );
    }
    assert_eq!(
        objects.len(),
        entries.len() + assets.len() + 1,
        "nothing but the survey, its assets and the manifest: {:?}",
        objects.keys()
    );

    // 3. A third run sends nothing; --verify passes.
    let out = sync(&moto, &[&survey_arg, "--to", &to, "--verify"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // The synced log is read straight from its URI, and decides as the local one.
    let mut cmd = rgs();
    cmd.args([
        "replay",
        "--check",
        "--json",
        "--progress",
        "never",
        "--profile",
        &profile_arg,
    ])
    .arg(format!("{to}/survey-0612/decisions.jsonl"))
    .env("RGS_SYNC_CACHE", tmp.path().join("cache"))
    .current_dir(repo_root());
    s3_env(&mut cmd, &moto);
    let out = cmd.output().expect("rgs replay");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rep: serde_json::Value = serde_json::from_slice(&out.stdout).expect("replay JSON");
    assert_eq!(rep["records"], 6, "{rep}");

    // 4. An object altered remotely is found.
    let altered = entries
        .iter()
        .filter_map(|e| e["path"].as_str())
        .find(|p| p.starts_with("overlays/"))
        .expect("an overlay")
        .to_string();
    boto(
        &moto,
        "s3.put_object(Bucket=B, Key=sys.argv[1], Body=b'not the overlay')",
        &[&format!("surveys/survey-0612/{altered}")],
    );
    let out = sync(&moto, &[&survey_arg, "--to", &to, "--no-send", "--verify"]);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&altered),
        "the altered object is named: {stderr}"
    );

    // 5. Prune with the survey looking open (its end marker gone, as a resumed run's):
    // every verified file goes, the altered one and the log stay.
    std::fs::remove_file(survey.join("decisions.jsonl.end")).expect("end marker");
    let out = sync(
        &moto,
        &[&survey_arg, "--to", &to, "--no-send", "--prune-verified"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(
        out.status.code(),
        Some(1),
        "a mismatch is still a failure: {stderr}"
    );
    let p = json_line(&out);
    let deleted: std::collections::BTreeSet<String> = p["deleted"]
        .as_array()
        .expect("deleted")
        .iter()
        .filter_map(|d| d.as_str().map(str::to_string))
        .collect();
    let expected: std::collections::BTreeSet<String> = entries
        .iter()
        .filter_map(|e| e["path"].as_str())
        .filter(|p| *p != altered && !p.starts_with("decisions.jsonl"))
        .map(str::to_string)
        .collect();
    assert_eq!(deleted, expected);
    assert_eq!(p["kept_open_log"], true);
    assert!(
        survey.join("decisions.jsonl").is_file(),
        "an open survey's log stays"
    );
    assert!(survey.join(&altered).is_file(), "what did not verify stays");
    for d in &deleted {
        assert!(!survey.join(d).exists(), "{d} deleted");
    }
}
