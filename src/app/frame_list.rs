//! The frame list on the left: split, name, state, labeller and open-issue filters, and one row
//! per visible frame. It keeps its filters, reads a [`FrameListView`] and returns the frame the
//! user clicked.

use egui::{Color32, Sense, Vec2};

use crate::dataset::Dataset;
use crate::workflow::FrameState;
use crate::workflow::ops::FrameStatus;

/// The list's filters.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameList {
    /// Only this split.
    pub split: Option<String>,
    /// Only names containing this (case-insensitive).
    pub text: String,
    /// Only frames in this workflow state.
    pub state: Option<FrameState>,
    /// Only frames last submitted by a user whose name contains this.
    pub labelled_by: String,
    /// Only frames with open issues.
    pub open_issues: bool,
}

/// [`FrameList`]'s filters ready to test 100,000 frames per repaint without an allocation each.
pub struct FrameMatcher<'a> {
    list: &'a FrameList,
    /// The name filter, lower case.
    text: String,
}

impl FrameMatcher<'_> {
    /// Whether frame `index` passes (see [`FrameList::passes`]).
    pub fn matches(&self, dataset: &Dataset, index: usize, status: Option<&FrameStatus>) -> bool {
        let Some(f) = dataset.frames().get(index) else { return false };
        let list = self.list;
        if list.split.as_ref().is_some_and(|s| &f.split != s) || !name_has(&f.name, &self.text) {
            return false;
        }
        if list.state.is_none() && list.labelled_by.is_empty() && !list.open_issues {
            return true;
        }
        let Some(s) = status else { return false };
        list.state.is_none_or(|want| s.state.state == want)
            && (list.labelled_by.is_empty()
                || s.labelled_by.as_deref().is_some_and(|u| u.contains(list.labelled_by.as_str())))
            && (!list.open_issues || s.open_issues > 0)
    }
}

/// Whether `name` contains `lower` (lower case) ignoring case; ASCII without allocating.
fn name_has(name: &str, lower: &str) -> bool {
    if lower.is_empty() {
        return true;
    }
    if name.is_ascii() && lower.is_ascii() {
        return name.as_bytes().windows(lower.len()).any(|w| w.eq_ignore_ascii_case(lower.as_bytes()));
    }
    name.to_lowercase().contains(lower)
}

/// A filter or an ordering in force on the list, shown as a removable chip above it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chip {
    /// The split filter.
    Split,
    /// The name filter.
    Text,
    /// The workflow-state filter.
    State,
    /// The labelled-by filter.
    LabelledBy,
    /// The open-issues filter.
    OpenIssues,
    /// Model review's error filter (a confusion cell keeps only the frames with such pixels).
    ReviewFilter,
    /// Model review's ordering (worst first, most false positives, ...).
    ReviewOrder,
    /// The alignment ordering (worst aligned first).
    AlignOrder,
}

/// What the user did in the list.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ListAnswer {
    /// The frame clicked.
    pub clicked: Option<usize>,
    /// A chip of model review removed (the list clears its own filters itself).
    pub removed: Option<Chip>,
}

/// What the list shows.
pub struct FrameListView<'a> {
    /// The dataset.
    pub dataset: &'a Dataset,
    /// Dataset indices of the rows, in display order.
    pub visible: &'a [usize],
    /// The frame being edited.
    pub current: Option<usize>,
    /// Scroll the current frame into view (after a jump).
    pub scroll_to_current: bool,
    /// Whether a frame has edits kept in memory.
    pub dirty: &'a dyn Fn(usize) -> bool,
    /// Tags after a frame's name: workflow state, IoU in model review.
    pub tag: &'a dyn Fn(usize) -> String,
    /// Model review's filter and ordering in force, as chips with their text.
    pub review_chips: &'a [(Chip, String)],
}

impl FrameList {
    /// Whether frame `index` with workflow status `status` passes the name, split, state, user and
    /// issue filters.
    pub fn passes(&self, dataset: &Dataset, index: usize, status: Option<&FrameStatus>) -> bool {
        self.matcher().matches(dataset, index, status)
    }

