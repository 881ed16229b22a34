"""Settings with units, saved between runs, layered under --config and --sessions-dir."""

import pytest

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
    assert dlg.force.suffix() == " N" and dlg.step.suffix() == " °"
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
