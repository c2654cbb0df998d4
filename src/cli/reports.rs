//! The commands that read or change a dataset's review state and labels: `status`, `workflow`,
//! `eval`, `stats`, and the text `info` prints.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::{open, open_with_index};
use crate::dataset::{Dataset, DatasetInfo};
use crate::workflow::ops;
use crate::workflow::{self, Action, FrameState, Role};

pub(super) fn run_status(path: &Path, json: bool) -> Result<()> {
    let (dataset, index) = open_with_index(path)?;
    let dash = ops::dashboard_indexed(&dataset, index.as_ref());
    if json {
        let mut value = serde_json::to_value(&dash)?;
        value["frames"] = dataset.frames().len().into();
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!("dataset   {} ({} frames)", dataset.root().display(), dataset.frames().len());
    for state in FrameState::ALL {
        let n = dash.states.get(state.name()).copied().unwrap_or(0);
        println!("  {:<14} {n:>6}", state.name());
    }
    println!("open issues {}", dash.open_issues);
    if dash.changed_after_verification > 0 {
        println!("changed after verification {}", dash.changed_after_verification);
    }
    println!("rejection rate {:.1} %", dash.rejection_rate * 100.0);
    for (user, n) in &dash.per_annotator {
        println!("  annotator {user}: {n} frames submitted");
    }
    for (user, c) in &dash.per_verifier {
        println!("  verifier {user}: {} verified, {} rejected", c.verified, c.rejected);
    }
    for d in &dash.damaged {
        println!("  damaged: {d}");
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
pub(super) fn run_workflow(
    path: &Path,
    frame: &str,
    action: Action,
    user: Option<String>,
    role: Option<Role>,
    note: &str,
    issues: &[String],
    take_over_expired: bool,
) -> Result<()> {
    let user = user.filter(|u| !u.trim().is_empty()).context("workflow needs --user NAME")?;
    let dataset = open(path)?;
    let index = ops::find_frame(&dataset, frame)
        .with_context(|| format!("dataset {} has no frame named {frame}", path.display()))?;
    let issues = issues
        .iter()
        .map(|spec| workflow::parse_issue_spec(spec).map_err(anyhow::Error::msg))
        .collect::<Result<Vec<_>>>()?;
    let max = dataset.classes().max_id();
    if let Some(class) = issues.iter().find_map(|i| i.2.filter(|&c| c > max)) {
        bail!("issue names class {class}, but the class set only has ids 0..={max}");
    }
    let role = role.unwrap_or(action.role());
    let state =
        ops::act(&dataset, index, ops::ActionRequest { action, user: &user, role, note, issues, take_over_expired })?;
    println!("{}: {action} by {user} ({role}) -> {state}", dataset.frames()[index].name);
    Ok(())
}

/// Where `eval` finds its predictions and labels.
pub(super) struct EvalSources<'a> {
    pub(super) dataset: Option<&'a Dataset>,
    pub(super) pred: Option<PathBuf>,
    pub(super) gt: Option<PathBuf>,
    pub(super) pred_set: Option<String>,
}

pub(super) fn run_eval(
    sources: EvalSources<'_>,
    options: &crate::eval::evaluate::EvalOptions,
    names: &crate::base::classes::ClassSet,
    per_frame: bool,
    json: bool,
) -> Result<()> {
    let pairs = match (sources.dataset, sources.pred, sources.gt, sources.pred_set) {
        (None, Some(pred), Some(gt), None) => crate::eval::evaluate::pair(&pred, &gt, options.pair_by)?,
        (Some(d), None, None, Some(name)) => {
            let mut pairs = Vec::new();
            for f in d.frames().iter().filter(|f| f.labelled) {
                let (p, _) = f.prediction_paths(&name);
                if p.exists() {
                    pairs.push((p, f.label_path()));
                }
            }
            if pairs.is_empty() {
                bail!(
                    "no predictions named {name} in {} (expected <split>/predictions/{name}/<frame>.png)",
                    d.root().display()
                );
            }
            pairs
        }
        _ => bail!("give either --pred DIR --gt DIR, or a dataset PATH with --pred-set NAME"),
    };
    let mut report = crate::eval::evaluate::evaluate(&pairs, options)?;
    if !per_frame {
        report.per_frame.clear();
    }
    // Nothing evaluated is a failure a script must see, not a table of NaN.
    let nothing = || {
        anyhow::anyhow!(
            "nothing was evaluated: 0 frames ({} skipped{})",
            report.skipped.len(),
            if report.skipped.is_empty() { "; no prediction had a label to pair with" } else { "" }
        )
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        if report.frames == 0 {
            return Err(nothing());
        }
        return Ok(());
    }
    if report.frames == 0 {
        for s in &report.skipped {
            eprintln!("  skipped {s}");
        }
        return Err(nothing());
    }
    let fmt = |v: Option<f64>| v.map_or_else(|| "   NaN".to_owned(), |v| format!("{v:.4}"));
    println!(
        "convention {} | {} | {} frames | paired by {:?}",
        report.convention.name(),
        report.resolution,
        report.frames,
        report.pair_by
    );
    // Class names, cut to the column width (ids beyond the set's names show as numbers).
    let header: Vec<String> = (0..report.per_class_iou.len())
        .map(|c| {
            let name = u8::try_from(c).map_or_else(|_| c.to_string(), |id| names.name_of(id));
            format!("{:>6}", name.chars().take(6).collect::<String>())
        })
        .collect();
    println!("class   {}    mIoU", header.join(" "));
    let ious: Vec<String> = report.per_class_iou.iter().map(|v| fmt(*v)).collect();
    println!("IoU     {}  {}", ious.join(" "), fmt(report.miou));
    if report.miou != report.miou_ignoring_nan {
        println!("mIoU over classes present: {}", fmt(report.miou_ignoring_nan));
    }
    let row = |values: &[Option<f64>]| values.iter().map(|v| fmt(*v)).collect::<Vec<_>>().join(" ");
    println!("prec    {}", row(&report.precision));
    println!("recall  {}", row(&report.recall));
    println!("pixel accuracy {:.4}", report.pixel_accuracy);
    if report.convention.first_counted_class() > 0 {
        println!(
            "({}: as in its IoU, pixels labelled or predicted 0 are left out of every denominator; class 0 has no precision or recall)",
            report.convention.name()
        );
    }
    for f in &report.per_frame {
        println!("{}  {:.4}", f.prediction, f.miou);
    }
    if !report.skipped.is_empty() {
        println!("skipped {}:", report.skipped.len());
        for s in &report.skipped {
            println!("  {s}");
        }
    }
    Ok(())
}

pub(super) fn run_stats(path: &Path, json: bool, format: Option<&str>, min_area: u32) -> Result<()> {
    let (d, index) = open_with_index(path)?;
    let stats = crate::eval::stats::dataset_stats_indexed(&d, min_area, index.as_ref());
    match format {
        Some("ini") => {
            print!("{}", crate::eval::stats::weights_ini(&stats, d.classes().name == "pst900"));
            return Ok(());
        }
        Some(other) => bail!("unknown --format {other:?} (ini)"),
        None => {}
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&stats)?);
        return Ok(());
    }
    for (split, g) in &stats.groups {
        println!(
            "{split}: {} labelled frames, {} without objects, {:.2} objects per frame",
            g.frames, g.frames_without_objects, g.objects_per_frame
        );
        println!(
            "  {:<20} {:>9} {:>10} {:>8}  objects (min / median / max px)",
            "class", "pixels %", "frames %", "weight"
        );
        for (i, name) in stats.classes.iter().enumerate() {
            let sizes = g
                .object_sizes
                .get(i)
                .and_then(Option::as_ref)
                .map_or(String::new(), |s| format!("{} ({} / {} / {})", s.count, s.min, s.median, s.max));
            println!(
                "  {:<20} {:>9.3} {:>10.1} {:>8.3}  {sizes}",
                name, g.pixel_share[i], g.instance_share[i], g.class_weights[i]
            );
        }
    }
    for p in &stats.problems {
        println!("problem: {p}");
    }
    Ok(())
}