    /// The filters prepared for testing many frames (the name filter lower-cased once).
    pub fn matcher(&self) -> FrameMatcher<'_> {
        FrameMatcher { list: self, text: self.text.to_lowercase() }
    }

    /// The list's own filters in force, as chips with their text.
    pub fn chips(&self) -> Vec<(Chip, String)> {
        let mut chips = Vec::new();
        if let Some(split) = &self.split {
            chips.push((Chip::Split, format!("split {split}")));
        }
        if !self.text.is_empty() {
            chips.push((Chip::Text, format!("name has \"{}\"", self.text)));
        }
        if let Some(state) = self.state {
            chips.push((Chip::State, format!("state {}", state.name())));
        }
        if !self.labelled_by.is_empty() {
            chips.push((Chip::LabelledBy, format!("labelled by {}", self.labelled_by)));
        }
        if self.open_issues {
            chips.push((Chip::OpenIssues, "open issues".into()));
        }
        chips
    }

    /// Removes one of the list's own filters.
    pub fn remove(&mut self, chip: Chip) {
        match chip {
            Chip::Split => self.split = None,
            Chip::Text => self.text.clear(),
            Chip::State => self.state = None,
            Chip::LabelledBy => self.labelled_by.clear(),
            Chip::OpenIssues => self.open_issues = false,
            Chip::ReviewFilter | Chip::ReviewOrder | Chip::AlignOrder => {}
        }
    }

    /// Lays the list out; returns the frame the user clicked and a model-review chip removed.
    pub fn ui(&mut self, ui: &mut egui::Ui, view: &FrameListView<'_>) -> ListAnswer {
        let mut answer = ListAnswer::default();
        let dataset = view.dataset;
        ui.heading(dataset.name());
        ui.label(format!("{}, {} frames", dataset.format().name(), dataset.frames().len()));
        // Wrapped rows and fields sized to the room left: the filters never widen the panel.
        let field_margin = 2.0 * ui.spacing().button_padding.x;
        ui.horizontal_wrapped(|ui| {
            egui::ComboBox::new("split-filter", "split")
                .width(90.0)
                .selected_text(self.split.clone().unwrap_or_else(|| "all splits".into()))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut self.split, None, "all splits");
                    for s in dataset.splits() {
                        ui.selectable_value(&mut self.split, Some(s.clone()), s);
                    }
                });
            let room = (ui.available_width() - field_margin).max(80.0);
            ui.add(egui::TextEdit::singleline(&mut self.text).hint_text("filter names").desired_width(room));
        });
        ui.horizontal_wrapped(|ui| {
            let text = self.state.map_or("all states", FrameState::name);
            egui::ComboBox::new("state-filter", "state").width(90.0).selected_text(text).show_ui(ui, |ui| {
                ui.selectable_value(&mut self.state, None, "all states");
                for s in FrameState::ALL {
                    ui.selectable_value(&mut self.state, Some(s), s.name());
                }
            });
            ui.checkbox(&mut self.open_issues, "open issues");
        });
        let room = (ui.available_width() - field_margin).max(80.0);
        ui.add(egui::TextEdit::singleline(&mut self.labelled_by).hint_text("labelled by").desired_width(room));
        let warnings = dataset.warnings();
        if !warnings.is_empty() {
            let title =
                if warnings.len() == 1 { "1 warning".to_owned() } else { format!("{} warnings", warnings.len()) };
            ui.collapsing(title, |ui| {
                egui::ScrollArea::vertical().id_salt("warnings").max_height(120.0).show(ui, |ui| {
                    for w in warnings {
                        ui.label(w);
                    }
                });
            });
        }
        ui.separator();
        // Every filter and ordering in force shows here, removable: nothing narrows or reorders the
        // list without saying so.
        let mut chips = self.chips();
        chips.extend(view.review_chips.iter().cloned());
        if !chips.is_empty() {
            ui.horizontal_wrapped(|ui| {
                ui.label(format!("{} of {} frames:", view.visible.len(), dataset.frames().len()));
                for (chip, text) in &chips {
                    if ui.small_button(format!("{text} ×")).on_hover_text("Remove this filter").clicked() {
                        match chip {
                            Chip::ReviewFilter | Chip::ReviewOrder | Chip::AlignOrder => answer.removed = Some(*chip),
                            own => self.remove(*own),
                        }
                    }
                }
            });
        }
        if let Some(current) = view.current.filter(|c| !view.visible.contains(c)) {
            ui.label(
                egui::RichText::new(format!("{} is hidden by the filters", dataset.frames()[current].name))
                    .color(Color32::from_rgb(230, 180, 90)),
            );
        }
        let mut clicked = None;
        let row_height = ui.text_style_height(&egui::TextStyle::Body) + 4.0;
        egui::ScrollArea::vertical().id_salt("frame-list").auto_shrink(false).show_rows(
            ui,
            row_height,
            view.visible.len(),
            |ui, range| {
                for &i in &view.visible[range] {
                    let f = &dataset.frames()[i];
                    let dirty = if (view.dirty)(i) { "* " } else { "" };
                    let response = ui
                        .horizontal(|ui| {
                            // Green dot: a label file exists; grey: unlabelled (starts as background).
                            let (dot, _) = ui.allocate_exact_size(Vec2::splat(10.0), Sense::hover());
                            let color =
                                if f.labelled { Color32::from_rgb(90, 200, 90) } else { Color32::from_gray(90) };
                            ui.painter().circle_filled(dot.center(), 4.0, color);
                            let tag = (view.tag)(i);
                            let suffix = format!("  ({}){tag}", f.split);
                            let text = fit_name(ui, dirty, &f.name, &suffix);
                            let button = ui.add(egui::Button::selectable(view.current == Some(i), text).truncate());
                            if button.hovered() {
                                let state = if tag.is_empty() { String::new() } else { format!("\nstate:{tag}") };
                                button.on_hover_text(format!("{}\nsplit: {}{state}", f.name, f.split))
                            } else {
                                button
                            }
                        })
                        .inner;
                    if view.current == Some(i) && view.scroll_to_current {
                        response.scroll_to_me(None);
                    }
                    if response.clicked() {
                        clicked = Some(i);
                    }
                }
            },
        );
        answer.clicked = clicked;
        answer
    }
}

