//! Unit tests of the CLI's argument parsing and helpers.

use super::*;

#[test]
fn an_error_report_names_each_cause_once() {
    let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
    let e = anyhow::Error::new(io).context("cannot read a.png: no such file").context("cannot open dataset d");
    assert_eq!(error_report(&e), "error: cannot open dataset d\n  caused by: cannot read a.png: no such file");
    let e = anyhow::anyhow!("disk full").context("cannot save b.png");
    assert_eq!(error_report(&e), "error: cannot save b.png\n  caused by: disk full");
}
