"""A real Orthanc for the PACS tests: Debian's ``orthanc`` package run as a plain process with
its own JSON configuration in a temporary folder, listening on free ports (DICOM and HTTP),
stopped by its PID. Its REST API reads back what was stored.

Orthanc binds every interface, so it is used on loopback only; ``RemoteAccessAllowed`` is off.
When Orthanc is not installed the tests that need it skip with the reason — unless
``SARCO_REQUIRE_DICOM_TOOLS=1`` (set by ``installer/setup.sh test``, which installs it): then
its absence is a failure, never a silent skip.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

ORTHANC = shutil.which("Orthanc") or ("/usr/sbin/Orthanc" if os.path.exists("/usr/sbin/Orthanc")
                                      else None)
REQUIRED = os.environ.get("SARCO_REQUIRE_DICOM_TOOLS") == "1"


def need(tool: str | None, name: str, package: str) -> str:
    """The tool's path, or skip (fail when the tools are required) with the reason."""
    if tool:
        return tool
    why = (f"{name} is not installed (Debian package {package}; 'bash installer/setup.sh "
           "test' installs it)")
    if REQUIRED:
        pytest.fail(why + " but SARCO_REQUIRE_DICOM_TOOLS=1")
    pytest.skip(why)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Orthanc:
    """One Orthanc process; ``start()`` returns when its HTTP API answers."""

    def __init__(self, folder: Path, aet: str = "ORTHANCTEST", *, lua: str | None = None,
                 tls: dict | None = None, **options) -> None:
        self.folder, self.aet = Path(folder), aet
        self.dicom_port, self.http_port = free_port(), free_port()
        self.proc: subprocess.Popen | None = None
        cfg = {
            "Name": "sarco-test", "DicomAet": aet, "DicomPort": self.dicom_port,
            "HttpPort": self.http_port, "RemoteAccessAllowed": False,
            "AuthenticationEnabled": False, "StorageDirectory": str(self.folder / "db"),
            "IndexDirectory": str(self.folder / "db"), "DicomCheckCalledAet": True,
            "DicomAlwaysAllowEcho": True, "DicomAlwaysAllowStore": True,
            "DicomCheckModalityHost": False, "Plugins": [], "SaveJobs": False,
            "ConcurrentJobs": 1, "HttpThreadsCount": 4, "DicomThreadsCount": 2,
            "DicomScpTimeout": 10, "StableAge": 1, "OverwriteInstances": True,
        }
        if lua is not None:
            (self.folder / "filter.lua").write_text(lua, encoding="utf-8")
            cfg["LuaScripts"] = [str(self.folder / "filter.lua")]
        if tls is not None:
            cfg.update({"DicomTlsEnabled": True, **tls})
        cfg.update(options)
        self.config = self.folder / "orthanc.json"
        self.config.write_text(json.dumps(cfg, indent=2), encoding="utf-8")

    def start(self, timeout: float = 20.0) -> Orthanc:
        log = open(self.folder / "orthanc.log", "wb")  # noqa: SIM115 - kept for the process
        self.proc = subprocess.Popen([need(ORTHANC, "Orthanc", "orthanc"), str(self.config)],
                                     stdout=log, stderr=subprocess.STDOUT,
                                     cwd=self.folder, start_new_session=True)
        log.close()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"Orthanc exited with {self.proc.returncode}: "
                                   f"{(self.folder / 'orthanc.log').read_text()[-2000:]}")
            try:
                self.get("/system")
                if self._dicom_listening():
                    return self
            except (OSError, urllib.error.URLError):
                pass
            time.sleep(0.05)
        self.stop()
        raise RuntimeError("Orthanc did not answer within "
                           f"{timeout:g} s: {(self.folder / 'orthanc.log').read_text()[-2000:]}")

    def _dicom_listening(self) -> bool:
        try:
            with socket.create_connection(("127.0.0.1", self.dicom_port), timeout=0.5):
                return True
        except OSError:
            return False

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        # Its storage is a throw-away folder: killed at once (a SIGTERM shutdown waits about
        # 2.3 s for its HTTP threads, per server, idle time of the suite)
        os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)

    # --- the REST API ------------------------------------------------------------------------
    def url(self, path: str) -> str:
        return f"http://127.0.0.1:{self.http_port}{path}"

    def get(self, path: str):
        with urllib.request.urlopen(self.url(path), timeout=10) as r:
            body = r.read()
        return json.loads(body) if body[:1] in (b"{", b"[") else body

    def get_bytes(self, path: str) -> bytes:
        with urllib.request.urlopen(self.url(path), timeout=30) as r:
            return r.read()

    def delete_all(self) -> None:
        for pid in self.get("/patients"):
            req = urllib.request.Request(self.url(f"/patients/{pid}"), method="DELETE")
            urllib.request.urlopen(req, timeout=10).close()

    def instance(self, sop_instance_uid: str) -> str | None:
        """Orthanc's id of the instance with this SOP Instance UID, or None."""
        req = urllib.request.Request(
            self.url("/tools/lookup"), data=sop_instance_uid.encode(), method="POST")
        with urllib.request.urlopen(req, timeout=10) as r:
            found = json.loads(r.read())
        ids = [f["ID"] for f in found if f.get("Type") == "Instance"]
        return ids[0] if ids else None
