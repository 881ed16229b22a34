"""Settings with units, saved between runs, layered under --config and --sessions-dir."""

import pytest
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QDialogButtonBox

from sarco_gui.app import parse_gui_args
from sarco_gui.config import Config, load_config
from sarco_gui.errors import ConfigError
from sarco_gui.gui.dialogs.settings import parse_angles
from sarco_gui.gui.windows.main_window import MainWindow
from sarco_gui.settings import load_settings


def _win(qtbot, tmp_path, *extra):
    opts = parse_gui_args(["--settings", str(tmp_path / "settings.toml"), *extra])
    settings = load_settings(opts.settings)
    cfg = load_config(opts.config, base=settings.apply(Config()))
    win = MainWindow(cfg, opts, settings)
    qtbot.addWidget(win)
    return win


def test_settings_are_saved_and_come_back_next_run(qtbot, tmp_path):
    win = _win(qtbot, tmp_path)
    win.operator.setText("op7")
    dlg = win.open_settings()
    dlg.force.setValue(3.2)
    dlg.step.setValue(1.0)
    dlg.mode.setCurrentIndex(dlg.mode.findData("stepwise"))
    dlg.angles.setText("-30, −20, -10, 0, 10")
    dlg.arcs.setValue(3)
    dlg.phantom.setCurrentIndex(dlg.phantom.findData("thigh"))
    dlg.sessions.setText(str(tmp_path / "my sessions"))
    dlg.accept()
    assert win.config.scan.force_setpoint_n == pytest.approx(3.2)
    # the view model has the new settings, and the 3D view's colour key follows it
    assert win.model.config is win.config and win.model.config.fit.n_arcs == 3
    win.redraw_all()
    assert win.cloud_panel.view.angles_deg == (-30.0, -20.0, -10.0, 0.0, 10.0)

    again = _win(qtbot, tmp_path)  # the next run
    c = again.config
    assert (c.scan.force_setpoint_n, c.scan.theta_step_deg, c.scan.mode) == (3.2, 1.0,
                                                                            "stepwise")
    assert c.capture.angles_deg == (-30.0, -20.0, -10.0, 0.0, 10.0)
    assert (c.fit.n_arcs, c.devices.phantom) == (3, "thigh")
    assert again.sessions_dir == tmp_path / "my sessions"
    assert again.operator.text() == "op7"
    # the command line still wins
    cli = _win(qtbot, tmp_path, "--sessions-dir", str(tmp_path / "cli"))
    assert cli.sessions_dir == tmp_path / "cli"
    toml = tmp_path / "site.toml"
    toml.write_text("[scan]\nforce_setpoint_n = 2.0\n")
    cfg = _win(qtbot, tmp_path, "--config", str(toml)).config
    assert cfg.scan.force_setpoint_n == 2.0 and cfg.scan.mode == "stepwise"


def test_bad_values_stay_in_the_dialog_with_a_reason(qtbot, tmp_path):
    win = _win(qtbot, tmp_path)
    dlg = win.open_settings()
    dlg.angles.setText("-40, ten, 0")
    dlg.accept()
    assert dlg.isVisible() and "'ten' is not a number" in dlg.error.text()
    assert not (tmp_path / "settings.toml").exists()


def test_a_damaged_settings_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "settings.toml"
    bad.write_text("[scan]\nforce_setpoint_n = 'high'\n")
    with pytest.raises(ConfigError, match=r"settings.toml.*force_setpoint_n: expected a number"):
        load_settings(bad)
    bad.write_text("[scan]\nhard_limit = 1\n")
    with pytest.raises(ConfigError, match="unknown setting 'hard_limit'"):
        load_settings(bad)
    bad.write_text("[scan\n")
    with pytest.raises(ConfigError, match="settings.toml"):
        load_settings(bad)


def test_parse_angles():
    assert parse_angles("-40 −30, -20°") == [-40.0, -30.0, -20.0]
    with pytest.raises(ConfigError, match="at least one"):
        parse_angles("  ")


def _range(config, key: str) -> str:
    """The allowed range the configuration declares for ``key``, as the dialog shows it."""
    from sarco_gui.config import limits  # noqa: PLC0415

    return limits(config, key).text


