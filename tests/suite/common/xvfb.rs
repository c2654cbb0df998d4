//! A private X server (Xvfb) for the tests that start the real binary, and xdotool / ImageMagick
//! helpers to drive it and look at it.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child process killed (SIGTERM, then SIGKILL) when dropped.
pub struct KillOnDrop(pub Child);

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

/// Whether Xvfb, ImageMagick's `import` and xdotool are installed; where they are not, the test
/// says so and is skipped, except under CI (`CI` set), where that fails.
pub fn tools_present() -> bool {
    let missing: Vec<&str> = ["Xvfb", "import", "xdotool"].into_iter().filter(|t| !have(t)).collect();
    if missing.is_empty() {
        return true;
    }
    assert!(std::env::var_os("CI").is_none(), "CI must install {missing:?} (see .ci/run)");
    println!("skipped: {missing:?} not installed");
    false
}

/// A running Xvfb and its display name.
pub struct Xvfb {
    _server: KillOnDrop,
    /// `:N`.
    pub display: String,
}

impl Xvfb {
    /// Starts a 1600x900 server on a free display and waits until it answers.
    pub fn start() -> Self {
        Self::start_sized(1600, 900)
    }

    /// Starts a `width`x`height` server on a free display and waits until it answers.
    pub fn start_sized(width: u32, height: u32) -> Self {
        let screen = format!("{width}x{height}x24");
        // `-displayfd` makes Xvfb pick a free display itself and print its number: no race with
        // other X servers. `-noreset`: by default the server resets when its last client leaves,
        // and refuses connections while it does; the readiness probe below is such a client.
        let mut xvfb = Command::new("Xvfb")
            .args(["-displayfd", "1", "-noreset", "-screen", "0", &screen, "-nolisten", "tcp"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut number = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(xvfb.stdout.take().unwrap()), &mut number).unwrap();
        let server = KillOnDrop(xvfb);
        assert!(number.trim().parse::<u32>().is_ok(), "Xvfb did not report a display: {number:?}");
        let x = Self { _server: server, display: format!(":{}", number.trim()) };
        // On a loaded machine the first client can still be refused right after -displayfd
        // reports: wait until the server answers a request.
        let ready = (0..100).any(|_| {
            let ok = x.xdotool_ok(&["getdisplaygeometry"]);
            if !ok {
                std::thread::sleep(Duration::from_millis(100));
            }
            ok
        });
        assert!(ready, "Xvfb on {} never answered", x.display);
        x
    }

    fn xdotool_ok(&self, args: &[&str]) -> bool {
        Command::new("xdotool")
            .args(args)
            .env("DISPLAY", &self.display)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    }

    /// Runs xdotool; its standard output.
    pub fn xdotool(&self, args: &[&str]) -> String {
        let out = Command::new("xdotool").args(args).env("DISPLAY", &self.display).output().unwrap();
        assert!(out.status.success(), "xdotool {args:?}: {}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Starts the real binary on this display with `args`, its settings in `config`, its log in
    /// `log`, and `env` set.
    pub fn app(&self, args: &[&str], config: &Path, log: &Path, env: &[(&str, &Path)]) -> KillOnDrop {
        let mut command = Command::new(env!("CARGO_BIN_EXE_rgbt-label"));
        command
            .args(args)
            .env("DISPLAY", &self.display)
            .env("RGBT_LABEL_CONFIG_DIR", config)
            .env("LIBGL_ALWAYS_SOFTWARE", "1")
            .env_remove("WAYLAND_DISPLAY")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap());
        for (k, v) in env {
            command.env(k, v);
        }
        KillOnDrop(command.spawn().unwrap())
    }

    /// The id and title of a window whose title contains `needle`, waiting up to `within`.
    pub fn window_titled(&self, app: &mut KillOnDrop, log: &Path, needle: &str, within: Duration) -> (String, String) {
        let deadline = Instant::now() + within;
        loop {
            if let Ok(Some(status)) = app.0.try_wait() {
                panic!("the app exited early ({status}): {}", std::fs::read_to_string(log).unwrap_or_default());
            }
            // Search by the ASCII part; the title itself (with an em dash) is read back per window.
            let found = Command::new("xdotool")
                .args(["search", "--name", "rgbt-label"])
                .env("DISPLAY", &self.display)
                .output()
                .unwrap();
            for id in String::from_utf8_lossy(&found.stdout).lines() {
                let name =
                    Command::new("xdotool").args(["getwindowname", id]).env("DISPLAY", &self.display).output().unwrap();
                let title = String::from_utf8_lossy(&name.stdout).trim().to_owned();
                if title.contains(needle) {
                    return (id.to_owned(), title);
                }
            }
            assert!(Instant::now() < deadline, "no window titled {needle:?} within {within:?}");
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    /// Saves a screenshot of the whole screen to `path` and returns it decoded.
    pub fn screenshot(&self, path: &Path) -> image::RgbImage {
        let status = Command::new("import")
            .args(["-window", "root", path.to_str().unwrap()])
            .env("DISPLAY", &self.display)
            .status()
            .unwrap();
        assert!(status.success(), "import failed");
        image::open(path).unwrap().to_rgb8()
    }
}
