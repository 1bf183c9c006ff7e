"""deploy/grafana/mpo_dashboard.json: a Grafana dashboard that Grafana can load (the fields
it needs, panels on its 24-column grid, every query on the Prometheus data source variable
that Ray's own dashboards use) and that queries only metrics the learner exports
(learner/service/ray_metrics.py, as Ray's Prometheus exporter names them: ``ray_`` before
the name, ``_total`` after a counter's), every one of them."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DASHBOARD = ROOT / "deploy" / "grafana" / "mpo_dashboard.json"
RAY_METRICS = ROOT / "learner" / "service" / "ray_metrics.py"
DATASOURCE = {"type": "prometheus", "uid": "${datasource}"}
PANEL_TYPES = {"timeseries", "stat", "gauge", "bargauge", "table", "row"}
# labels Ray adds to every application metric, besides its own tag keys
RAY_LABELS = {"SessionName", "NodeAddress", "Component", "WorkerId", "Version", "instance", "job"}
# PromQL words that look like metric names
PROMQL_WORDS = {
    "by", "without", "on", "ignoring", "group_left", "group_right", "bool", "offset",
    "and", "or", "unless", "inf", "nan",
}  # fmt: skip
GRAFANA_VARIABLES = {"__rate_interval", "__interval", "__range"}


def exported_metrics() -> dict[str, tuple[str, ...]]:
    """Prometheus name -> tag keys of each metric ``RayMetrics`` defines, read from its source
    (``m.Counter("mpo_x", ..., tag_keys=(...))``: ``ray_mpo_x_total``; a Gauge: ``ray_mpo_x``)."""
    out = {}
    for node in ast.walk(ast.parse(RAY_METRICS.read_text())):
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
            continue
        if node.func.attr not in ("Counter", "Gauge", "Histogram"):
            continue
        name = node.args[0].value
        tags = next((kw.value for kw in node.keywords if kw.arg == "tag_keys"), None)
        keys = tuple(e.value for e in tags.elts) if tags is not None else ()
        suffix = "_total" if node.func.attr == "Counter" else ""
        out[f"ray_{name}{suffix}"] = keys
    return out


def metric_names(expr: str) -> set[str]:
    """The metric names a PromQL expression selects: identifiers left once the strings,
    label matchers, ranges, groupings and function calls are taken out."""
    text = re.sub(r'"(?:[^"\\]|\\.)*"', '""', expr)  # string literals
    text = re.sub(r"\{[^}]*\}", " ", text)  # label matchers
    text = re.sub(r"\[[^\]]*\]", " ", text)  # range selectors
    text = re.sub(r"\b(by|without|on|ignoring)\s*\([^)]*\)", " ", text)  # groupings
    text = re.sub(r"\b\d+(?:ms|[smhdwy])\b", " ", text)  # durations (offset 5m)
    names = set()
    for m in re.finditer(r"[A-Za-z_:][A-Za-z0-9_:]*", text):
        word = m.group(0)
        after = text[m.end() :].lstrip()
        if after.startswith("(") or word in PROMQL_WORDS:
            continue  # a function (sum, rate, max) or a keyword
        if text[: m.start()].endswith("$"):
            continue  # a Grafana variable
        names.add(word)
    return names


def grouping_labels(expr: str) -> set[str]:
    labels = set()
    for m in re.finditer(r"\b(?:by|without)\s*\(([^)]*)\)", expr):
        labels |= {x.strip() for x in m.group(1).split(",") if x.strip()}
    return labels


@pytest.fixture(scope="module")
def dashboard() -> dict:
    return json.loads(DASHBOARD.read_text())


def panels(dashboard: dict) -> list[dict]:
    out = []
    for p in dashboard["panels"]:
        out.append(p)
        out += p.get("panels", [])  # a collapsed row holds its panels
    return out


def targets(dashboard: dict) -> list[dict]:
    return [t for p in panels(dashboard) for t in p.get("targets", [])]


def test_metric_names_parse_promql_by_hand():
    expr = (
        'sum by (scene) (rate(ray_mpo_env_steps_total{SessionName=~"$S", a!="b c"}'
        "[$__rate_interval]))"
    )
    assert metric_names(expr) == {"ray_mpo_env_steps_total"}
    assert metric_names('max(ray_a{x="1"}) / ignoring(y) ray_b offset 5m') == {"ray_a", "ray_b"}
    assert grouping_labels("max by (policy, stat) (ray_mpo_loss)") == {"policy", "stat"}
    assert exported_metrics()["ray_mpo_loss"] == ("policy", "stat")
    assert exported_metrics()["ray_mpo_env_steps_total"] == ("scene",)


def test_the_dashboard_has_the_fields_grafana_needs(dashboard):
    for key, kind in (
        ("title", str),
        ("uid", str),
        ("schemaVersion", int),
        ("version", int),
        ("panels", list),
        ("templating", dict),
        ("time", dict),
        ("annotations", dict),
    ):
        assert isinstance(dashboard.get(key), kind), key
    assert re.fullmatch(r"[A-Za-z0-9_-]{1,40}", dashboard["uid"])  # Grafana's uid limit
    assert "id" not in dashboard or dashboard["id"] is None  # Grafana assigns it on import
    assert dashboard["schemaVersion"] >= 27  # what Ray 2.61's own dashboards declare
    variables = {v["name"]: v for v in dashboard["templating"]["list"]}
    ds = variables["datasource"]  # the variable Ray's dashboards use: ${datasource}
    assert ds["type"] == "datasource" and ds["query"] == "prometheus"


def test_every_panel_sits_on_the_grid_and_queries_prometheus(dashboard):
    ids = [p["id"] for p in panels(dashboard)]
    assert len(ids) == len(set(ids)) and all(isinstance(i, int) for i in ids)
    graphs = [p for p in panels(dashboard) if p["type"] != "row"]
    assert len(graphs) >= 10
    for p in panels(dashboard):
        assert p["type"] in PANEL_TYPES, p["title"]
        assert p["title"]
        g = p["gridPos"]
        assert all(isinstance(g[k], int) and g[k] >= 0 for k in ("h", "w", "x", "y"))
        assert g["w"] >= 1 and g["x"] + g["w"] <= 24, p["title"]
    for p in graphs:
        assert p["datasource"] == DATASOURCE, p["title"]
        assert p["targets"], p["title"]
        refs = [t["refId"] for t in p["targets"]]
        assert len(refs) == len(set(refs)), p["title"]
        for t in p["targets"]:
            assert t["expr"].strip() and t["datasource"] == DATASOURCE, p["title"]
    # no two panels overlap
    cells = set()
    for p in panels(dashboard):
        g = p["gridPos"]
        mine = {
            (x, y) for x in range(g["x"], g["x"] + g["w"]) for y in range(g["y"], g["y"] + g["h"])
        }
        assert not cells & mine, p["title"]
        cells |= mine


def test_every_queried_metric_is_one_the_learner_exports_and_each_is_shown(dashboard):
    exported = exported_metrics()
    queried: set[str] = set()
    for t in targets(dashboard):
        names = metric_names(t["expr"])
        assert names, t["expr"]
        unknown = names - set(exported)
        assert not unknown, f"{t['expr']}: not exported by RayMetrics: {unknown}"
        allowed = set().union(*(exported[n] for n in names)) | RAY_LABELS
        assert grouping_labels(t["expr"]) <= allowed, t["expr"]
        queried |= names
    assert queried == set(exported), f"exported but not on the dashboard: {set(exported) - queried}"


def test_every_variable_a_query_uses_is_defined(dashboard):
    defined = {v["name"] for v in dashboard["templating"]["list"]} | GRAFANA_VARIABLES
    exprs = [t["expr"] for t in targets(dashboard)]
    exprs += [v["query"]["query"] for v in dashboard["templating"]["list"] if v["type"] == "query"]
    for expr in exprs:
        used = set(re.findall(r"\$\{?(\w+)", expr))
        assert used <= defined, expr
    for v in dashboard["templating"]["list"]:
        if v["type"] == "query":  # label_values(<metric>, <label>)
            m = re.fullmatch(r"label_values\((\w+)\s*,\s*(\w+)\)", v["query"]["query"])
            assert m and m.group(1) in exported_metrics() and m.group(2) in RAY_LABELS