def _type(qtbot, field, text):
    """Replace what a field holds by typing, as a user does (select all, type)."""
    field.setFocus()
    qtbot.keyClick(field, Qt.Key.Key_A, Qt.KeyboardModifier.ControlModifier)
    qtbot.keyClicks(field, text)


def _save(qtbot, dlg):
    """Click the dialog's Save button."""
    box = dlg.findChild(QDialogButtonBox)
    qtbot.mouseClick(box.button(QDialogButtonBox.StandardButton.Save), Qt.MouseButton.LeftButton)


def test_out_of_range_numbers_are_refused_never_clamped(qtbot, tmp_path):
    win = _win(qtbot, tmp_path)
    dlg = win.open_settings()
    qtbot.waitExposed(dlg)
    _type(qtbot, dlg.force, "50")
    _save(qtbot, dlg)
    # refused: the dialog stays, nothing is saved, 50 did not become 5.00
    assert dlg.isVisible() and not (tmp_path / "settings.toml").exists()
    assert win.config.scan.force_setpoint_n == 2.5
    assert dlg.force.text() == "50"
    rng = _range(win.config, "scan.force_setpoint_n")
    assert "Force set point" in dlg.error.text() and rng in dlg.error.text()
    assert dlg.error.isVisible()

    _type(qtbot, dlg.force, "-1")
    assert dlg.force.text() == "-1" and rng in dlg.error.text()  # said as it is typed
    _save(qtbot, dlg)
    assert dlg.isVisible() and win.config.scan.force_setpoint_n == 2.5
    assert "Force set point" in dlg.error.text()

    _type(qtbot, dlg.force, "3")  # corrected: the message goes at once
    assert dlg.error.text() == ""
    _save(qtbot, dlg)
    assert not dlg.isVisible() and win.config.scan.force_setpoint_n == 3.0
    assert (tmp_path / "settings.toml").exists()


@pytest.mark.parametrize("field,key,bad,good,name", [
    ("step", "scan.theta_step_deg", "10", "1", "θ step"),
    ("step", "scan.theta_step_deg", "0", "0.25", "θ step"),
    ("arcs", "fit.n_arcs", "9", "4", "Number of arcs"),
    ("arcs", "fit.n_arcs", "0", "1", "Number of arcs"),
])
def test_every_number_is_refused_out_of_range_and_accepted_corrected(qtbot, tmp_path, field,
                                                                      key, bad, good, name):
    win = _win(qtbot, tmp_path)
    dlg = win.open_settings()
    qtbot.waitExposed(dlg)
    edit = getattr(dlg, field)
    before = win.config
    _type(qtbot, edit, bad)
    _save(qtbot, dlg)
    assert dlg.isVisible() and win.config == before
    assert name in dlg.error.text() and _range(before, key) in dlg.error.text()
    _type(qtbot, edit, good)
    assert dlg.error.text() == ""
    _save(qtbot, dlg)
    assert not dlg.isVisible()
    section, attr = key.split(".")
    assert getattr(getattr(win.config, section), attr) == float(good)


def test_each_number_shows_its_range_from_the_configuration(qtbot, tmp_path):
    win = _win(qtbot, tmp_path)
    dlg = win.open_settings()
    qtbot.waitExposed(dlg)
    for edit, key in ((dlg.force, "scan.force_setpoint_n"), (dlg.step, "scan.theta_step_deg"),
                      (dlg.arcs, "fit.n_arcs")):
        text = _range(win.config, key)
        assert edit.range_label.isVisible() and edit.range_label.text() == text
        assert text in edit.toolTip()  # the tooltip says the same range
    assert dlg.force.range_label.text() == "0.5 – under 6 N"  # under the 6 N soft limit
    # a site's own soft limit moves the range, the label and the check with it
    toml = tmp_path / "site.toml"
    toml.write_text("[scan]\nforce_soft_limit_n = 4.0\n")
    dlg2 = _win(qtbot, tmp_path, "--config", str(toml)).open_settings()
    assert dlg2.force.range_label.text() == "0.5 – under 4 N"
    _type(qtbot, dlg2.force, "4.5")
    assert "0.5 – under 4 N" in dlg2.error.text()
