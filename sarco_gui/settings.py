"""What the desktop app remembers between runs: the operator's scan settings and folders.

A small TOML file in the user's configuration directory (``settings.toml``)::

    [scan]
    force_setpoint_n = 2.5
    theta_step_deg = 0.5
    mode = "continuous"

    [capture]
    angles_deg = [-40, -30, -20, -10, 0, 10, 20, 30]

    [fit]
    n_arcs = 2

    [devices]
    phantom = "bean-curd"

    [gui]
    sessions_dir = "/data/sarco/sessions"
    operator = "op1"

Layering, lowest first: the built-in defaults, this file, a ``--config FILE`` given on the
command line, then the command line's own options (``--sessions-dir``). Values are checked exactly
like a configuration file (:func:`sarco_gui.config.with_overrides`), so a hand-edited mistake gives
a one-line error naming the file and key instead of silently falling back.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import platformdirs
import tomli_w

from sarco_gui.config import Config, as_toml, with_overrides
from sarco_gui.errors import ConfigError

__all__ = ["SAVED", "UserSettings", "default_settings_path", "load_settings", "save_settings"]

# The settings the GUI offers and saves, per configuration section.
SAVED: dict[str, tuple[str, ...]] = {
    "scan": ("force_setpoint_n", "theta_step_deg", "mode"),
    "capture": ("angles_deg",),
    "fit": ("n_arcs",),
    "devices": ("phantom",),
}


def default_settings_path() -> Path:
    return Path(platformdirs.user_config_dir("sarco_gui", appauthor=False)) / "settings.toml"


@dataclass(frozen=True)
class UserSettings:
    overrides: dict  # {"scan": {...}, ...}: only keys listed in SAVED
    sessions_dir: Path | None = None
    operator: str = ""

    def apply(self, config: Config, where: str = "settings") -> Config:
        return with_overrides(config, self.overrides, where)


def load_settings(path: Path) -> UserSettings:
    """The saved settings; none saved yet gives empty settings.

    Raises
    ------
    ConfigError
        Unreadable file, TOML syntax error, unknown key or a value of the wrong type.
    """
    path = Path(path)
    if not path.exists():
        return UserSettings({})
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    gui = table.pop("gui", {})
    if not isinstance(gui, dict):
        raise ConfigError(f"{path}: [gui] must be a section")
    unknown = sorted(set(gui) - {"sessions_dir", "operator"})
    if unknown:
        raise ConfigError(f"{path}: [gui] unknown setting {unknown[0]!r}")
    for name, keys in table.items():
        allowed = SAVED.get(name)
        if allowed is None or not isinstance(keys, dict):
            raise ConfigError(f"{path}: [{name}] is not a saved setting "
                              f"(saved: {', '.join(['gui', *SAVED])})")
        bad = sorted(set(keys) - set(allowed))
        if bad:
            raise ConfigError(f"{path}: [{name}] unknown setting {bad[0]!r} "
                              f"(saved: {', '.join(allowed)})")
    settings = UserSettings(table, _text_path(gui.get("sessions_dir"), path),
                            _text(gui.get("operator", ""), path, "operator"))
    settings.apply(Config(), str(path))  # check every value now, not at the first scan
    return settings


def _text(value, path: Path, key: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{path}: [gui] {key} must be text, got {value!r}")
    return value


def _text_path(value, path: Path) -> Path | None:
    if value is None or value == "":
        return None
    return Path(_text(value, path, "sessions_dir")).expanduser()


def save_settings(path: Path, config: Config, *, sessions_dir: Path | None,
                  operator: str = "") -> UserSettings:
    """Save the GUI's settings from ``config`` (atomically: a crash leaves the old file)."""
    table: dict = {}
    for name, keys in SAVED.items():
        section = getattr(config, name)
        table[name] = {k: as_toml(getattr(section, k)) for k in keys}
    gui: dict = {"operator": operator}
    if sessions_dir is not None:
        gui["sessions_dir"] = str(sessions_dir)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    with open(part, "wb") as f:
        tomli_w.dump({**table, "gui": gui}, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(part, path)
    return UserSettings(table, sessions_dir, operator)
