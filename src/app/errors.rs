//! The red error line. An error belongs to what it is about: the dataset and frame shown when it
//! was raised, and for a tool's errors also the tool. It goes when that changes (another dataset,
//! another frame, another tool), when the same attempt next succeeds, or on Dismiss.

use std::path::PathBuf;

use super::{Tool, WorkbenchApp};

/// What an error is about, read off the app after the action that raised it.
#[derive(Clone, Debug, PartialEq)]
struct Scope {
    dataset: Option<PathBuf>,
    frame: Option<usize>,
    tool: Option<Tool>,
}

/// The error shown in the banner.
#[derive(Clone, Debug)]
pub(super) struct ErrorLine {
    text: String,
    /// A tool's error (the Segment tool's model): also goes when the tool changes.
    about_tool: bool,
    /// Taken at the end of the frame that raised it (`None` until then), so that an action that
    /// opens a dataset and then reports on it scopes the report to the new dataset.
    scope: Option<Scope>,
}

impl ErrorLine {
    pub(super) fn new(text: String) -> Self {
        Self { text, about_tool: false, scope: None }
    }
}

impl WorkbenchApp {
    /// Shows `text` as the error about the current dataset and frame.
    pub(super) fn set_error(&mut self, text: impl Into<String>) {
        self.error = Some(ErrorLine::new(text.into()));
    }

    /// Shows `text` as the error about the current tool (and dataset and frame).
    pub(super) fn set_tool_error(&mut self, text: impl Into<String>) {
        self.error = Some(ErrorLine { about_tool: true, ..ErrorLine::new(text.into()) });
    }

    /// Removes the error when `is_it` says it is the one shown (the attempt it reported succeeded).
    pub(super) fn clear_error_if(&mut self, is_it: impl FnOnce(&str) -> bool) {
        if self.error.as_ref().is_some_and(|e| is_it(&e.text)) {
            self.error = None;
        }
    }

    /// Removes the error if it has been on screen (raised in an earlier frame).
    pub(super) fn clear_shown_error(&mut self) {
        if self.error.as_ref().is_some_and(|e| e.scope.is_some()) {
            self.error = None;
        }
    }

    /// Error shown in the banner, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_ref().map(|e| e.text.as_str())
    }

    fn scope_now(&self, about_tool: bool) -> Scope {
        Scope {
            dataset: self.workbench.as_ref().map(|w| w.dataset().root().to_path_buf()),
            frame: self.workbench.as_ref().and_then(|w| w.current_index()),
            tool: about_tool.then_some(self.tool),
        }
    }

    /// Called once a frame, after every action of the frame: scopes a new error, and removes one
    /// whose dataset, frame or tool is no longer shown.
    pub(super) fn expire_error(&mut self) {
        let Some(error) = &self.error else { return };
        let now = self.scope_now(error.about_tool);
        let scope = error.scope.clone();
        match scope {
            None => {
                if let Some(e) = self.error.as_mut() {
                    e.scope = Some(now);
                }
            }
            Some(scope) if scope != now => self.error = None,
            Some(_) => {}
        }
    }
}
