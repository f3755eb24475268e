//! `rgs eval` reproduces the figures of the committed model cards from the held-out split
//! (the real Moorea photos, skipped with a message when ../shared/data is absent).

mod common;

use common::{moorea_images, repo_root, rgs};

fn card_macro_f1(model: &str) -> f64 {
    let p = repo_root().join("models").join(format!("{model}.json"));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).expect("model card JSON")).expect("JSON");
    v["results"]["fp32"]["test"]["moorea-cell"]["macro_f1"]
        .as_f64()
        .expect("the card's held-out grid-cell macro F1")
}

/// `rgs eval ARGS... --format json REST...` from the repository root; must succeed.
fn eval_json(args: &[&str], rest: &[&std::ffi::OsStr]) -> serde_json::Value {
    let out = rgs()
        .current_dir(repo_root())
        .args(["--log-level", "error", "eval"])
        .args(args)
        .args(["--format", "json"])
        .args(rest)
        .output()
        .expect("rgs eval");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn eval_patches_reproduces_the_model_cards() {
    let Some(images) = moorea_images() else {
        return;
    };
    for (model, profile) in [
        ("mnv3s-human-patch", "profiles/patch-threshold.yaml"),
        (
            "effnet-lite0-human-patch",
            "profiles/spatial-aggregation.yaml",
        ),
    ] {
        let csv = repo_root()
            .join("models")
            .join(format!("{model}.test-split.csv"));
        let v = eval_json(
            &["patches", "--profile", profile],
            &[csv.as_os_str(), "--images".as_ref(), images.as_os_str()],
        );
        let got = v["metrics"]["macro_f1"].as_f64().expect("macro_f1");
        let card = card_macro_f1(model);
        println!(
            "{model}: rgs eval macro F1 {:.4}, model card {:.4}",
            got, card
        );
        assert!(
            (got - card).abs() < 0.005,
            "{model}: rgs eval {got} vs card {card}"
        );
        assert_eq!(v["metrics"]["samples"], 111);
    }
}

#[test]
fn eval_decisions_reproduces_the_image_level_card_on_windows_of_the_held_out_photos() {
    let Some(images) = moorea_images() else {
        return;
    };
    let name = "effnet-lite0-human-image";
    let card: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo_root().join(format!("models/{name}.json")))
            .expect("model card JSON"),
    )
    .expect("JSON");
    let c = &card["results"]["fp32"]["test"]["decisions"]["confusion"];
    let want = serde_json::json!([[c["tn"], c["fp"]], [c["fn"], c["tp"]]]);
    let csv = format!("models/{name}.frames.csv");
    let v = eval_json(
        &[
            "decisions",
            "--profile",
            "profiles/image-level.yaml",
            "--split",
            "test",
        ],
        &[csv.as_ref(), "--images".as_ref(), images.as_os_str()],
    );
    println!(
        "{name}: rgs eval confusion {} (accuracy {}), model card {want}",
        v["metrics"]["confusion"], v["metrics"]["accuracy"]
    );
    assert_eq!(
        v["metrics"]["samples"],
        card["results"]["fp32"]["test"]["frames"]
    );
    // The runtime resizes with fast_image_resize's Catmull-Rom, the card's figures come from
    // PIL's bicubic: the same filter, different fixed-point rounding, so a frame near the
    // decision boundary may flip. At most 2 of the ~200 frames may move.
    let moved: i64 = (0..2)
        .flat_map(|t| (0..2).map(move |p| (t, p)))
        .map(|(t, p)| {
            (v["metrics"]["confusion"][t][p].as_i64().expect("count")
                - want[t][p].as_i64().expect("count"))
            .abs()
        })
        .sum::<i64>()
        / 2;
    println!("{moved} frame(s) decided differently from the card");
    assert!(
        moved <= 2,
        "{moved} frames differ: {} vs {want}",
        v["metrics"]["confusion"]
    );
}

#[test]
fn eval_decisions_refuses_a_window_outside_the_photo_and_a_half_box() {
    let Some(images) = moorea_images() else {
        return;
    };
    let photo = std::fs::read_dir(&images)
        .expect("images")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .find(|n| n.ends_with(".jpg"))
        .expect("a photo");
    let dir = tempfile::tempdir().unwrap();
    for (file, text, needle) in [
        (
            "outside.csv",
            format!("image,label,top,left,height,width\n{photo},deploy,0,0,100000,10\n"),
            "reaches outside the",
        ),
        (
            "half.csv",
            format!("image,label,top,left\n{photo},deploy,0,0\n"),
            "missing height,width",
        ),
        (
            "words.csv",
            format!("image,label,top,left,height,width\n{photo},deploy,0,zero,10,10\n"),
            "line 2: left `zero` is not a whole number of pixels",
        ),
    ] {
        let csv = dir.path().join(file);
        std::fs::write(&csv, text).unwrap();
        let out = rgs()
            .current_dir(repo_root())
            .args([
                "eval",
                "decisions",
                "--profile",
                "profiles/image-level.yaml",
            ])
            .arg(&csv)
            .arg("--images")
            .arg(&images)
            .output()
            .expect("rgs eval");
        let err = String::from_utf8_lossy(&out.stderr);
        println!("{file}: {}", err.trim());
        assert!(!out.status.success());
        assert!(err.contains(needle), "{file}: {err}");
        assert!(err.contains(file), "names the file: {err}");
    }
}
