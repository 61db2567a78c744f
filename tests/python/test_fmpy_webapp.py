"""The FMUs as a person sees them in fmpy's web app (`python -m fmpy.webapp FMU`, dash): what can be checked
without eyes. The app serves each FMI 2.0 archive's model.png (the drawing of the model), lists the parameters with
the units the description gives them, and simulates the FMU when its Simulate button is pressed: the callback's
figure holds the trajectory, checked against the model's reference figures (docs/model.md: x(20) = 14.27733 m
in the paper's scenario)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import REPO_ROOT, fmu_path

pytest.importorskip("dash", reason="fmpy's web app needs dash (tests/python/requirements.txt pins it)")
pytest.importorskip("dash_bootstrap_components", reason="fmpy's web app needs dash-bootstrap-components")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=30) as response:
        assert response.status == 200, url
        return response.read()


def post(url: str, payload: dict) -> dict:
    request = urllib.request.Request(url, data=json.dumps(payload).encode(), method="POST",
                                     headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=120) as response:
        return json.loads(response.read())


@pytest.fixture(scope="module")
def webapp(tmp_path_factory):
    """fmpy's web app serving Segway.fmu on a free local port; its URL."""
    port = free_port()
    log = tmp_path_factory.mktemp("webapp") / "webapp.log"
    with open(log, "w") as out:
        app = subprocess.Popen([sys.executable, "-m", "fmpy.webapp", str(fmu_path("Segway")), "--port", str(port)],
                               stdout=out, stderr=subprocess.STDOUT, cwd=log.parent, env=dict(os.environ))
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                get(url + "/_dash-layout")
                break
            except OSError:
                if app.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(f"fmpy's web app did not start:\n{log.read_text()}", pytrace=False)
                time.sleep(0.2)
        yield url
    finally:
        app.terminate()
        app.wait(timeout=30)


def components(node, found=None) -> list[dict]:
    """Every component of a dash layout, depth first."""
    found = [] if found is None else found
    if isinstance(node, dict):
        if "type" in node and "props" in node:
            found.append(node)
        for value in node.values():
            components(value, found)
    elif isinstance(node, list):
        for value in node:
            components(value, found)
    return found


def test_the_web_app_serves_the_drawing_of_the_model_as_its_picture(webapp):
    assert get(webapp + "/model.png") == (REPO_ROOT / "docs" / "model.png").read_bytes()
    assert b"<html" in get(webapp + "/").lower()


def test_the_web_app_lists_the_parameters_with_their_units_and_simulates_the_paper_scenario(webapp):
    layout = components(json.loads(get(webapp + "/_dash-layout")))
    # Each parameter is a row of the page: its name (a Label) beside its value and unit (an InputGroup).
    shown = {}
    for row in (c for c in layout if c["type"] == "Row"):
        inner = components(row["props"]["children"])
        labels = [c["props"]["children"] for c in inner if c["type"] == "Label"]
        units = [c["props"]["children"] for c in inner if c["type"] == "InputGroupText"]
        if len(labels) == 1 and len(units) == 1:
            shown[labels[0]] = units[0]
    assert shown["theta_i"] == "rad" and shown["t_hold"] == "s" and shown["rod_mass"] == "kg", shown
    inputs = {c["props"]["id"]: c["props"].get("value") for c in layout if c["type"] == "Input"}
    # Press Simulate with the values the page shows, as the browser would send them.
    (simulate,) = [d for d in json.loads(get(webapp + "/_dash-dependencies")) if d["output"] == "result-col.children"]
    state = [{"id": s["id"], "property": s["property"], "value": inputs[s["id"]]} for s in simulate["state"]]
    answer = post(webapp + "/_dash-update-component", {
        "output": "result-col.children", "outputs": {"id": "result-col", "property": "children"},
        "inputs": [{"id": "simulate-button", "property": "n_clicks", "value": 1}], "state": state,
        "changedPropIds": ["simulate-button.n_clicks"]})
    graph = answer["response"]["result-col"]["children"]
    assert graph["type"] == "Graph", f"the simulation failed: {json.dumps(graph)[:500]}"
    traces = {trace["name"]: trace for trace in graph["props"]["figure"]["data"]}
    assert "x" in traces, sorted(traces)
    x = traces["x"]["y"]
    x_end = x[-1] if isinstance(x, list) else None
    if x_end is None:  # plotly's typed-array encoding of numpy data
        import base64

        import numpy as np

        x_end = float(np.frombuffer(base64.b64decode(x["bdata"]), dtype=x["dtype"])[-1])
    assert abs(x_end - 14.27733) < 5e-6, f"x(20) = {x_end} m, the reference 14.27733 m"
