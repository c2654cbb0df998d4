//! Starts the real binary under Xvfb and checks that a window came up showing the dataset: the title
//! names the dataset and frame, and a screenshot is not blank. The screenshot is kept at
//! `target/window-test.png` for a person to look at.
//!
//! Needs `Xvfb`, ImageMagick's `import` and `xdotool` (`.ci/run` installs them). Where they are
//! absent the test says so and passes, except under CI (`CI` set), where it fails.
#![cfg(feature = "gui")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        // SIGTERM first so Xvfb removes its lock file; SIGKILL if it lingers.
        let _ = Command::new("kill").arg(self.0.id().to_string()).status();
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn have(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn window_comes_up_under_xvfb() {
    let missing: Vec<&str> = ["Xvfb", "import", "xdotool"].into_iter().filter(|t| !have(t)).collect();
    if !missing.is_empty() {
        assert!(std::env::var_os("CI").is_none(), "CI must install {missing:?} (see .ci/run)");
        println!("skipped: {missing:?} not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("window-ds");
    rgbt_label::dataset::synth::generate(
        &dataset,
        &rgbt_label::dataset::synth::SynthOptions { frames: 2, width: 640, height: 360, seed: 3 },
    )
    .unwrap();
    // `-displayfd` makes Xvfb pick a free display itself and print its number: no race with other
    // X servers (another test run, a developer's session). `-noreset`: by default the server resets
    // when its last client leaves, and refuses connections while it does; the readiness probe below
    // is such a client, and the app connecting during that reset failed to open the display.
    let mut xvfb = Command::new("Xvfb")
        .args(["-displayfd", "1", "-noreset", "-screen", "0", "1600x900x24", "-nolisten", "tcp"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut number = String::new();
    std::io::BufRead::read_line(&mut std::io::BufReader::new(xvfb.stdout.take().unwrap()), &mut number).unwrap();
    let _xvfb = KillOnDrop(xvfb);
    let display = format!(":{}", number.trim());
    assert!(number.trim().parse::<u32>().is_ok(), "Xvfb did not report a display: {number:?}");
    // On a loaded machine the first client can still be refused right after -displayfd reports:
    // wait until the server answers a request.
    let ready = (0..100).any(|_| {
        let ok = Command::new("xdotool")
            .arg("getdisplaygeometry")
            .env("DISPLAY", &display)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            std::thread::sleep(Duration::from_millis(100));
        }
        ok
    });
    assert!(ready, "Xvfb on {display} never answered");
    let log = dir.path().join("app.log");
    let mut app = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_rgbt-label"))
            .args(["open", dataset.to_str().unwrap(), "--user", "ci"])
            .env("DISPLAY", &display)
            .env("RGBT_LABEL_CONFIG_DIR", dir.path().join("config"))
            .env("LIBGL_ALWAYS_SOFTWARE", "1")
            .env_remove("WAYLAND_DISPLAY")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap(),
    );
    let shot: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/window-test.png");
    let deadline = Instant::now() + Duration::from_secs(90);
    let mut title = String::new();
    loop {
        if let Ok(Some(status)) = app.0.try_wait() {
            panic!("the app exited early ({status}): {}", std::fs::read_to_string(&log).unwrap_or_default());
        }
        // Search by the ASCII part; the title itself (with an em dash) is read back per window.
        let found =
            Command::new("xdotool").args(["search", "--name", "rgbt-label"]).env("DISPLAY", &display).output().unwrap();
        for id in String::from_utf8_lossy(&found.stdout).lines() {
            let name = Command::new("xdotool").args(["getwindowname", id]).env("DISPLAY", &display).output().unwrap();
            let candidate = String::from_utf8_lossy(&name.stdout).trim().to_owned();
            if candidate.contains("window-ds") {
                title = candidate;
            }
        }
        if !title.is_empty() {
            break;
        }
        assert!(Instant::now() < deadline, "no window titled after the dataset within 90 s; last title {title:?}");
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(title.contains("rgbt-label — window-ds — "), "{title}");
    // Poll the screen until the panes are drawn (bounded): a loaded machine may need a few frames.
    let drawn_by = Instant::now() + Duration::from_secs(60);
    let (colours, orange) = loop {
        let status = Command::new("import")
            .args(["-window", "root", shot.to_str().unwrap()])
            .env("DISPLAY", &display)
            .status()
            .unwrap();
        assert!(status.success());
        let img = image::open(&shot).unwrap().to_rgb8();
        let mut colours: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
        colours.sort_unstable();
        colours.dedup();
        // The thermal pane uses the ironbow palette: bright orange pixels must be on screen.
        let orange = img.pixels().filter(|p| p.0[0] > 200 && p.0[1] > 80 && p.0[1] < 200 && p.0[2] < 60).count();
        if (colours.len() > 500 && orange > 1000) || Instant::now() > drawn_by {
            break (colours.len(), orange);
        }
        std::thread::sleep(Duration::from_millis(250));
    };
    assert!(colours > 500, "screenshot looks blank: {colours} distinct colours ({})", shot.display());
    assert!(orange > 1000, "no thermal pane visible ({orange} orange pixels)");
}
