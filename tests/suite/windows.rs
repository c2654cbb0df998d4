//! egui_kittest tests of the tool windows (issue #31): they open below the menu and never over
//! each other's title, Esc closes the one in use, Export says how many frames it will write before
//! it is pressed, and the path dialog chooses on a double-click.

use crate::common::gui::*;

use egui::{Key, Modifiers, Pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use rgbt_label::app::WorkbenchApp;
use rgbt_label::workflow::Role;

/// The title bar of the window with this title.
fn title_rect(h: &Harness<'_, WorkbenchApp>, title: &str) -> egui::Rect {
    h.get_by_label(title).rect()
}

/// A double-click as a person makes one: the four button events 50 ms apart (kittest's own steps
/// are 250 ms, longer than egui's double-click delay).
fn double_click_at(h: &mut Harness<'_, WorkbenchApp>, pos: Pos2) {
    h.hover_at(pos);
    h.run_steps(1);
    let mut time = h.ctx.input(|i| i.time);
    for pressed in [true, false, true, false] {
        time += 0.05;
        let input = h.input_mut();
        input.time = Some(time);
        input.events.push(egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: Modifiers::NONE,
        });
        h.step();
    }
    h.run_steps(2);
}

#[test]
fn windows_open_below_the_menu_and_not_over_each_others_title() {
    let f = fixture();
    store_predictions(&f);
    let mut h = harness_as(&f, "vera", Role::Verifier);
    let menu_bottom = h.get_by_label("File").rect().bottom();
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    h.run_steps(2);
    h.key_press_modifiers(Modifiers::COMMAND, Key::I);
    h.run_steps(2);
    let export = title_rect(&h, "Export labels");
    let import = title_rect(&h, "Import labels");
    assert!(export.top() >= menu_bottom && import.top() >= menu_bottom, "{export:?} {import:?} below {menu_bottom}");
    assert!(
        (export.top() - import.top()).abs() >= 20.0,
        "the second window opens one title bar lower: {export:?} {import:?}"
    );
}

#[test]
fn esc_closes_the_window_in_use_and_then_works_on_the_panes_again() {
    let f = fixture();
    let mut h = harness(&f);
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    h.run_steps(2);
    assert!(h.state().interchange.export_open);
    assert_eq!(h.state().focused_window(), Some("Export labels"), "a window opened by its key has the attention");
    h.key_press(Key::Escape);
    h.run_steps(2);
    assert!(!h.state().interchange.export_open, "Esc closed it");
    // Opened, then a click on a pane: Esc is the pane's again (it cancels a polygon) and the
    // window stays.
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    h.run_steps(2);
    click_image(&mut h, "RGB pane", 10.0, 10.0);
    assert_eq!(h.state().focused_window(), None);
    h.key_press(Key::Escape);
    h.run_steps(2);
    assert!(h.state().interchange.export_open, "Esc after a click on a pane leaves the window open");
    // A click inside the window gives it the attention back.
    let inside = title_rect(&h, "Export labels").center();
    h.hover_at(inside);
    h.drag_at(inside);
    h.run_steps(1);
    h.drop_at(inside);
    h.run_steps(2);
    assert_eq!(h.state().focused_window(), Some("Export labels"));
    h.key_press(Key::Escape);
    h.run_steps(2);
    assert!(!h.state().interchange.export_open);
}

#[test]
fn export_says_how_many_frames_it_will_write_and_is_disabled_for_none() {
    use rgbt_label::workflow::FrameState;
    let f = fixture();
    let mut h = harness(&f);
    h.key_press_modifiers(Modifiers::COMMAND, Key::E);
    h.run_steps(2);
    h.state_mut().interchange.destination = f._dir.path().join("out").display().to_string();
    h.state_mut().interchange.only = None;
    h.run_steps(2);
    assert!(h.query_by_label("Will write 3 frame(s)").is_some());
    assert!(!h.get_by_label("Export").accesskit_node().is_disabled());
    // No frame is verified: the window says so and the button is off.
    h.state_mut().interchange.only = Some(FrameState::Verified);
    h.run_steps(2);
    assert_eq!(h.state().export_count(), Some(0));
    assert!(h.query_by_label_contains("No frame matches").is_some());
    assert!(h.get_by_label("Export").accesskit_node().is_disabled());
}

#[test]
fn the_path_dialog_chooses_a_folder_on_a_double_click() {
    let f = fixture();
    let second = small_dataset(&f, "second_dataset", 2, 3);
    let mut h = harness(&f);
    h.key_press_modifiers(Modifiers::COMMAND, Key::O);
    h.run_steps(2);
    h.state_mut().path_dialog_mut().unwrap().text = format!("{}/", f._dir.path().display());
    h.run_steps(2);
    let entry = h.get_by_label("second_dataset/").rect().center();
    double_click_at(&mut h, entry);
    assert!(h.state_mut().path_dialog_mut().is_none(), "the double-click chose the folder");
    assert_eq!(h.state().workbench().unwrap().dataset().root(), second.as_path());
}

#[test]
fn the_statistics_window_counts_the_labels_in_the_background() {
    let f = fixture();
    let mut h = harness(&f);
    h.key_press(Key::F4);
    h.run_steps(1);
    // The window is up at once with a spinner; the labels are counted off the UI thread.
    assert!(h.query_by_label("Statistics").is_some());
    assert!(h.state().statistics().is_none());
    h.state_mut().wait_for_statistics();
    h.run_steps(2);
    assert!(h.query_by_label("Counting every label's classes…").is_none());
    let labelled = h.state().workbench().unwrap().dataset().frames().iter().filter(|f| f.labelled).count();
    assert_eq!(h.state().statistics().unwrap().groups["all"].frames, labelled);
    assert!(
        h.query_by_label_contains(&format!("Pixel share per class ({labelled} labelled frames")).is_some(),
        "the counts are shown"
    );
}
