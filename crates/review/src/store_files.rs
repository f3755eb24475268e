//! The label files' rows, from the labels in force (see [`crate::store`] for the files).

use crate::labels::Labels;
use crate::survey::Survey;
use crate::time;
use std::collections::BTreeMap;

/// A file's rows, the header first.
pub(crate) type Rows = Vec<Vec<String>>;

fn row<const N: usize>(cells: [&str; N]) -> Vec<String> {
    cells.iter().map(|s| s.to_string()).collect()
}

/// Every label file's name and rows.
pub(crate) fn render(
    survey: &Survey,
    labels: &Labels,
    reviewer: &str,
) -> Vec<(&'static str, Rows)> {
    let image = |seq: u64, cam: &str| {
        survey
            .item(seq)
            .and_then(|i| i.camera(cam))
            .map(|c| c.image.clone())
            .unwrap_or_default()
    };
    // Keyed by photo: the files name each photo once (a photo in two frame sets: the later).
    let mut patches: BTreeMap<(String, u32, u32), String> = BTreeMap::new();
    let mut points: BTreeMap<(String, u32, u32), (i64, i64, String)> = BTreeMap::new();
    for ((seq, cam, r, c), st) in &labels.cells {
        let name = image(*seq, cam);
        patches.insert((name.clone(), *r, *c), st.label.clone());
        let size = survey
            .item(*seq)
            .and_then(|i| i.camera(cam))
            .and_then(|c| c.size);
        if let (Some((x, y)), Some((w, h))) = (st.point, size) {
            let px = (x.round() as i64).clamp(0, i64::from(w) - 1);
            let py = (y.round() as i64).clamp(0, i64::from(h) - 1);
            points.insert((name, *r, *c), (py, px, st.label.clone()));
        }
    }
    let mut patch_rows = vec![row(["image", "row", "col", "label"])];
    patch_rows.extend(
        patches
            .into_iter()
            .map(|((i, r, c), l)| vec![i, r.to_string(), c.to_string(), l]),
    );
    let mut point_rows = vec![row(["Name", "Row", "Column", "Label"])];
    let mut pts: Vec<_> = points
        .into_iter()
        .map(|((name, _, _), (r, c, l))| (name, r, c, l))
        .collect();
    pts.sort();
    point_rows.extend(
        pts.into_iter()
            .map(|(n, r, c, l)| vec![n, r.to_string(), c.to_string(), l]),
    );
    let images: BTreeMap<String, String> = labels
        .images
        .iter()
        .map(|((seq, cam), l)| (image(*seq, cam), l.clone()))
        .collect();
    let mut image_rows = vec![row(["image", "label"])];
    image_rows.extend(images.into_iter().map(|(i, l)| vec![i, l]));
    let mut verdict_rows = vec![row([
        "seq", "images", "decision", "score", "verdict", "reviewer", "time",
    ])];
    for (seq, (v, at)) in &labels.verdicts {
        let Some(item) = survey.item(*seq) else {
            continue;
        };
        let names: Vec<&str> = item.cameras.iter().map(|c| c.image.as_str()).collect();
        verdict_rows.push(vec![
            seq.to_string(),
            names.join(";"),
            if item.deploy { "deploy" } else { "no-deploy" }.to_string(),
            item.score.to_string(),
            v.as_str().to_string(),
            reviewer.to_string(),
            time::rfc3339(*at),
        ]);
    }
    // The labelset `rgs eval patches --points --labelset` asks for: each class its own code.
    let mut labelset = vec![row(["Short_Code", "Functional_Group", "Name"])];
    labelset.extend(survey.classes.iter().map(|c| {
        let group = if c == "coral" { "Hard coral" } else { "Other" };
        vec![c.clone(), group.to_string(), c.clone()]
    }));
    vec![
        ("patch-labels.csv", patch_rows),
        ("image-labels.csv", image_rows),
        ("points.csv", point_rows),
        ("labelset.csv", labelset),
        ("verdicts.csv", verdict_rows),
    ]
}
