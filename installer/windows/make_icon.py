"""Make installer/windows/sarco_gui.ico (the Windows executables' icon) from the app's SVG icon.

    QT_QPA_PLATFORM=offscreen .venv/bin/python installer/windows/make_icon.py

Qt draws resources/icons/sarco_gui.svg at 256 × 256, Pillow writes the sizes Windows uses
(16 … 256 px) into one .ico. Run again after the SVG changes, and commit the result.
"""

import io
import sys
from pathlib import Path

from PIL import Image
from PySide6.QtCore import QBuffer, QIODevice
from PySide6.QtGui import QGuiApplication, QIcon

ROOT = Path(__file__).resolve().parents[2]
SVG = ROOT / "resources" / "icons" / "sarco_gui.svg"
ICO = Path(__file__).with_name("sarco_gui.ico")
SIZES = [(n, n) for n in (16, 24, 32, 48, 64, 128, 256)]


def main() -> int:
    app = QGuiApplication(sys.argv[:1])  # noqa: F841 - Qt draws only with an application
    pix = QIcon(str(SVG)).pixmap(256, 256)
    if pix.isNull():
        print(f"make_icon: Qt cannot draw {SVG}", file=sys.stderr)
        return 1
    buf = QBuffer()
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    pix.save(buf, "PNG")
    Image.open(io.BytesIO(bytes(buf.data()))).convert("RGBA").save(ICO, sizes=SIZES)
    print(f"make_icon: wrote {ICO}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
