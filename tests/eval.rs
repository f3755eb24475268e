//! `rgs eval` reproduces the figures of the committed model cards from the held-out split
//! (the real Moorea photos, skipped with a message when ../shared/data is absent).

mod common;

use common::{repo_root, rgs};

fn card_macro_f1(model: &str) -> f64 {
    let p = repo_root().join("models").join(format!("{model}.json"));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).expect("model card JSON")).expect("JSON");
    v["results"]["fp32"]["test"]["moorea-cell"]["macro_f1"]
        .as_f64()
        .expect("the card's held-out grid-cell macro F1")
}

#[test]
fn eval_patches_reproduces_the_model_cards() {
    let images = repo_root().join("../shared/data/moorea-mcr-lter/images");
    if !images.is_dir() {
        println!(
            "SKIPPED: {} is absent (the real Moorea photos)",
            images.display()
        );
        return;
    }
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
        let out = rgs()
            .current_dir(repo_root())
            .args([
                "--log-level",
                "error",
                "eval",
                "patches",
                "--profile",
                profile,
                "--format",
                "json",
            ])
            .arg(&csv)
            .arg("--images")
            .arg(&images)
            .output()
            .expect("rgs eval");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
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
