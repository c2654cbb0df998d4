//! CLI end to end: `workflow`, `status` and `export` end to end: racing processes, random multi-user actions
//! with kills.

use super::*;

#[test]
fn workflow_status_and_export_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 4, 64, 48, 6);
    let names = frame_names(&ds);
    let status = |ds: &Path| -> Value {
        let out = run(&["status", ds.to_str().unwrap(), "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        serde_json::from_slice(&out.stdout).unwrap()
    };
    let s = status(&ds);
    assert_eq!(s["states"]["submitted"], 4, "labelled frames without review wait for verification");
    assert_eq!(s["frames"], 4);

    // A refused transition exits non-zero and says why.
    let out = workflow(&ds, &names[0], "resubmit", "ann", &[]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot resubmit a frame that is submitted"));
    let out = workflow(&ds, &names[0], "reject", "ver", &[]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("at least one open issue"));
    let out = workflow(&ds, &names[0], "verify", "ann", &["--role", "annotator"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("a annotator cannot verify"));

    assert!(workflow(&ds, &names[0], "verify", "ver", &["--note", "fine"]).status.success());
    let spec = "missed_artifact@10,12,8,6:4:randy behind the pipe";
    assert!(workflow(&ds, &format!("train/{}", names[1]), "reject", "ver", &["--issue", spec]).status.success());
    assert!(workflow(&ds, &names[1], "resubmit", "ann", &[]).status.success());
    assert!(workflow(&ds, &names[2], "verify", "ver", &[]).status.success());

    let s = status(&ds);
    assert_eq!(s["states"]["verified"], 2);
    assert_eq!(s["states"]["relabeled"], 1);
    assert_eq!(s["states"]["submitted"], 1);
    assert_eq!(s["open_issues"], 1);
    assert_eq!(s["per_verifier"]["ver"]["verified"], 2);
    assert_eq!(s["per_verifier"]["ver"]["rejected"], 1);

    // The sidecar is pretty, versioned and names the issue.
    let sidecar = fs::read_to_string(ds.join(format!("train/review/{}.json", names[1]))).unwrap();
    let v: Value = serde_json::from_str(&sidecar).unwrap();
    assert_eq!(v["schema"], 1);
    assert_eq!(v["issues"][0]["kind"], "missed_artifact");
    assert_eq!(v["issues"][0]["class"], 4);
    assert_eq!(v["issues"][0]["region"]["box"]["w"], 8.0);
    assert_eq!(v["history"].as_array().unwrap().len(), 2);

    // Changing a verified label downgrades it, never silently.
    let label = ds.join(format!("train/labels/{}.png", names[0]));
    rgbt_label::base::raster::save_gray8(&label, &rgbt_label::base::raster::Plane::filled(64, 48, 2)).unwrap();
    let s = status(&ds);
    assert_eq!(s["states"]["verified"], 1);
    assert_eq!(s["changed_after_verification"], 1);

    let out_dir = dir.path().join("clean");
    let out = run(&["export", ds.to_str().unwrap(), out_dir.to_str().unwrap(), "--only", "verified"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let manifest: Value = serde_json::from_str(&fs::read_to_string(out_dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["frames"].as_array().unwrap().len(), 1);
    assert_eq!(manifest["frames"][0]["name"], names[2].as_str());
    assert_eq!(manifest["frames"][0]["files"].as_array().unwrap().len(), 5);
    let exported = info_json(&out_dir, &["--decode"]);
    assert_eq!(exported["frames"], 1);
    assert_eq!(exported["problems"].as_array().unwrap().len(), 0);
    // Export refuses to write into a non-empty folder.
    assert!(!run(&["export", ds.to_str().unwrap(), out_dir.to_str().unwrap()]).status.success());
}

#[test]
fn two_processes_racing_for_one_frame_exactly_one_wins() {
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 8, 32, 32, 7);
    // Unlabelled frames, so `start` is allowed for both racers.
    for f in walk(&ds.join("train/labels")).into_iter().chain(walk(&ds.join("test/labels"))) {
        fs::remove_file(f).unwrap();
    }
    for name in frame_names(&ds) {
        let spawn = |user: &str| {
            bin()
                .args(["workflow", ds.to_str().unwrap(), &name, "start", "--user", user])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn("alice"), spawn("bob"));
        let (ra, rb) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        let wins = [ra.status.success(), rb.status.success()].iter().filter(|w| **w).count();
        assert_eq!(
            wins,
            1,
            "{name}: {} / {}",
            String::from_utf8_lossy(&ra.stderr),
            String::from_utf8_lossy(&rb.stderr)
        );
        let sidecar = ds.join(format!(
            "{}/review/{name}.json",
            if fs::metadata(ds.join(format!("train/rgb/{name}.png"))).is_ok() { "train" } else { "test" }
        ));
        let v: Value = serde_json::from_str(&fs::read_to_string(sidecar).unwrap()).unwrap();
        assert_eq!(v["history"].as_array().unwrap().len(), 1, "one start recorded");
        assert_eq!(v["state"], "in_progress");
    }
}

/// The property the review trail rests on: any sequence of workflow actions by several users,
/// each process killed at a random moment (before, during or after its write), leaves the sidecar
/// parseable, every recorded transition one the table allows, by a named user in the action's
/// role, no lease of a killed process that blocks the next user, and no temp file once the dataset
/// is opened again. The sequence and the kill moments come from a fixed seed.
#[test]
fn random_multi_user_actions_with_kills_leave_an_attributable_trail_the_table_allows() {
    use rand::{Rng, SeedableRng};
    use rgbt_label::workflow::{FrameState, next_state};
    let dir = tempfile::tempdir().unwrap();
    let ds = dir.path().join("ds");
    synth(&ds, 1, 32, 32, 8);
    let name = frame_names(&ds).remove(0);
    let review = ds.join("train/review");
    let sidecar = review.join(format!("{name}.json"));
    let actions = ["start", "submit", "resubmit", "verify", "reject", "reopen"];
    let users = ["ann", "bob", "ver", "vic"];
    let args_of = |action: &'static str, user: &'static str| {
        let mut args = vec!["workflow", ds.to_str().unwrap(), name.as_str(), action, "--user", user];
        if matches!(action, "reject" | "reopen") {
            args.extend(["--issue", "boundary@3,3::edge"]);
        }
        args
    };
    // One action run to the end measures a process's life, so the kills below span all of it.
    let started = std::time::Instant::now();
    ok(&run(&args_of("reject", "ver")));
    let life_us = started.elapsed().as_micros() as u64;
    let mut rng = rand::rngs::SmallRng::seed_from_u64(0x2026_1216);
    let (mut finished, mut killed) = (1usize, 0usize);
    for step in 0..60 {
        let (action, user) = (actions[rng.random_range(0..actions.len())], users[rng.random_range(0..users.len())]);
        let kill_after_us = if rng.random_bool(0.5) { Some(rng.random_range(0..life_us * 3 / 2 + 1)) } else { None };
        let mut child = bin()
            .args(args_of(action, user))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        if let Some(us) = kill_after_us {
            std::thread::sleep(std::time::Duration::from_micros(us));
            let _ = child.kill();
        }
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        match (out.status.success(), out.status.code()) {
            (true, _) => finished += 1,
            (false, None) => killed += 1,
            // A refusal is fine (wrong state, self-verify), but never a lease left by a dead process.
            (false, Some(_)) => assert!(!stderr.contains("locked by"), "step {step}: {action} by {user}: {stderr}"),
        }
        let record = rgbt_label::workflow::read_sidecar(&sidecar)
            .unwrap_or_else(|e| panic!("step {step}: broken sidecar after {action} by {user}: {e}"))
            .expect("the first action wrote the sidecar");
        let mut state = FrameState::Submitted; // synth frames come labelled
        for (i, entry) in record.history.iter().enumerate() {
            assert!(users.contains(&entry.user.as_str()), "entry {i} by {:?}", entry.user);
            assert_eq!(entry.role, entry.action.role(), "entry {i}: {:?} in role {:?}", entry.action, entry.role);
            let next = next_state(state, entry.action, entry.role, 1);
            assert!(
                matches!(next, Ok(s) if s == entry.state),
                "entry {i}: {:?} from {state:?}: {next:?}",
                entry.action
            );
            state = entry.state;
        }
        assert_eq!(record.state, state, "the record's state is its history's last");
    }
    // Opening the dataset again sweeps what killed writers left behind.
    ok(&run(&["status", ds.to_str().unwrap()]));
    let leftovers: Vec<_> = fs::read_dir(&review)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temp files left: {leftovers:?}");
    assert!(killed > 5 && finished > 5, "{killed} killed, {finished} finished: the kills did not span the runs");
    println!("{finished} finished, {killed} killed of 61 actions; trail intact");
}
