"""Opens an FMU in fmpy's GUI (PySide6, Qt's offscreen platform: no display needed) as a user would, presses
Simulate, and prints as JSON what the window shows: the model picture's size, the model info, the variables' units
and descriptions as the variables table shows them, and the last simulated value of each plotted variable. With a
second argument it also saves a screenshot of the window there (PNG).

    python fmpy_gui_probe.py FMU [SCREENSHOT]
"""

from __future__ import annotations

import json
import os
import sys

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
# QtWebEngine's Chromium refuses to run as root without it.
os.environ.setdefault("QTWEBENGINE_CHROMIUM_FLAGS", "--no-sandbox")

from PySide6.QtCore import Qt, QTimer  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

# The longest the simulation may take before the probe gives up, in ms.
TIMEOUT_MS = 60_000


def main():
    if len(sys.argv) not in (2, 3) or not os.path.isfile(sys.argv[1]):
        sys.exit("usage: python fmpy_gui_probe.py FMU [SCREENSHOT] (FMU: an existing .fmu file)")
    app = QApplication(sys.argv[:1])
    from fmpy.gui.MainWindow import MainWindow

    window = MainWindow()
    window.resize(1200, 800)
    window.load(sys.argv[1])
    model = window.ui.tableView.model()
    columns = {model.headerData(c, Qt.Orientation.Horizontal): c for c in range(model.columnCount())}
    shown = {}
    for row in range(model.rowCount()):
        cell = lambda name: model.data(model.index(row, columns[name]))  # noqa: E731
        shown[cell("Name")] = {"unit": cell("Unit"), "description": cell("Description")}
    picture = window.ui.modelImageLabel.pixmap()
    report = {
        "picture": None if picture is None or picture.isNull() else [picture.width(), picture.height()],
        "model_name": window.ui.modelNameLabel.text() if hasattr(window.ui, "modelNameLabel") else None,
        "variables": shown,
    }
    if len(sys.argv) == 3:
        window.grab().save(sys.argv[2])

    def finished():
        result = window.result
        report["simulated"] = {name: float(result[name][-1]) for name in result.dtype.names if name != "time"}
        report["stop_time"] = float(result["time"][-1])
        print(json.dumps(report))
        app.quit()

    waited = [0]

    def poll():
        # The window's own slot drops its simulation thread when the run ends and keeps the result; the run may
        # end before any connection made here could catch the thread's signal, so the probe looks every 100 ms.
        if window.simulationThread is None and window.result is not None:
            finished()
        elif waited[0] >= TIMEOUT_MS:
            print(json.dumps({**report, "simulated": "timed out"}))
            app.quit()
        else:
            waited[0] += 100
            QTimer.singleShot(100, poll)

    window.stopTimeLineEdit.setText("20")
    window.startSimulation()
    QTimer.singleShot(100, poll)
    app.exec()


if __name__ == "__main__":
    main()