/// `name` shortened in the middle to `keep` characters (an ellipsis replaces the rest), so that
/// names that differ only at the end (frame numbers of one recording) stay told apart.
pub fn elide_middle(name: &str, keep: usize) -> String {
    let chars: Vec<char> = name.chars().collect();
    if chars.len() <= keep {
        return name.to_owned();
    }
    if keep <= 1 {
        return "…".into();
    }
    // The distinguishing end gets the larger share.
    let tail = (keep - 1).div_ceil(2).max(1);
    let head = keep - 1 - tail;
    let mut out: String = chars[..head].iter().collect();
    out.push('…');
    out.extend(&chars[chars.len() - tail..]);
    out
}

/// The row text `dirty name suffix`, with the name shortened in the middle until the row fits the
/// available width (the split and the state tag stay whole).
fn fit_name(ui: &egui::Ui, dirty: &str, name: &str, suffix: &str) -> String {
    // The selectable button's own padding on both sides.
    let available = ui.available_width() - 2.0 * ui.spacing().button_padding.x;
    let width_of = |text: &str| {
        egui::WidgetText::from(text)
            .into_galley(ui, Some(egui::TextWrapMode::Extend), f32::INFINITY, egui::TextStyle::Button)
            .size()
            .x
    };
    let full = format!("{dirty}{name}{suffix}");
    let len = name.chars().count();
    if len == 0 || width_of(&full) <= available {
        return full;
    }
    // The longest kept length that fits: widths grow with it, so a binary search. At least a few
    // characters of the name stay (a long state tag is cut at the end by the button instead).
    let (mut lo, mut hi) = (len.min(12), len);
    while lo < hi {
        let mid = (lo + hi).div_ceil(2);
        if width_of(&format!("{dirty}{}{suffix}", elide_middle(name, mid))) <= available {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    format!("{dirty}{}{suffix}", elide_middle(name, lo))
}

/// The workflow tag of a frame in the list: " [state changed !issues]", or nothing before the
/// statuses are read.
pub fn state_tag(status: Option<&FrameStatus>) -> String {
    match status {
        None => String::new(),
        Some(s) if s.damaged.is_some() => " [damaged review]".into(),
        Some(s) => {
            let changed = if s.state.changed_after_verification { " changed" } else { "" };
            let issues = if s.open_issues > 0 { format!(" !{}", s.open_issues) } else { String::new() };
            format!(" [{}{changed}{issues}]", s.state.state)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::synth::{SynthOptions, generate};
    use crate::workflow::EffectiveState;

    fn status(state: FrameState, by: Option<&str>, issues: usize) -> FrameStatus {
        FrameStatus {
            state: EffectiveState { state, changed_after_verification: false },
            open_issues: issues,
            labelled_by: by.map(str::to_owned),
            rejected_by: Vec::new(),
            since: None,
            damaged: None,
        }
    }

    #[test]
    fn names_are_shortened_in_the_middle_keeping_the_distinguishing_end() {
        let a = "90_synth1_rect_rgb_frame000017";
        let b = "90_synth1_rect_rgb_frame000018";
        assert_eq!(elide_middle(a, 40), a, "a name that fits stays whole");
        let (ea, eb) = (elide_middle(a, 15), elide_middle(b, 15));
        assert_eq!(ea.chars().count(), 15);
        assert_ne!(ea, eb, "names that differ at the end stay told apart");
        assert!(ea.starts_with("90_synt") && ea.contains('…') && ea.ends_with("0017"), "{ea}");
        assert_eq!(elide_middle(a, 1), "…");
        assert_eq!(elide_middle("ab…cd", 3), "a…d", "characters, not bytes");
    }

    #[test]
    fn filters_combine_and_need_a_status_only_for_workflow_filters() {
        let dir = tempfile::tempdir().unwrap();
        generate(dir.path(), &SynthOptions { frames: 4, width: 16, height: 16, seed: 1 }).unwrap();
        let d = Dataset::open(dir.path()).unwrap();
        let mut list = FrameList::default();
        assert!((0..4).all(|i| list.passes(&d, i, None)), "no filter: everything, statuses or not");
        list.split = Some("test".into());
        assert_eq!((0..4).filter(|&i| list.passes(&d, i, None)).count(), 1);
        list.split = None;
        list.labelled_by = "ann".into();
        assert!(!list.passes(&d, 0, None), "a workflow filter needs the status");
        assert!(list.passes(&d, 0, Some(&status(FrameState::Submitted, Some("anna"), 0))));
        list.open_issues = true;
        assert!(!list.passes(&d, 0, Some(&status(FrameState::Submitted, Some("anna"), 0))));
        assert!(list.passes(&d, 0, Some(&status(FrameState::NeedsRelabel, Some("anna"), 2))));
        list.state = Some(FrameState::Verified);
        assert!(!list.passes(&d, 0, Some(&status(FrameState::NeedsRelabel, Some("anna"), 2))));
        assert_eq!(state_tag(Some(&status(FrameState::NeedsRelabel, None, 1))), " [needs_relabel !1]");
    }
}