pub(super) fn info_text(info: &DatasetInfo) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "dataset   {}", info.root);
    let _ = writeln!(s, "format    {}", info.format.name());
    let _ = writeln!(s, "frames    {} ({} labelled)", info.frames, info.labelled);
    let splits: Vec<String> = info.splits.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(s, "splits    {}", splits.join(", "));
    let mods: Vec<String> = info.modalities.iter().map(|(k, v)| format!("{k} {v}")).collect();
    let _ = writeln!(s, "modalities {}", mods.join(", "));
    let sizes: Vec<String> = info.sizes.iter().map(|(k, v)| format!("{k} ({v} frames)")).collect();
    let _ = writeln!(s, "sizes     {}", sizes.join(", "));
    let classes: Vec<String> = info.classes.classes.iter().map(|c| format!("{}={}", c.id, c.name)).collect();
    let _ = writeln!(s, "classes   {} [{}]", info.classes.name, classes.join(", "));
    if info.read_only {
        let _ = writeln!(s, "read-only: labels cannot be saved here");
    }
    let _ = writeln!(s, "warnings  {}", info.warnings.len());
    for w in &info.warnings {
        let _ = writeln!(s, "  - {w}");
    }
    let _ = writeln!(s, "problems  {}", info.problems.len());
    for p in &info.problems {
        let _ = writeln!(s, "  - {p}");
    }
    s
}
