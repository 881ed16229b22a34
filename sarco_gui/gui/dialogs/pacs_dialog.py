"""Send to PACS: where to (host:port, the PACS's AE title, ours) and whether to de-identify.

The values are kept between runs in the app's settings (``QSettings``, group ``pacs``): a
hospital has one PACS, and typing its address every time is where typos come from."""

from __future__ import annotations

from PySide6.QtCore import QSettings
from PySide6.QtWidgets import (
    QCheckBox,
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QLineEdit,
    QVBoxLayout,
    QWidget,
)

__all__ = ["PacsDialog"]


class PacsDialog(QDialog):
    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle("Send to PACS")
        st = QSettings()
        self.address = QLineEdit(str(st.value("pacs/address", "")))
        self.address.setPlaceholderText("host:port, e.g. pacs.hospital.local:104")
        self.aet = QLineEdit(str(st.value("pacs/aet", "")))
        self.aet.setPlaceholderText("the PACS's AE title")
        self.calling = QLineEdit(str(st.value("pacs/calling_aet", "")))
        self.calling.setPlaceholderText("ours (default SARCO_GUI)")
        self.deid = QCheckBox("De-identify (DICOM PS3.15 basic profile)")
        self.deid.setChecked(st.value("pacs/deidentify", "false") == "true")
        form = QFormLayout()
        form.addRow("PACS address", self.address)
        form.addRow("Called AE title", self.aet)
        form.addRow("Calling AE title", self.calling)
        form.addRow("", self.deid)
        note = QLabel("A C-ECHO checks the PACS first; then every file of the session's DICOM "
                      "export is stored (C-STORE). TLS: use 'sarco send --tls-…'.")
        note.setWordWrap(True)
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok
                                   | QDialogButtonBox.StandardButton.Cancel)
        buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Send")
        buttons.accepted.connect(self._accept)
        buttons.rejected.connect(self.reject)
        lay = QVBoxLayout(self)
        lay.addLayout(form)
        lay.addWidget(note)
        lay.addWidget(buttons)

    def values(self) -> tuple[str, str, str, bool]:
        return (self.address.text().strip(), self.aet.text().strip(),
                self.calling.text().strip(), self.deid.isChecked())

    def _accept(self) -> None:
        st = QSettings()
        a, aet, calling, deid = self.values()
        st.setValue("pacs/address", a)
        st.setValue("pacs/aet", aet)
        st.setValue("pacs/calling_aet", calling)
        st.setValue("pacs/deidentify", "true" if deid else "false")
        self.accept()
