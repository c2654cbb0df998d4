//! Starts the real binary under Xvfb and checks that a window came up showing the dataset: the title
//! names the dataset and frame, and a screenshot is not blank. The screenshot is kept at
//! `target/window-test.png` for a person to look at.
//!
//! Needs `Xvfb`, ImageMagick's `import` and `xdotool` (`.ci/run` installs them). Where they are
//! absent the test says so and passes, except under CI (`CI` set), where it fails.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::common::xvfb::{Xvfb, tools_present};

#[test]
fn window_comes_up_under_xvfb() {
    if !tools_present() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let dataset = dir.path().join("window-ds");
    rgbt_label::dataset::synth::generate(
        &dataset,
        &rgbt_label::dataset::synth::SynthOptions { frames: 2, width: 640, height: 360, seed: 3 },
    )
    .unwrap();
    let x = Xvfb::start();
    let log = dir.path().join("app.log");
    let mut app = x.app(&["open", dataset.to_str().unwrap(), "--user", "ci"], &dir.path().join("config"), &log, &[]);
    let (_, title) = x.window_titled(&mut app, &log, "window-ds", Duration::from_secs(90));
    let shot: PathBuf = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/window-test.png");
    assert!(title.contains("rgbt-label — window-ds — "), "{title}");
    // Poll the screen until the panes are drawn (bounded): a loaded machine may need a few frames.
    let drawn_by = Instant::now() + Duration::from_secs(60);
    let (colours, orange) = loop {
        let img = x.screenshot(&shot);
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
