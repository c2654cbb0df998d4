//! `rgbt-label rank`: the frames a stored prediction set is least certain about, first — the
//! queue of frames to verify next after pre-labelling with a freshly trained model.

use std::path::PathBuf;

use anyhow::{Result, bail};

use crate::predict::uncertainty::{self, UncertaintyKey};
use crate::workflow::FrameState;

/// `--by` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RankBy {
    /// Mean 1 - (p1 - p2): how close the two most probable classes are.
    Margin,
    /// Mean entropy of the class probabilities (normalised to 0..1).
    Entropy,
}

/// `rank` arguments.
#[derive(Debug, clap::Args)]
pub struct RankArgs {
    /// Dataset folder.
    pub path: PathBuf,
    /// The stored prediction set (`<split>/predictions/<NAME>/`, as `prelabel --name` wrote it).
    #[arg(long)]
    pub pred_set: String,
    /// Which uncertainty orders the frames.
    #[arg(long, value_enum, default_value = "margin")]
    pub by: RankBy,
    /// Only frames of this split.
    #[arg(long)]
    pub split: Option<String>,
    /// Rank verified frames too (by default they are left out: they need no second look).
    #[arg(long)]
    pub verified_too: bool,
    /// Print only the first N frames.
    #[arg(long)]
    pub limit: Option<usize>,
    /// One JSON object.
    #[arg(long)]
    pub json: bool,
}

pub(super) fn run_rank(args: &RankArgs) -> Result<()> {
    crate::predict::check_model_name(&args.pred_set).map_err(anyhow::Error::msg)?;
    // One index session for the listing, the workflow states and the uncertainties.
    let (dataset, index) = super::open_with_index(&args.path)?;
    if let Some(s) = &args.split
        && !dataset.splits().iter().any(|x| x == s)
    {
        bail!("dataset {} has no split {s} (it has {})", dataset.root().display(), dataset.splits().join(", "));
    }
    let key = match args.by {
        RankBy::Margin => UncertaintyKey::Margin,
        RankBy::Entropy => UncertaintyKey::Entropy,
    };
    let mut verified = 0;
    // Every frame's state in one pass (sidecar digests from the index), not a sidecar read each.
    let states = (!args.verified_too).then(|| crate::workflow::ops::all_status_indexed(&dataset, index.as_ref()));
    let frames: Vec<usize> = (0..dataset.frames().len())
        .filter(|&i| args.split.as_ref().is_none_or(|s| &dataset.frames()[i].split == s))
        .filter(|&i| {
            let is_verified = states.as_ref().is_some_and(|s| s[i].state.state == FrameState::Verified);
            verified += usize::from(is_verified);
            !is_verified
        })
        .collect();
    let ranking = uncertainty::rank_indexed(&dataset, &args.pred_set, &frames, key, index.as_ref());
    if ranking.ranked.is_empty() {
        let hint = if ranking.without_scores.is_empty() {
            format!("run `rgbt-label prelabel {} --name {}` first", args.path.display(), args.pred_set)
        } else {
            format!(
                "its {} prediction(s) were stored before uncertainties were: run prelabel again with --overwrite",
                ranking.without_scores.len()
            )
        };
        bail!("prediction set {:?} has no frame to rank in {} ({hint})", args.pred_set, dataset.root().display());
    }
    let shown = &ranking.ranked[..args.limit.unwrap_or(usize::MAX).min(ranking.ranked.len())];
    let name = |i: usize| {
        let f = &dataset.frames()[i];
        if dataset.splits().len() > 1 { format!("{}/{}", f.split, f.name) } else { f.name.clone() }
    };
    if args.json {
        let rows: Vec<_> = shown
            .iter()
            .map(|(i, u)| serde_json::json!({"frame": name(*i), "margin": u.margin, "entropy": u.entropy}))
            .collect();
        println!(
            "{}",
            serde_json::json!({
                "pred_set": args.pred_set,
                "by": key.name(),
                "frames": rows,
                "ranked": ranking.ranked.len(),
                "verified_left_out": verified,
                "without_scores": ranking.without_scores.iter().map(|&i| name(i)).collect::<Vec<_>>(),
                "unpredicted": ranking.unpredicted,
                "unreadable": ranking.unreadable,
            })
        );
    } else {
        println!("{:>5}  {:>7}  {:>7}  frame", "rank", "margin", "entropy");
        for (r, (i, u)) in shown.iter().enumerate() {
            println!("{:>5}  {:>7.4}  {:>7.4}  {}", r + 1, u.margin, u.entropy, name(*i));
        }
        eprintln!(
            "{} frame(s) ranked by {} (least certain first); {verified} verified left out, {} unpredicted, {} \
             predicted without stored uncertainty",
            ranking.ranked.len(),
            key.name(),
            ranking.unpredicted,
            ranking.without_scores.len()
        );
    }
    for e in &ranking.unreadable {
        eprintln!("  unreadable: {e}");
    }
    Ok(())
}
